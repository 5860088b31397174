"""One closed-loop trial: the navigator drives the taught route in the simulator (paper IV-C).

Time advances with motion, with the planning done while the robot stands (semantic replans)
and with the assessor's latency (the robot waits for the VLM). Nominal planning overlaps motion:
the robot keeps following its last plan while the next one is computed. On an intervention
request the :class:`~pivot_nav.sim.operator.Operator` takes over and hands back.

Every trial can write a ROS 2 bag (mcap) with decimated scans, costmaps
(``nav_msgs/msg/OccupancyGrid``), plans (``nav_msgs/msg/Path``), odometry, and the navigator's
assessments, interventions and transitions (``std_msgs/msg/String`` JSON).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pivot_nav.config.trial import TrialConfig
from pivot_nav.errors import PivotError
from pivot_nav.sim.evaluation import InterventionRecord, Track, TrialMetrics, trial_metrics
from pivot_nav.sim.kinds import Fault, Method
from pivot_nav.sim.operator import NavigatorCheck, Operator, geometric_check
from pivot_nav.sim.recorder import BagRecorder

__all__ = [
    "FAULTS",
    "METHODS",
    "FaultyAssessor",
    "TrialError",
    "TrialOptions",
    "TrialResult",
    "make_trial_assessor",
    "run_trial",
]

METHODS = tuple(m.value for m in Method)
FAULTS = tuple(f.value for f in Fault)


class TrialError(PivotError, ValueError):
    """A trial was asked for with an unknown method, fault or assessor."""


# ----------------------------------------------------------------------------- options/results
#: The saved trial settings' defaults (one source: :class:`~pivot_nav.config.trial.TrialConfig`).
_TRIAL_DEFAULTS: dict[str, Any] = {k: f.default for k, f in TrialConfig.model_fields.items()}


@dataclass
class TrialOptions:
    """How one closed-loop trial is run: the saved settings (``cfg.sim.trial``) plus run-time objects.

    Attributes:
        control_dt_s, tick_distance_m, tick_period_s, max_time_s, stuck_s, collision_s,
        bag_scan_every, bag_costmap_every, odom_period_s: see
            :class:`~pivot_nav.config.trial.TrialConfig` (the defaults are its defaults).
        bag: write the trial's bag here (a new path); None: no bag.
        views_dir: save the five views of each query here (None: not saved).
        progress: called with (route progress m, route length m) after each tick.
    """

    control_dt_s: float = _TRIAL_DEFAULTS["control_dt_s"]
    tick_distance_m: float = _TRIAL_DEFAULTS["tick_distance_m"]
    tick_period_s: float = _TRIAL_DEFAULTS["tick_period_s"]
    max_time_s: float | None = _TRIAL_DEFAULTS["max_time_s"]
    stuck_s: float = _TRIAL_DEFAULTS["stuck_s"]
    collision_s: float = _TRIAL_DEFAULTS["collision_s"]
    bag: Path | None = None
    bag_scan_every: int = _TRIAL_DEFAULTS["bag_scan_every"]
    bag_costmap_every: int = _TRIAL_DEFAULTS["bag_costmap_every"]
    odom_period_s: float = _TRIAL_DEFAULTS["odom_period_s"]
    views_dir: Path | None = None
    progress: Callable[[float, float], None] | None = None

    @classmethod
    def from_config(cls, trial: Any, **runtime: Any) -> TrialOptions:
        """Options from a :class:`~pivot_nav.config.trial.TrialConfig` and run-time fields."""
        return cls(**{**trial.model_dump(), **runtime})


@dataclass
class TrialResult:
    """Everything one trial produced (picklable: crosses process boundaries).

    ``vlm_draws``: the simulated VLM's rate decisions, ``(rate field, u)`` per decision (see
    :func:`~pivot_nav.sim.vlm.draws_agree`); ``[]`` for geometry, None for a VLM that is not simulated.
    """

    method: str
    seed: int
    metrics: TrialMetrics
    track: Track
    interventions: list[InterventionRecord]
    queries: list[dict[str, Any]]
    collisions: list[dict[str, Any]]
    events: list[dict[str, Any]]
    timings: dict[str, dict[str, float]]
    ticks: int
    wall_s: float
    sim_time_s: float
    completed: bool
    route_m: float
    bag: str | None = None
    scenario: str = ""
    planner_calls: int = 0
    plan_reuses: int = 0
    cpu_s: float = 0.0
    plan_sources: dict[str, int] = field(default_factory=dict)
    vlm_wait_s: float = 0.0
    tick_ms: tuple[float, float] = (0.0, 0.0)
    scans: int = 0
    vlm_draws: list[tuple[str, float]] | None = None

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (no track arrays)."""
        return {
            "method": self.method,
            "seed": self.seed,
            "scenario": self.scenario,
            "completed": self.completed,
            "route_m": self.route_m,
            "sim_time_s": self.sim_time_s,
            "wall_s": self.wall_s,
            "ticks": self.ticks,
            "scans": self.scans,
            "planner_calls": self.planner_calls,
            "plan_reuses": self.plan_reuses,
            "plan_sources": self.plan_sources,
            "vlm_wait_s": self.vlm_wait_s,
            "tick_ms_p50": self.tick_ms[0],
            "tick_ms_p95": self.tick_ms[1],
            "cpu_s": self.cpu_s,
            "timings": self.timings,
            "metrics": self.metrics.to_dict(),
            "interventions": [iv.to_dict() for iv in self.interventions],
            "queries": self.queries,
            "carried_over": self.carried_over(),
            "collisions": self.collisions,
            "bag": self.bag,
        }

    def carried_over(self) -> list[dict[str, Any]]:
        """Answers given without a query: cells that inherited an answer (``propagate``) and
        regions answered from the descriptor cache (``cache-hit``), where and with what class."""
        out = []
        for e in self.events:
            if e.get("kind") in ("propagate", "cache-hit"):
                out.append({
                    "kind": e["kind"], "t_s": e.get("t_s"), "region_id": e.get("region_id"),
                    "class": e.get("cls", e.get("class")), "centroid": e.get("centroid"),
                    "robot_pose": e.get("robot_pose"), "reused_from": e.get("reused_from"),
                    "why": e.get("why"), "descriptor": e.get("descriptor"),
                })  # fmt: skip
        return out


