"""What the navigator remembers and reports: assessments, intervention requests, events, steps.

Everything here is plain data with a JSON form, shared by the simulator's logs and bags and the
ROS node's ``~/events`` topic, so a record means the same wherever it is read.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.costmap import Costmap
from pivot_nav.errors import PivotError

if TYPE_CHECKING:
    from pivot_nav.planning import Plan

__all__ = [
    "SEVERITY",
    "AssessClass",
    "AssessmentRecord",
    "EventKind",
    "InterventionReason",
    "InterventionRequest",
    "NavEvent",
    "NavState",
    "NavStep",
    "NavigationError",
    "Pose2",
    "as_pose2",
]

Pose2 = tuple[float, float, float]


class NavigationError(PivotError, ValueError):
    """The navigator was given inconsistent inputs (pose shape, missing assessor, bad state)."""


class NavState(enum.StrEnum):
    """States of the two-level navigator (paper figure 2, plus holding for an answer)."""

    NOMINAL = "nominal"
    SEMANTIC = "semantic"
    WAITING = "waiting"
    INTERVENTION = "intervention"
    DONE = "done"


class EventKind(enum.StrEnum):
    """Kinds of :class:`NavEvent`."""

    TRANSITION = "transition"
    SUBMIT = "submit"
    QUERY = "query"
    LATE_ANSWER = "late-answer"
    REUSE = "reuse"
    PROPAGATE = "propagate"
    CACHE_HIT = "cache-hit"
    REPLAN = "replan"
    PLANNER_RETRY = "planner-retry"
    INTERVENTION = "intervention"
    RESUME = "resume"


class InterventionReason(enum.StrEnum):
    """Why a human is asked to take over."""

    NO_PATH = "no-path"
    NO_GO = "no-go"
    ASSESSOR_FAILED = "assessor-failed"
    SEMANTIC_REPLAN_FAILED = "semantic-replan-failed"
    STUCK = "stuck"
    COLLISION = "collision"

    @classmethod
    def parse(cls, reason: InterventionReason | str) -> InterventionReason:
        """The reason named ``reason``.

        Raises:
            NavigationError: no such reason (the message lists those accepted).
        """
        try:
            return cls(reason)
        except ValueError:
            accepted = ", ".join(r.value for r in cls)
            raise NavigationError(f"unknown intervention reason {reason!r}; accepted: {accepted}") from None


class AssessClass(enum.StrEnum):
    """Semantic classes of a region (``pending`` while its answer is in flight)."""

    CLEAR = "clear"
    CAUTION = "caution"
    NO_GO = "no-go"
    PENDING = "pending"


#: Revision order: milder classes first so no-go wins where regions overlap; a pending region
#: changes nothing (its geometry stays as it is until the answer is in).
SEVERITY = {"clear": 0, "caution": 1, "no-go": 2, "pending": 3}


@dataclass
class AssessmentRecord:
    """One remembered semantic assessment of a region, in the odometry frame.

    Attributes:
        region_id: stable name ("r1", "r2", ...).
        cls: "clear", "caution", "no-go", or "pending" while the answer is in flight.
        tau: fused traversability score in [0, 1] (1.0 when the assessor failed or pending).
        cells_xy: (K, 2) odom centres of the region's cells (dilated by the ROI margin).
        resolution: cell size of ``cells_xy`` (m).
        polygon: (M, 2) odom polygon of the ROI as queried.
        scores: (power, vibration, slip) or None when the assessor failed (or pending).
        failed: the assessor failed (error, invalid answer, deadline); treated as no-go.
        error: the failure's type and message.
        latency_s: time from submitting the query to its answer on the navigator's clock (s).
        t_s: time the query was submitted (s).
        answered_s: time the answer was taken in (s); None while pending.
        model: model name of the answer; simulated: answer from a simulated assessor.
        reasoning: the assessor's reasoning text.
        purpose: "stop" (asked because the planner failed) or "ahead" (look-ahead, while driving).
        reasked: this query asks again about a region that grew beyond what it was shown.
        asked_again: this region has been asked about again (at most once per region).
        lethal_then_xy: (L, 2) odom centres of the region's cells that were lethal on the
            geometric map the query was asked from (what its answer saw as obstacles); None for
            a record made elsewhere. A later lethal cell of a clear or caution region not among
            them is new evidence (``navigation.reexamine_cleared``).
        reexamines: region id of the cleared region whose new evidence this query asks about.
        evidence: the answer's ``Assessment.evidence`` (a simulated assessor's account of what it
            was shown), passed through unread; None for a real model.
        descriptor: the region's :class:`~pivot_nav.navigation.descriptor.RegionDescriptor` on
            the map it was asked from (what its answer was about, in the local map's terms).
        asked_xy: (K, 2) odom centres of the cells the query was shown (an answer carries over
            ``navigation.propagate.max_m`` from them at most).
        reused_from: for an answer taken from the descriptor cache instead of asked, the regions
            it came from (None for an asked answer).
        inherited_xy: (N, 2) odom centres of the cells that inherited this answer by propagation.
        inherited_lethal_xy: (N, 2) odom centres of lethal cells this answer covers without its
            query having shown them (inherited by propagation, or all of a reused answer's):
            lifted while farther than ``navigation.propagate.relook_m`` from the robot, new
            evidence once within it.
        propagated: how many times new cells inherited this answer.
        why: why the query was asked (a new region, cells beyond what an answer was shown, new
            solid evidence, ...).
    """

    region_id: str
    cls: str
    tau: float
    cells_xy: NDArray[np.float64]
    resolution: float
    polygon: NDArray[np.float64]
    scores: tuple[float, float, float] | None = None
    failed: bool = False
    error: str | None = None
    latency_s: float = 0.0
    t_s: float = 0.0
    answered_s: float | None = None
    model: str = ""
    simulated: bool = False
    reasoning: str = ""
    views_dir: str | None = None
    robot_pose: Pose2 = (0.0, 0.0, 0.0)
    reused: int = 0
    purpose: str = "stop"
    reasked: bool = False
    asked_again: bool = False
    lethal_then_xy: NDArray[np.float64] | None = None
    reexamines: str | None = None
    evidence: dict[str, Any] | None = None
    descriptor: Any = None
    asked_xy: NDArray[np.float64] | None = None
    reused_from: list[str] | None = None
    inherited_xy: NDArray[np.float64] | None = None
    inherited_lethal_xy: NDArray[np.float64] | None = None
    propagated: int = 0
    why: str = ""

    @property
    def pending(self) -> bool:
        """The answer is still in flight."""
        return self.cls == AssessClass.PENDING

    @property
    def centroid(self) -> tuple[float, float]:
        """Mean of the ROI polygon's vertices (odom, m)."""
        c = self.polygon.mean(axis=0)
        return (float(c[0]), float(c[1]))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no cell list)."""
        return {
            "region_id": self.region_id,
            "class": self.cls,
            "tau": self.tau,
            "scores": None
            if self.scores is None
            else {"power": self.scores[0], "vibration": self.scores[1], "slip": self.scores[2]},
            "failed": self.failed,
            "error": self.error,
            "latency_s": self.latency_s,
            "t_s": self.t_s,
            "answered_s": self.answered_s,
            "model": self.model,
            "simulated": self.simulated,
            "reasoning": self.reasoning,
            "purpose": self.purpose,
            "reasked": self.reasked,
            "reexamines": self.reexamines,
            "centroid": list(self.centroid),
            "polygon": self.polygon.tolist(),
            "robot_pose": list(self.robot_pose),
            "views_dir": self.views_dir,
            "reused": self.reused,
            "evidence": self.evidence,
            "descriptor": None if self.descriptor is None else self.descriptor.to_dict(),
            "reused_from": self.reused_from,
            "why": self.why,
            "propagated": self.propagated,
            "inherited_cells": 0 if self.inherited_xy is None else int(self.inherited_xy.shape[0]),
        }


@dataclass(frozen=True)
class InterventionRequest:
    """The navigator asks a human to take over.

    Attributes:
        t_s: time of the request (s).
        pose: robot pose (x, y, yaw) in odom.
        p_m: robot progress along the taught path (m).
        reason: why (see :class:`InterventionReason`).
        regions: blocking polygons (odom), nearest first.
        block_end_m: largest progress along the taught path covered by the blocking regions (m).
        region_ids: remembered assessments involved (empty for geometry-only).
    """

    t_s: float
    pose: Pose2
    p_m: float
    reason: InterventionReason
    regions: list[NDArray[np.float64]]
    block_end_m: float
    region_ids: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "t_s": self.t_s,
            "pose": list(self.pose),
            "p_m": self.p_m,
            "reason": str(self.reason),
            "regions": [np.asarray(r).tolist() for r in self.regions],
            "block_end_m": self.block_end_m,
            "region_ids": list(self.region_ids),
        }


@dataclass(frozen=True)
class NavEvent:
    """One entry of the navigator's log: a transition, a query, an intervention or a resume."""

    t_s: float
    kind: EventKind
    data: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"t_s": self.t_s, "kind": str(self.kind), **self.data}


