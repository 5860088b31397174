"""The closed-loop environment (dm_control style): physics + task + the navigator, stepped on one clock.

:class:`ClosedLoop` owns the simulator (:class:`~pivot_nav.sim.env.SimEnvironment`), the
navigator and the operator. ``reset()`` starts a trial, ``step()`` advances one control period
(a navigator tick when a scan is due: every ``tick_distance_m`` of driving, every
``tick_period_s`` of time, or as soon as an answer the robot holds for is in), ``takeover()``
hands the robot to the operator, and the watchdog asks for a human when the robot is stuck or
pressed against an object. The simulator's clock is the navigator's clock: a VLM answer arrives
after its latency on it while the robot keeps driving (look-ahead) or holds (``WAITING``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from pivot_nav.navigation import ManualClock, Navigator, NavState, NavStep
from pivot_nav.semantic import AnswerAt, AssessorTimeout, Query
from pivot_nav.sim.evaluation import InterventionRecord, Track
from pivot_nav.sim.operator import Operator

if TYPE_CHECKING:
    from pivot_nav.config import PivotConfig
    from pivot_nav.sim.env import SimEnvironment
    from pivot_nav.sim.trial import TrialOptions

__all__ = ["STAGES", "ClockedAssessor", "ClosedLoop", "StageTimer"]

STAGES = ("scan", "costmap", "plan", "views", "assessor", "sim")
"""Timed stages of a trial: the navigator's per-tick stages and the simulator's stepping ("sim")."""


class ClockedAssessor:
    """A simulated assessor whose answers arrive after their drawn latency on the simulator's clock.

    The inner assessor answers at once (it reads the world) and reports ``latency_s``; the
    answer becomes visible that long after it was asked. A timeout never arrives (the
    navigator's deadline decides); another error arrives at once.
    """

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.name = str(inner.name)
        self.simulated = bool(inner.simulated)

    def submit(self, query: Query, *, now_s: float) -> AnswerAt:
        """Answer now, visible at ``now_s + latency``."""
        try:
            answer = self.inner.assess(query)
        except AssessorTimeout as exc:
            return AnswerAt(ready_s=np.inf, error=exc)
        except Exception as exc:  # the navigator turns it into no-go
            return AnswerAt(ready_s=float(now_s), error=exc)
        return AnswerAt(ready_s=float(now_s) + max(0.0, float(answer.latency_s)), answer=answer)


class StageTimer:
    """Wall time per stage over a trial."""

    def __init__(self) -> None:
        self.total = {k: 0.0 for k in STAGES}
        self.count = {k: 0 for k in STAGES}

    def add(self, stage: str, ms: float) -> None:
        """Add one measurement (ms)."""
        self.total[stage] += ms
        self.count[stage] += 1

    def as_dict(self) -> dict[str, dict[str, float]]:
        """``{stage: {"total_ms", "count"}}``."""
        return {k: {"total_ms": self.total[k], "count": float(self.count[k])} for k in STAGES}


@dataclass
class _Samples:
    t: list[float] = field(default_factory=list)
    p: list[float] = field(default_factory=list)
    manual: list[bool] = field(default_factory=list)
    held: list[bool] = field(default_factory=list)
    caution: list[bool] = field(default_factory=list)
    xy: list[tuple[float, float]] = field(default_factory=list)


class ClosedLoop:
    """One trial's environment: the simulator, the navigator, the operator and the watchdog.

    Args:
        env: the simulator (world, robot, LiDAR).
        nav: the navigator, built with this loop's :attr:`clock`.
        operator: the operator model.
        path: the taught path (for true progress).
        cfg: the configuration.
        opts: closed-loop options (tick rates, watchdog times, recorder, progress callback).
        clock: the navigator's clock, set from the simulator's time before every tick.
        recorder: a trial bag recorder (or None).
        can_plan: the operator's hand-back test (the robot's own geometric costmap and a fresh
            C-BIT* plan from its current scan); None: the operator drives past the blockage.
        real_answers: the assessor answers in real time (a VLM endpoint, not the simulated VLM):
            while one of its queries is in flight the simulator's clock runs no faster than the
            wall clock, so the answer's real latency is what the robot waits in the simulation.
    """

    def __init__(
        self,
        env: SimEnvironment,
        nav: Navigator,
        operator: Operator,
        path: Any,
        cfg: PivotConfig,
        opts: TrialOptions,
        *,
        clock: ManualClock,
        recorder: Any = None,
        can_plan: Callable[[], bool] | None = None,
        real_answers: bool = False,
    ) -> None:
        self.env, self.nav, self.op, self.path, self.cfg, self.opts = env, nav, operator, path, cfg, opts
        self.clock, self.recorder, self.can_plan = clock, recorder, can_plan
        self.real_answers = real_answers
        self._pace_from: tuple[float, float] | None = None
        self._scan: Any = None
        self.scans = 0
        self.timer = StageTimer()
        self.samples = _Samples()
        self.interventions: list[InterventionRecord] = []
        self.collisions: list[dict[str, Any]] = []
        self.ticks = 0
        self.tick_ms: list[float] = []
        self.completed = False
        self._p_true = 0.0

    # ------------------------------------------------------------------ dm_control-style API
    def reset(self) -> None:
        """Start the trial at the route start."""
        self.env.reset()
        self.clock.set(float(self.env.time_s))
        self._p_true = 0.0
        self._last_tick = (-np.inf, -np.inf)
        self._progress = (float(self.env.time_s), 0.0)
        self._cmd = (0.0, 0.0)
        self._in_collision, self._collision_t = False, 0.0
        self._sample()

    def step(self) -> bool:
        """One control period; returns False when the trial is over (route end)."""
        env, nav, opts = self.env, self.nav, self.opts
        if self.real_answers:
            self._pace()
        if self._tick_due():
            step = self._tick()
            if step.done:
                self.completed = True
                return False
            if step.intervention is not None:
                self.takeover(step.intervention)
                return True
            self._cmd = (step.v, step.omega)
        else:
            self._cmd = nav.control(env.pose)
        t0 = time.perf_counter()
        res = env.step(self._cmd[0], self._cmd[1], opts.control_dt_s)
        self.clock.set(float(env.time_s))
        self.timer.add("sim", (time.perf_counter() - t0) * 1e3)
        self._sample()
        self._watchdog(bool(res.collided))
        if self._p_true >= self.path.length - self.cfg.navigation.goal_tolerance_m:
            self.completed = True
            return False
        return True

    def takeover(self, request: Any, *, collision: bool = False) -> None:
        """The operator drives until it hands back; the navigator resumes.

        A takeover after a collision is recorded as a safety failure (``collision``), never as
        a (true-positive) intervention.
        """
        s = self.samples
        s.manual[-1] = True  # the step from here to the handover is the operator's
        takeover = self.op.take_over(self.env, request, p_m=self.true_progress(), can_plan=self.can_plan)
        record = takeover.record
        if collision:
            record = replace(record, true_positive=False, collision=True)
        self.interventions.append(record)
        self.clock.set(float(self.env.time_s))
        # A takeover may be tens of metres long: progress is searched again from the handover.
        self._p_true = max(0.0, float(takeover.p_end_m) - 1.0)
        self._sample()
        self.nav.resume(self.env.pose, float(self.env.time_s), p_m=float(takeover.p_end_m))
        self._progress = (float(self.env.time_s), self._p_true)
        self._last_tick = (-np.inf, -np.inf)

    def true_progress(self) -> float:
        """Ground-truth progress along the taught path (m)."""
        x, y = self.env.true_pose[0], self.env.true_pose[1]
        self._p_true = float(self.path.project(float(x), float(y), last_p=self._p_true)[0])
        return self._p_true

    def track(self, route_end: float) -> Track:
        """The samples as a :class:`Track` (a completed route counts as driven to its end)."""
        s = self.samples
        if self.completed and s.p[-1] < route_end:
            # Within the goal tolerance the route counts as driven (autonomously) to its end.
            s.t.append(s.t[-1])
            s.p.append(route_end)
            s.manual.append(False)
            s.held.append(False)
            s.caution.append(False)
            s.xy.append(s.xy[-1])
        return Track(
            t_s=np.asarray(s.t), p_m=np.asarray(s.p), manual=np.asarray(s.manual, bool),
            xy=np.asarray(s.xy).reshape(-1, 2), held=np.asarray(s.held, bool),
            caution=np.asarray(s.caution, bool),
        )  # fmt: skip

    # ------------------------------------------------------------------ internals
    def _tick_due(self) -> bool:
        env, opts = self.env, self.opts
        d, t = self._last_tick
        if env.distance_m - d >= opts.tick_distance_m or env.time_s - t >= opts.tick_period_s:
            return True
        # Holding for an answer: tick as soon as it is in.
        return self.nav.state is NavState.WAITING and self.nav.answers_ready(float(env.time_s))

    def _pace(self) -> None:
        """While a real answer is in flight, keep the simulator's clock behind the wall clock."""
        desk = self.nav.desk
        if desk is None or not desk.inflight:
            self._pace_from = None
            return
        sim_t, wall_t = float(self.env.time_s), time.monotonic()
        if self._pace_from is None:
            self._pace_from = (sim_t, wall_t)
            return
        ahead = (sim_t - self._pace_from[0]) - (wall_t - self._pace_from[1])
        while ahead > 0 and not self.nav.answers_ready(sim_t):
            time.sleep(min(ahead, 0.01))
            ahead = (sim_t - self._pace_from[0]) - (time.monotonic() - self._pace_from[1])

    def _tick(self) -> NavStep:
        env, nav = self.env, self.nav
        t0 = time.perf_counter()
        if self._scan is None or nav.wants_scan(env.pose, float(env.time_s)):
            self._scan = env.scan()  # (a held robot between planning ticks ignores its scan)
            self.scans += 1
        scan = self._scan
        self.timer.add("scan", (time.perf_counter() - t0) * 1e3)
        self.clock.set(float(env.time_s))
        t0 = time.perf_counter()
        step = nav.tick(scan, env.pose, env.sensor_pose())
        self.tick_ms.append((time.perf_counter() - t0) * 1e3)
        self.ticks += 1
        for k in ("costmap", "plan", "views", "assessor"):
            if step.timings_ms.get(k, 0.0) > 0.0 or k in ("costmap", "plan"):
                self.timer.add(k, step.timings_ms.get(k, 0.0))
        self._last_tick = (env.distance_m, env.time_s)
        if self.recorder is not None and step.costmap is not None:
            t_ns = int(env.time_s * 1e9)
            force = bool(step.queries or step.submitted) or step.intervention is not None
            self.recorder.costmap(t_ns, step.costmap, force=force)
            if step.plan is not None and not step.reused_plan:
                self.recorder.plan(t_ns, step.plan, force=bool(step.queries))  # new plans only
        if self.opts.progress is not None:
            self.opts.progress(self._p_true, self.path.length)
        return step

    def _sample(self) -> None:
        s, env, nav = self.samples, self.env, self.nav
        s.t.append(float(env.time_s))
        s.p.append(self.true_progress())
        s.manual.append(False)
        s.held.append(nav.state is NavState.WAITING)
        s.caution.append(nav.state is NavState.NOMINAL and nav.speed_limit is not None)
        tp = env.true_pose
        s.xy.append((float(tp[0]), float(tp[1])))

    def _watchdog(self, collided: bool) -> None:
        env, nav, opts = self.env, self.nav, self.opts
        now = float(env.time_s)
        if collided and not self._in_collision:
            self._collision_t = now
            xy = self.samples.xy[-1]
            self.collisions.append({"t_s": now, "p_m": self._p_true, "x": xy[0], "y": xy[1]})
        self._in_collision = collided
        if self._p_true - self._progress[1] >= 0.3 or nav.state is not NavState.NOMINAL:
            self._progress = (now, self._p_true)
        reason = None
        if self._in_collision and now - self._collision_t >= opts.collision_s:
            reason = "collision"  # the footprint is pressed against an object (a bumper would tell)
        elif now - self._progress[0] >= opts.stuck_s:
            reason = "stuck"  # following a plan but going nowhere
        if reason is None:
            return
        req = nav.request_intervention(env.pose, now, reason=reason, ahead_m=2.0)
        self.takeover(req, collision=reason == "collision")
        if self.collisions and reason == "collision":
            self.collisions[-1]["intervention"] = len(self.interventions) - 1
        self._in_collision = False
