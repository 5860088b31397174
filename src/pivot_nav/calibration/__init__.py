"""Calibration from a robot's own drives (paper section III-C, end to end).

For every distance window of a recorded drive the scan taken ``lookahead_m`` before it is shown
to an assessor with the strip the robot later swept over the window as ROI; the answers are
correlated with what the robot measured there, giving the fusion weights. Many bags run as one
task each on Dask and are merged into one calibration.

Outline::

    run = calibrate(["drive1/", "drive2/"], make_assessor("openai", cfg.semantic), cfg)
    run.write_predictions("predictions.csv")
    run.result.calibration.save("calibration.yaml")
"""

from __future__ import annotations

from pivot_nav.calibration.drive import WindowScan, plan_windows, scan_times, stream_queries, swept_strip
from pivot_nav.calibration.errors import CalibrateError, ScanError
from pivot_nav.calibration.run import BagCalibration, CalibrationRun, PredictionRow, calibrate, calibrate_bag

__all__ = [
    "BagCalibration",
    "CalibrateError",
    "CalibrationRun",
    "PredictionRow",
    "ScanError",
    "WindowScan",
    "calibrate",
    "calibrate_bag",
    "plan_windows",
    "scan_times",
    "stream_queries",
    "swept_strip",
]