# ----------------------------------------------------------------------------- assessors
@dataclass
class FaultyAssessor:
    """Wraps an assessor to inject a fault on every query (``--fault``).

    ``vlm-timeout`` raises ``AssessorTimeout`` as if the endpoint never answered within the
    timeout; ``vlm-garbage`` feeds a non-JSON answer through the real parser, which raises
    ``AssessmentError``. The navigator must treat both as no-go.
    """

    inner: Any
    fault: str
    name: str = field(init=False)
    simulated: bool = field(init=False)

    def __post_init__(self) -> None:
        if self.fault not in FAULTS:
            raise TrialError(f"unknown fault {self.fault!r}; accepted: {', '.join(FAULTS)}")
        self.name = f"{self.inner.name}+{self.fault}"
        self.simulated = bool(self.inner.simulated)

    def submit(self, query: Any, *, now_s: float) -> Any:
        """Fail in the background: a timeout never answers; garbage arrives after the model's latency."""
        from pivot_nav.semantic import AnswerAt, AssessmentError

        if self.fault == Fault.VLM_TIMEOUT:
            return AnswerAt(ready_s=float("inf"))
        latency = float(getattr(self.inner.assess(query), "latency_s", 0.0)) if self.simulated else 0.0
        try:
            self.assess(query)
        except AssessmentError as exc:
            return AnswerAt(ready_s=float(now_s) + latency, error=exc)
        raise AssertionError("unreachable: the garbage answer parsed")  # pragma: no cover

    def assess(self, query: Any) -> Any:
        """Fail the way the fault says."""
        from pivot_nav.semantic import AssessorTimeout
        from pivot_nav.semantic.assessment import parse_answer

        if self.fault == Fault.VLM_TIMEOUT:
            raise AssessorTimeout("simulated fault: the assessor did not answer before the timeout")
        parse_answer("Sure! The terrain looks fine, power 0.2, vibration 0.1 and slip 0.1.")
        raise AssertionError("unreachable: the garbage answer parsed")  # pragma: no cover


