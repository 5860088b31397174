"""One clock per bag: header stamps where a topic has them, log time where it has none.

A bag carries two clocks: the header stamps its publishers wrote and the log (receive) time of
its recorder. On a robot they agree to milliseconds; in a simulated-time bag (Gazebo, Isaac,
our simulator) the header clock starts near 0 s while the recorder logs wall time. Choosing per
message mixes the two on one topic; choosing per topic without care puts headerless topics
(``Twist`` commands) on another clock than the odometry. The rule here:

* ``time_source="header"``: a topic with headers uses its stamps, every one of them (a zero
  stamp is the time 0 s, and only dropped, with a note, when the rest of that topic's clock is
  more than ``tolerance_s`` away from it). A topic without headers, or whose stamps are all zero,
  uses log time; when the log clock and the header clock disagree by more than ``tolerance_s``
  (median over the stamped messages of ``log - stamp``), its log times are moved onto the
  header clock by that offset.
* ``time_source="bag"``: log time everywhere.

The choice and the offset are a :class:`BagClock`, printed as a note and kept in the summary.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["BagClock", "TopicTimes", "resolve_clock"]


@dataclass
class TopicTimes:
    """Raw times of one topic: header stamps (NaN where the message type has no header) and log times (s)."""

    stamps: NDArray[np.float64]
    log: NDArray[np.float64]
    has_header: bool


@dataclass
class BagClock:
    """The time base chosen for one bag.

    Attributes:
        time_source: ``header`` or ``bag`` (as configured).
        offset_s: median of log time - header stamp over the stamped messages (NaN without any).
        shifted: topics whose log times were moved onto the header clock by ``offset_s``.
        header_topics: topics timed by their header stamps.
        log_topics: topics timed by log time (unshifted).
        dropped_zero: per topic, messages with a zero stamp that contradicts the topic's clock.
        tolerance_s: disagreement beyond which the clocks count as different.
    """

    time_source: str
    offset_s: float
    shifted: list[str] = field(default_factory=list)
    header_topics: list[str] = field(default_factory=list)
    log_topics: list[str] = field(default_factory=list)
    dropped_zero: dict[str, int] = field(default_factory=dict)
    tolerance_s: float = 1.0

    @property
    def simulated_time(self) -> bool:
        """True when the header and log clocks disagree by more than the tolerance."""
        return bool(np.isfinite(self.offset_s) and abs(self.offset_s) > self.tolerance_s)

    def times(self, t: TopicTimes) -> NDArray[np.float64]:
        """Times of another topic (e.g. the scans) on this bag's clock, by the same rule."""
        if self.time_source == "bag":
            return t.log.copy()
        if t.has_header and np.isfinite(t.stamps).all() and np.any(t.stamps != 0):
            return _stamped(t, self.offset_s, self.tolerance_s)[0]
        return t.log - self.offset_s if self.simulated_time else t.log.copy()

    def note(self) -> str:
        """The choice in words."""
        off = (
            "no stamped topic" if not np.isfinite(self.offset_s) else f"log - header = {self.offset_s:.3f} s"
        )
        if self.time_source == "bag":
            return f"clock: log time on every topic (--time-source bag); {off}"
        parts = [f"clock: header stamps on {', '.join(self.header_topics) or 'no topic'}"]
        if self.shifted:
            shift = f"{-self.offset_s:+.3f} s"
            parts.append(
                f"{', '.join(self.shifted)} (no header) moved onto the header clock by {shift} "
                f"(simulated-time bag: {off})"
            )
        elif self.log_topics:
            parts.append(f"log time on {', '.join(self.log_topics)} (no header; clocks agree: {off})")
        else:
            parts.append(off)
        for name, n in self.dropped_zero.items():
            parts.append(f"{name}: {n} message(s) with a zero stamp off this topic's clock dropped")
        return "; ".join(parts)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> BagClock:
        """Inverse of :meth:`to_dict`."""
        off = d.get("offset_s")
        return cls(
            time_source=str(d.get("time_source", "header")),
            offset_s=float("nan") if off is None else float(off),
            shifted=list(d.get("shifted", [])),
            header_topics=list(d.get("header_topics", [])),
            log_topics=list(d.get("log_topics", [])),
            dropped_zero=dict(d.get("dropped_zero", {})),
            tolerance_s=float(d.get("tolerance_s", 1.0)),
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (NaN offset as None)."""
        d = asdict(self)
        d["offset_s"] = float(self.offset_s) if np.isfinite(self.offset_s) else None
        d["simulated_time"] = self.simulated_time
        return d


def _stamped(t: TopicTimes, offset: float, tol: float) -> tuple[NDArray[np.float64], int]:
    """Stamps of a headed topic; zero stamps that contradict its clock become NaN (dropped later)."""
    out = t.stamps.copy()
    zero = out == 0
    if zero.any() and np.isfinite(offset):
        # A zero stamp is real time 0 on a clock that is near 0 there (the log time minus the
        # offset says where this topic's clock was when the message arrived).
        bad = zero & (np.abs(t.log - offset) > tol)
        out[bad] = np.nan
        return out, int(bad.sum())
    return out, 0


def resolve_clock(
    topics: Mapping[str, TopicTimes], *, time_source: str = "header", tolerance_s: float = 1.0
) -> tuple[dict[str, NDArray[np.float64]], BagClock]:
    """Times per topic on one clock, and the clock chosen (see the module docstring)."""
    headed = {
        n: t for n, t in topics.items() if t.has_header and len(t.log) and np.isfinite(t.stamps).all()
        and np.any(t.stamps != 0)
    }  # fmt: skip
    diffs = [t.log[t.stamps != 0] - t.stamps[t.stamps != 0] for t in headed.values()]
    all_diffs = np.concatenate(diffs) if diffs else np.zeros(0)
    offset = float(np.median(all_diffs)) if all_diffs.size else float("nan")
    clock = BagClock(time_source=time_source, offset_s=offset, tolerance_s=tolerance_s)
    out: dict[str, NDArray[np.float64]] = {}
    if time_source == "bag":
        for n, t in topics.items():
            out[n] = t.log.copy()
            clock.log_topics.append(n)
        return out, clock
    for n, t in topics.items():
        if n in headed:
            out[n], dropped = _stamped(t, offset, tolerance_s)
            clock.header_topics.append(n)
            if dropped:
                clock.dropped_zero[n] = dropped
        elif clock.simulated_time:
            out[n] = t.log - offset
            clock.shifted.append(n)
        else:
            out[n] = t.log.copy()
            clock.log_topics.append(n)
    return out, clock