@dataclass
class NavStep:
    """What one navigator tick decided.

    Attributes:
        state: state after the tick.
        v, omega: velocity command (m/s, rad/s); zero unless a plan is followed.
        plan: the plan followed (None when there is none).
        costmap: the (revised) costmap the planner saw last.
        geometric: the geometric costmap of the scan, before revisions.
        intervention: set when a human is asked.
        queries: assessments whose answers were taken in during this tick.
        submitted: region ids of the queries submitted during this tick.
        waiting_for: region ids of the answers the robot holds for (state WAITING).
        timings_ms: wall time of each stage: costmap, plan, views, assessor.
        done: the route end is reached.
        speed_limit: speed limit applied (m/s), None when nominal.
        reused_plan: the previous plan was still valid and followed without a planner call.
    """

    state: NavState
    v: float
    omega: float
    plan: Plan | None
    costmap: Costmap | None
    geometric: Costmap | None
    intervention: InterventionRequest | None = None
    queries: list[AssessmentRecord] = field(default_factory=list)
    submitted: list[str] = field(default_factory=list)
    waiting_for: tuple[str, ...] = ()
    timings_ms: dict[str, float] = field(default_factory=dict)
    done: bool = False
    speed_limit: float | None = None
    reused_plan: bool = False

    @classmethod
    def start(cls, state: NavState, costmap: Costmap | None) -> NavStep:
        """A tick's step before it decides: zero command, no plan, ``costmap`` (the map held
        on), every stage timing at zero."""
        timings = {"costmap": 0.0, "plan": 0.0, "views": 0.0, "assessor": 0.0}
        return cls(state, 0.0, 0.0, None, costmap, None, timings_ms=timings)


def as_pose2(pose: Any) -> Pose2:
    """``(x, y, yaw)`` of a pose given as any sequence or array (extra entries are ignored).

    Raises:
        NavigationError: fewer than three entries, or a non-finite one.
    """
    p = np.asarray(pose, dtype=np.float64).reshape(-1)
    if p.shape[0] < 3 or not np.isfinite(p[:3]).all():
        raise NavigationError(f"pose must be finite (x, y, yaw), got {pose!r}")
    return (float(p[0]), float(p[1]), float(p[2]))