def make_trial_assessor(
    scenario: Any, cfg: Any, *, name: str = "sim", fault: str | None = None, seed: int = 0
) -> Any:
    """The assessor of a PIVOT trial: "sim" (ground-truth world), "openai" or "replay", maybe faulty.

    The simulated VLM gets ``cfg.sim`` (its error model ``cfg.sim.vlm``) and the trial's seed.
    """
    import pivot_nav.sim  # noqa: F401  (registers the "sim" assessor)
    from pivot_nav.semantic import make_assessor

    kwargs: dict[str, Any] = (
        {"world": scenario.world, "sim_cfg": cfg.sim, "seed": int(seed)} if name == "sim" else {}
    )
    inner = make_assessor(name, cfg.semantic, **kwargs)
    return FaultyAssessor(inner, fault) if fault else inner


# ----------------------------------------------------------------------------- bag
EVENT_TOPICS = {
    "submit": "/navigation/assessment",
    "query": "/navigation/assessment",
    "late-answer": "/navigation/assessment",
    "reuse": "/navigation/assessment",
    "intervention": "/navigation/intervention",
    "resume": "/navigation/intervention",
    "transition": "/navigation/state",
    "replan": "/navigation/state",
}


# ----------------------------------------------------------------------------- the trial
def run_trial(
    scenario: Any,
    method: str,
    seed: int,
    *,
    cfg: Any = None,
    options: TrialOptions | None = None,
    assessor: Any = None,
    assessor_name: str = "sim",
    fault: str | None = None,
    operator: Operator | None = None,
) -> TrialResult:
    """Drive the taught route of ``scenario`` with the navigator in the loop (:class:`ClosedLoop`).

    Args:
        scenario: a ``pivot_nav.sim.scenario.Scenario`` (world, taught path, segments, ground truth).
        method: "geometry" (semantic level off) or "pivot".
        seed: seed of the environment (sensor noise, robot response, simulated VLM noise).
        cfg: ``PivotConfig`` (defaults when None).
        options: closed-loop options (:class:`TrialOptions`).
        assessor: the assessor to use for "pivot"; default :func:`make_trial_assessor` with
            ``assessor_name`` and ``fault``. A simulated assessor's latency is honoured on the
            simulator's clock.
        operator: the operator model; default :class:`Operator` on the scenario.

    Raises:
        TrialError: unknown method or fault.
    """
    from pivot_nav.config import PivotConfig
    from pivot_nav.navigation import ManualClock, Navigator
    from pivot_nav.planning import TaughtPath
    from pivot_nav.semantic import AsyncAssessor
    from pivot_nav.sim.closed_loop import ClockedAssessor, ClosedLoop
    from pivot_nav.sim.env import SimEnvironment

    if method not in METHODS:
        raise TrialError(f"unknown method {method!r}; accepted: {', '.join(METHODS)}")
    if fault is not None and fault not in FAULTS:
        raise TrialError(f"unknown fault {fault!r}; accepted: {', '.join(FAULTS)}")
    cfg = (cfg or PivotConfig()).model_copy(deep=True)
    opts = options or TrialOptions.from_config(cfg.sim.trial)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    pivot = method == Method.PIVOT
    cfg.navigation.semantic = pivot
    if pivot and assessor is None:
        assessor = make_trial_assessor(scenario, cfg, name=assessor_name, fault=fault, seed=seed)
    if pivot and assessor.simulated and not isinstance(assessor, AsyncAssessor):
        assessor = ClockedAssessor(assessor)
    recorder = (
        BagRecorder(
            opts.bag, scan_every=opts.bag_scan_every, costmap_every=opts.bag_costmap_every,
            period_s=opts.odom_period_s, imu=False,
        )
        if opts.bag is not None
        else None
    )  # fmt: skip

    def on_event(ev: Any) -> None:
        if recorder is not None and str(ev.kind) in EVENT_TOPICS:
            recorder.event(int(ev.t_s * 1e9), EVENT_TOPICS[str(ev.kind)], ev.to_dict())

    env = SimEnvironment(scenario, cfg, seed=seed, recorder=recorder)
    path = TaughtPath.from_points(np.asarray(scenario.taught_path, dtype=np.float64))
    clock = ManualClock()
    nav = Navigator(
        path, cfg, assessor=assessor if pivot else None, semantic=pivot, clock=clock,
        views_dir=opts.views_dir, on_event=on_event,
    )  # fmt: skip
    can_plan: Any = geometric_check(env, path, cfg)
    if cfg.sim.operator.hand_back == "navigator":
        can_plan = NavigatorCheck(can_plan, nav, clock)
    loop = ClosedLoop(
        env, nav, operator or Operator.from_config(scenario, path, cfg), path, cfg, opts,
        clock=clock, recorder=recorder, can_plan=can_plan,
        real_answers=pivot and not bool(assessor.simulated),
    )  # fmt: skip
    max_time = (
        opts.max_time_s
        if opts.max_time_s is not None
        else 6.0 * path.length / cfg.navigation.cruise_speed + 1200
    )
    loop.reset()
    try:
        while env.time_s < max_time and loop.step():
            pass
    finally:
        nav.close()
        if recorder is not None:
            recorder.close()
    route_end = max(float(scenario.segments[-1].end_m), path.length)
    track = loop.track(route_end)
    segments = [(s.name, float(s.start_m), float(s.end_m)) for s in scenario.segments]

    def _p_of(kind: str) -> list[float]:
        """Route progress of the robot at each event of ``kind`` (queries, propagations, reuses)."""
        poses = [e.data["robot_pose"] for e in nav.events if str(e.kind) == kind]
        return [float(path.project(float(q[0]), float(q[1]))[0]) for q in poses]

    queries = [e.data for e in nav.events if str(e.kind) == "query"]
    query_p = _p_of("query")
    hidden_p = [
        p for p, q in zip(query_p, queries, strict=True) if (q.get("evidence") or {}).get("hidden_stoppers")
    ]

    metrics = trial_metrics(
        track, segments, loop.interventions, method=method, seed=seed,
        collisions=[c["p_m"] for c in loop.collisions], vlm_queries=len(queries), query_p_m=query_p,
        hidden_p_m=hidden_p, propagated_p_m=_p_of("propagate"), reused_p_m=_p_of("cache-hit"),
    )  # fmt: skip
    return TrialResult(
        method=method,
        seed=seed,
        metrics=metrics,
        track=track,
        interventions=loop.interventions,
        queries=queries,
        collisions=loop.collisions,
        events=[e.to_dict() for e in nav.events],
        timings=loop.timer.as_dict(),
        ticks=loop.ticks,
        scans=loop.scans,
        wall_s=time.perf_counter() - wall0,
        sim_time_s=float(env.time_s),
        completed=loop.completed,
        route_m=float(path.length),
        bag=None if opts.bag is None else str(opts.bag),
        scenario=str(getattr(scenario, "name", "")),
        planner_calls=int(nav.nominal.calls),
        plan_reuses=int(nav.nominal.reuses),
        plan_sources=dict(nav.nominal.sources),
        vlm_wait_s=float(nav.held_s),
        tick_ms=(
            (float(np.percentile(loop.tick_ms, 50)), float(np.percentile(loop.tick_ms, 95)))
            if loop.tick_ms
            else (0.0, 0.0)
        ),
        cpu_s=time.process_time() - cpu0,
        vlm_draws=_rate_draws(assessor) if pivot else [],
    )


def _rate_draws(assessor: Any) -> list[tuple[str, float]] | None:
    """The simulated VLM's rate decisions (``SimAssessor.draws``) under its wrappers; None: not simulated."""
    seen = 0
    while assessor is not None and seen < 8:
        draws = getattr(assessor, "draws", None)
        if isinstance(draws, list):
            return list(draws)
        assessor, seen = getattr(assessor, "inner", None), seen + 1
    return None
