"""Physical grounding (paper section III-C): power, vibration and slip per distance window,
normalisation, correlation with predicted scores, correlation-derived weights, calibration files.

Outline::

    signals = read_signals(["drive.bag"])                 # bags or CSV/Parquet logs
    result = ground(signals, cfg, predictions=FilePredictions.load("preds.csv"))
    result.calibration.save("calibration.yaml")            # read by semantic fusion
    result.calibration.thresholds                          # clear / no-go thresholds of tau
"""

from __future__ import annotations

from pivot_nav.grounding.bagread import SIGNAL_MSGTYPES, iterate_raw, read_bag_signals
from pivot_nav.grounding.calibration import Calibration
from pivot_nav.grounding.clock import BagClock
from pivot_nav.grounding.correlation import (
    MODALITIES,
    PAPER_R2,
    PAPER_WEIGHTS,
    Correlation,
    pearson,
    weights_from_r,
    weights_from_r2,
)
from pivot_nav.grounding.errors import (
    CalibrationError,
    ClockJumpError,
    GroundingError,
    GroundingWarning,
    InsufficientDataError,
    PredictionError,
    SignalError,
)
from pivot_nav.grounding.fanout import BagFailure, BagOutcome, map_bags
from pivot_nav.grounding.geometry import geometry_from_costmaps, window_regions
from pivot_nav.grounding.metrics import (
    Metrics,
    compensate_gravity,
    mean_over,
    power_metric,
    slip_metric,
    vibration_metric,
)
from pivot_nav.grounding.pipeline import (
    GroundingResult,
    MeasureBag,
    Measured,
    attach,
    compute_metrics,
    fit,
    ground,
    measure,
    read_signals,
)
from pivot_nav.grounding.predictions import (
    ArrayPredictions,
    AssessorPredictions,
    FilePredictions,
    PredictionSource,
)
from pivot_nav.grounding.scaling import Scaler
from pivot_nav.grounding.signals import Series, Signals, signals_from_logs
from pivot_nav.grounding.thresholds import THRESHOLD_RULE, ThresholdError, Thresholds, thresholds_from_drive
from pivot_nav.grounding.windows import SkippedWindow, Windows, make_windows, travelled_distance

__all__ = [
    "MODALITIES",
    "PAPER_R2",
    "PAPER_WEIGHTS",
    "SIGNAL_MSGTYPES",
    "THRESHOLD_RULE",
    "ArrayPredictions",
    "AssessorPredictions",
    "BagClock",
    "BagFailure",
    "BagOutcome",
    "Calibration",
    "CalibrationError",
    "ClockJumpError",
    "Correlation",
    "FilePredictions",
    "GroundingError",
    "GroundingResult",
    "GroundingWarning",
    "InsufficientDataError",
    "MeasureBag",
    "Measured",
    "Metrics",
    "PredictionError",
    "PredictionSource",
    "Scaler",
    "Series",
    "SignalError",
    "Signals",
    "SkippedWindow",
    "ThresholdError",
    "Thresholds",
    "Windows",
    "attach",
    "compensate_gravity",
    "compute_metrics",
    "fit",
    "geometry_from_costmaps",
    "ground",
    "iterate_raw",
    "make_windows",
    "map_bags",
    "mean_over",
    "measure",
    "pearson",
    "power_metric",
    "read_bag_signals",
    "read_signals",
    "signals_from_logs",
    "slip_metric",
    "thresholds_from_drive",
    "travelled_distance",
    "vibration_metric",
    "weights_from_r",
    "weights_from_r2",
    "window_regions",
]
