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

import enum
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from pivot_nav.cloud import PointCloud
from pivot_nav.costmap import Costmap
from pivot_nav.errors import PivotError
from pivot_nav.sim.evaluation import InterventionRecord, Track, TrialMetrics, trial_metrics
from pivot_nav.sim.operator import Operator, geometric_check

__all__ = [
    "FAULTS",
    "METHODS",
    "FaultyAssessor",
    "NavBagRecorder",
    "TrialError",
    "TrialOptions",
    "TrialResult",
    "make_trial_assessor",
    "run_trial",
]

METHODS = ("geometry", "pivot")
FAULTS = ("vlm-timeout", "vlm-garbage")
STAGES = ("scan", "costmap", "plan", "views", "assessor", "sim")
"""Timed stages of a trial: the navigator's per-tick stages and the simulator's stepping ("sim")."""


class TrialError(PivotError, ValueError):
    """A trial was asked for with an unknown method, fault or assessor."""


# ----------------------------------------------------------------------------- options/results
@dataclass
class TrialOptions:
    """How the closed loop is run (speed/fidelity trade-offs; none of this changes the navigator).

    Attributes:
        control_dt_s: simulator step and tracker period (s).
        tick_distance_m: a new scan (and navigator cycle) after this much driving (m).
        tick_period_s: ... or after this much time (s), e.g. while standing.
        max_time_s: give up after this much simulated time (s); None: 6x the route at cruise
            speed plus 20 min.
        stuck_s: no progress (< 0.3 m) for this long while following a plan -> operator (s).
        collision_s: the footprint pressed against an object for this long -> operator, with
            reason "collision" (s).
        bag: write the trial's bag here (a new path); None: no bag.
        bag_scan_every: write every n-th scan.
        bag_costmap_every: write every n-th costmap and every n-th newly computed plan (a plan
            followed again without a planner call is not written again).
        odom_period_s: odometry (and /tf) period in the bag (s).
        views_dir: save the five views of each query here (None: not saved).
        progress: called with (route progress m, route length m) after each tick.
    """

    control_dt_s: float = 0.25
    tick_distance_m: float = 1.0
    tick_period_s: float = 1.0
    max_time_s: float | None = None
    stuck_s: float = 30.0
    collision_s: float = 3.0
    bag: Path | None = None
    bag_scan_every: int = 40
    bag_costmap_every: int = 5
    odom_period_s: float = 1.0
    views_dir: Path | None = None
    progress: Callable[[float, float], None] | None = None


@dataclass
class TrialResult:
    """Everything one trial produced (picklable: crosses process boundaries)."""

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
            "planner_calls": self.planner_calls,
            "plan_reuses": self.plan_reuses,
            "cpu_s": self.cpu_s,
            "timings": self.timings,
            "metrics": self.metrics.to_dict(),
            "interventions": [iv.to_dict() for iv in self.interventions],
            "queries": self.queries,
            "collisions": self.collisions,
            "bag": self.bag,
        }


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

    def assess(self, query: Any) -> Any:
        """Fail the way the fault says."""
        from pivot_nav.semantic import AssessorTimeout
        from pivot_nav.semantic.assessment import parse_answer

        if self.fault == "vlm-timeout":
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
class NavBagRecorder:
    """A cheap ROS 2 bag for closed-loop trials.

    It is a simulator recorder (scans decimated, odometry at ``odom_period_s``, battery and
    commands at the same period, IMU left out to keep trials fast) and also takes the
    navigator's costmaps, plans and JSON events.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        scan_every: int = 10,
        costmap_every: int = 5,
        odom_period_s: float = 1.0,
        storage: Literal["mcap", "sqlite3"] = "mcap",
    ) -> None:
        from pivot_nav.io import BagWriter

        self.path = Path(path)
        self._w = BagWriter(self.path, storage=storage)
        self._w.open()
        self._ts = self._w.typestore
        self._T = self._ts.types
        self.scan_every = max(1, int(scan_every))
        self.costmap_every = max(1, int(costmap_every))
        self.period_ns = int(odom_period_s * 1e9)
        self._n_scan = 0
        self._n_map = 0
        self._n_plan = 0
        self._last = {"odom": -(10**18), "battery": -(10**18), "cmd": -(10**18)}
        self.counts: dict[str, int] = {}
        self._closed = False

    def _header(self, t_ns: int, frame: str) -> Any:
        from pivot_nav.cloud.ros import make_header

        return make_header(self._ts, int(t_ns), frame)

    def _write(self, topic: str, msgtype: str, t_ns: int, msg: Any) -> None:
        self._w.write(topic, msgtype, int(t_ns), msg)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def _due(self, key: str, t_ns: int) -> bool:
        if t_ns - self._last[key] >= self.period_ns:
            self._last[key] = t_ns
            return True
        return False

    # simulator Recorder protocol
    def battery(self, t_ns: int, voltage: float, current: float) -> None:
        """Battery state at the odometry period."""
        if not self._due("battery", int(t_ns)):
            return
        nan = float("nan")
        msg = self._T["sensor_msgs/msg/BatteryState"](
            header=self._header(t_ns, "base_link"),
            voltage=float(voltage),
            temperature=nan,
            current=-float(current),
            charge=nan,
            capacity=nan,
            design_capacity=nan,
            percentage=nan,
            power_supply_status=2,
            power_supply_health=1,
            power_supply_technology=0,
            present=True,
            cell_voltage=np.zeros(0, dtype=np.float32),
            cell_temperature=np.zeros(0, dtype=np.float32),
            location="main",
            serial_number="",
        )
        self._write("/battery", "sensor_msgs/msg/BatteryState", t_ns, msg)

    def imu(self, t_ns: Any, accel: Any, gyro: Any, quat: Any) -> None:
        """IMU is left out of trial bags (use ``pivot teach`` for grounding data)."""

    def cmd(self, t_ns: int, v: float, omega: float) -> None:
        """Commanded velocity at the odometry period."""
        if not self._due("cmd", int(t_ns)):
            return
        T = self._T
        tw = T["geometry_msgs/msg/Twist"](linear=self._vec(v, 0.0, 0.0), angular=self._vec(0.0, 0.0, omega))
        msg = T["geometry_msgs/msg/TwistStamped"](header=self._header(t_ns, "base_link"), twist=tw)
        self._write("/cmd_vel", "geometry_msgs/msg/TwistStamped", t_ns, msg)

    def _vec(self, x: float, y: float, z: float) -> Any:
        return self._T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))

    def _pose(self, x: float, y: float, z: float, quat: NDArray[np.float64]) -> Any:
        T = self._T
        return T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z)),
            orientation=T["geometry_msgs/msg/Quaternion"](
                x=float(quat[0]), y=float(quat[1]), z=float(quat[2]), w=float(quat[3])
            ),
        )

    def odom(self, t_ns: int, pose: Any, quat: Any, v: float, omega: float) -> None:
        """Odometry and odom -> base_link on /tf at the odometry period."""
        if not self._due("odom", int(t_ns)):
            return
        T = self._T
        q = np.asarray(quat, dtype=np.float64)
        cov = np.zeros(36, dtype=np.float64)
        pwc = T["geometry_msgs/msg/PoseWithCovariance"](
            pose=self._pose(pose[0], pose[1], pose[2], q), covariance=cov
        )
        twc = T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=self._vec(v, 0, 0), angular=self._vec(0, 0, omega)),
            covariance=cov,
        )
        msg = T["nav_msgs/msg/Odometry"](
            header=self._header(t_ns, "odom"), child_frame_id="base_link", pose=pwc, twist=twc
        )
        self._write("/odom", "nav_msgs/msg/Odometry", t_ns, msg)
        tf = T["geometry_msgs/msg/TransformStamped"](
            header=self._header(t_ns, "odom"),
            child_frame_id="base_link",
            transform=T["geometry_msgs/msg/Transform"](
                translation=self._vec(pose[0], pose[1], pose[2]),
                rotation=T["geometry_msgs/msg/Quaternion"](
                    x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
                ),
            ),
        )
        self._write("/tf", "tf2_msgs/msg/TFMessage", t_ns, T["tf2_msgs/msg/TFMessage"](transforms=[tf]))

    def scan(self, t_ns: int, cloud: PointCloud) -> None:
        """Every ``scan_every``-th scan as PointCloud2 (x, y, z, intensity, material)."""
        self._n_scan += 1
        if (self._n_scan - 1) % self.scan_every:
            return
        from pivot_nav.cloud.ros import encode_pointcloud2

        bare = PointCloud(
            xyz=cloud.xyz,
            intensity=cloud.intensity,
            shape=cloud.shape,
            fields={"material": cloud.fields["material"]} if "material" in cloud.fields else {},
            frame_id=cloud.frame_id,
        )
        msg = encode_pointcloud2(bare, self._ts, stamp_ns=int(t_ns), frame_id="os_sensor")
        self._write("/ouster/points", "sensor_msgs/msg/PointCloud2", t_ns, msg)

    # navigator topics
    def costmap(self, t_ns: int, costmap: Costmap, *, force: bool = False) -> None:
        """Every ``costmap_every``-th costmap (and every forced one) as nav_msgs/OccupancyGrid."""
        self._n_map += 1
        if not force and (self._n_map - 1) % self.costmap_every:
            return
        T = self._T
        h, w = costmap.shape
        info = T["nav_msgs/msg/MapMetaData"](
            map_load_time=T["builtin_interfaces/msg/Time"](sec=int(t_ns // 10**9), nanosec=int(t_ns % 10**9)),
            resolution=float(costmap.resolution),
            width=int(w),
            height=int(h),
            origin=self._pose(costmap.origin[0], costmap.origin[1], 0.0, np.array([0.0, 0.0, 0.0, 1.0])),
        )
        msg = T["nav_msgs/msg/OccupancyGrid"](
            header=self._header(t_ns, costmap.frame_id),
            info=info,
            data=np.ascontiguousarray(costmap.to_occupancy_grid().reshape(-1), dtype=np.int8),
        )
        self._write("/navigation/costmap", "nav_msgs/msg/OccupancyGrid", t_ns, msg)

    def plan(self, t_ns: int, plan: Any, *, force: bool = False) -> None:
        """Every ``costmap_every``-th plan as nav_msgs/Path."""
        self._n_plan += 1
        if not force and (self._n_plan - 1) % self.costmap_every:
            return
        T = self._T
        xy = np.asarray(plan.xy, dtype=np.float64).reshape(-1, 2)
        yaw = np.asarray(plan.yaw, dtype=np.float64).reshape(-1)
        header = self._header(t_ns, "odom")
        poses = [
            T["geometry_msgs/msg/PoseStamped"](
                header=header,
                pose=self._pose(x, y, 0.0, np.array([0.0, 0.0, np.sin(a / 2), np.cos(a / 2)])),
            )
            for (x, y), a in zip(xy, yaw, strict=False)
        ]
        self._write(
            "/navigation/plan", "nav_msgs/msg/Path", t_ns, T["nav_msgs/msg/Path"](header=header, poses=poses)
        )

    def event(self, t_ns: int, topic: str, obj: dict[str, Any]) -> None:
        """A JSON event as std_msgs/String on ``topic``."""
        msg = self._T["std_msgs/msg/String"](data=json.dumps(obj, default=_json_default))
        self._write(topic, "std_msgs/msg/String", t_ns, msg)

    def close(self) -> None:
        """Finish the bag."""
        if not self._closed:
            self._w.close()
            self._closed = True


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, enum.Enum):
        return o.value
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


EVENT_TOPICS = {
    "query": "/navigation/assessment",
    "reuse": "/navigation/assessment",
    "intervention": "/navigation/intervention",
    "resume": "/navigation/intervention",
    "transition": "/navigation/state",
    "replan": "/navigation/state",
}


# ----------------------------------------------------------------------------- the trial
class _Timer:
    def __init__(self) -> None:
        self.total = {k: 0.0 for k in STAGES}
        self.count = {k: 0 for k in STAGES}

    def add(self, stage: str, ms: float) -> None:
        self.total[stage] += ms
        self.count[stage] += 1

    def as_dict(self) -> dict[str, dict[str, float]]:
        return {k: {"total_ms": self.total[k], "count": float(self.count[k])} for k in STAGES}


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
    """Drive the taught route of ``scenario`` with the navigator in the loop.

    Args:
        scenario: a ``pivot_nav.sim.scenario.Scenario`` (world, taught path, segments, ground truth).
        method: "geometry" (semantic level off) or "pivot".
        seed: seed of the environment (sensor noise, robot response, simulated VLM noise).
        cfg: ``PivotConfig`` (defaults when None).
        options: closed-loop options (:class:`TrialOptions`).
        assessor: the assessor to use for "pivot"; default :func:`make_trial_assessor` with
            ``assessor_name`` and ``fault``.
        operator: the operator model; default :class:`Operator` on the scenario.

    Raises:
        TrialError: unknown method or fault.
    """
    from pivot_nav.config import PivotConfig
    from pivot_nav.navigation import Navigator, NavState
    from pivot_nav.planning import TaughtPath
    from pivot_nav.sim.env import SimEnvironment

    if method not in METHODS:
        raise TrialError(f"unknown method {method!r}; accepted: {', '.join(METHODS)}")
    if fault is not None and fault not in FAULTS:
        raise TrialError(f"unknown fault {fault!r}; accepted: {', '.join(FAULTS)}")
    cfg = (cfg or PivotConfig()).model_copy(deep=True)
    opts = options or TrialOptions()
    wall0 = time.perf_counter()
    cpu0 = time.process_time()
    pivot = method == "pivot"
    cfg.navigation.semantic = pivot
    if pivot and assessor is None:
        assessor = make_trial_assessor(scenario, cfg, name=assessor_name, fault=fault, seed=seed)
    recorder = (
        NavBagRecorder(
            opts.bag,
            scan_every=opts.bag_scan_every,
            costmap_every=opts.bag_costmap_every,
            odom_period_s=opts.odom_period_s,
        )
        if opts.bag is not None
        else None
    )
    env = SimEnvironment(scenario, cfg, seed=seed, recorder=recorder)
    env.reset()
    path = TaughtPath.from_points(np.asarray(scenario.taught_path, dtype=np.float64))
    op = operator or Operator.from_config(scenario, path, cfg)
    can_plan = geometric_check(env, path, cfg)

    def on_event(ev: Any) -> None:
        if recorder is not None and ev.kind in EVENT_TOPICS:
            recorder.event(int(ev.t_s * 1e9), EVENT_TOPICS[ev.kind], ev.to_dict())

    nav = Navigator(
        path,
        cfg,
        assessor=assessor if pivot else None,
        semantic=pivot,
        views_dir=opts.views_dir,
        on_event=on_event,
    )
    max_time = (
        opts.max_time_s
        if opts.max_time_s is not None
        else 6.0 * path.length / cfg.navigation.cruise_speed + 1200
    )
    timer = _Timer()
    ts: list[float] = []
    ps: list[float] = []
    manual: list[bool] = []
    xys: list[tuple[float, float]] = []
    interventions: list[InterventionRecord] = []
    collisions: list[dict[str, Any]] = []
    p_true = 0.0

    def true_progress(hint: float | None = None) -> float:
        nonlocal p_true
        if hint is not None:  # after a takeover: project around the handover point
            p_true = max(0.0, float(hint) - 1.0)
        x, y = env.true_pose[0], env.true_pose[1]
        p_true = float(path.project(float(x), float(y), last_p=p_true)[0])
        return p_true

    def sample() -> None:
        ts.append(float(env.time_s))
        ps.append(true_progress())
        manual.append(False)
        tp = env.true_pose
        xys.append((float(tp[0]), float(tp[1])))

    def wait(seconds: float) -> None:
        remaining = float(seconds)
        while remaining > 1e-9:
            dt = min(1.0, remaining)
            env.step(0.0, 0.0, dt)
            remaining -= dt

    sample()
    last_tick_d, last_tick_t = -np.inf, -np.inf
    progress_t, progress_p = float(env.time_s), p_true
    v_cmd = omega_cmd = 0.0
    ticks = 0
    in_collision = False
    collision_t = 0.0
    completed = False
    while env.time_s < max_time:
        due = (env.distance_m - last_tick_d >= opts.tick_distance_m) or (
            env.time_s - last_tick_t >= opts.tick_period_s
        )
        if due:
            t0 = time.perf_counter()
            scan = env.scan()
            timer.add("scan", (time.perf_counter() - t0) * 1e3)
            step = nav.tick(scan, env.pose, env.sensor_pose(), float(env.time_s))
            ticks += 1
            for k in ("costmap", "plan", "views", "assessor"):
                if step.timings_ms.get(k, 0.0) > 0.0 or k in ("costmap", "plan"):
                    timer.add(k, step.timings_ms.get(k, 0.0))
            last_tick_d, last_tick_t = env.distance_m, env.time_s
            t_ns = int(env.time_s * 1e9)
            if recorder is not None and step.costmap is not None:
                recorder.costmap(
                    t_ns, step.costmap, force=bool(step.queries) or step.intervention is not None
                )
                if step.plan is not None and not getattr(step, "reused_plan", False):
                    recorder.plan(t_ns, step.plan, force=bool(step.queries))  # new plans only
            if opts.progress is not None:
                opts.progress(p_true, path.length)
            if step.done:
                completed = True
                break
            stood = step.wait_s
            if step.queries or (nav.events and nav.events[-1].kind in ("replan", "reuse")):
                stood += step.timings_ms.get("plan", 0.0) / 1e3
            if step.queries:
                wait(stood)
            if step.intervention is not None:
                _take_over(
                    op, env, nav, step.intervention, manual, interventions, sample, true_progress, can_plan
                )
                progress_t, progress_p = float(env.time_s), p_true
                last_tick_d, last_tick_t = -np.inf, -np.inf
                continue
            v_cmd, omega_cmd = step.v, step.omega
        else:
            v_cmd, omega_cmd = nav.control(env.pose)
        t0 = time.perf_counter()
        res = env.step(v_cmd, omega_cmd, opts.control_dt_s)
        timer.add("sim", (time.perf_counter() - t0) * 1e3)
        sample()
        if res.collided and not in_collision:
            collision_t = float(env.time_s)
            collisions.append({"t_s": collision_t, "p_m": p_true, "x": xys[-1][0], "y": xys[-1][1]})
        in_collision = bool(res.collided)
        if p_true - progress_p >= 0.3:
            progress_t, progress_p = float(env.time_s), p_true
        reason = None
        if in_collision and env.time_s - collision_t >= opts.collision_s:
            # The footprint is pressed against an object (a bumper would tell): a human helps.
            reason = "collision"
        elif env.time_s - progress_t >= opts.stuck_s and nav.state is NavState.NOMINAL:
            # Following a plan but going nowhere: a human helps.
            reason = "stuck"
        if reason is not None:
            req = nav.request_intervention(env.pose, float(env.time_s), reason=reason, ahead_m=2.0)
            _take_over(op, env, nav, req, manual, interventions, sample, true_progress, can_plan)
            if reason == "collision":
                # A collision is a safety failure, never a (true-positive) intervention.
                interventions[-1] = replace(interventions[-1], true_positive=False, collision=True)
                if collisions:
                    collisions[-1]["intervention"] = len(interventions) - 1
            in_collision = False
            progress_t, progress_p = float(env.time_s), p_true
            last_tick_d, last_tick_t = -np.inf, -np.inf
        if p_true >= path.length - cfg.navigation.goal_tolerance_m:
            completed = True
            break
    if recorder is not None:
        recorder.close()
    route_end = max(float(scenario.segments[-1].end_m), path.length)
    if completed and ps[-1] < route_end:
        # Within the goal tolerance the route counts as driven (autonomously) to its end.
        ts.append(ts[-1])
        ps.append(route_end)
        manual.append(False)
        xys.append(xys[-1])
    track = Track(
        t_s=np.asarray(ts),
        p_m=np.asarray(ps),
        manual=np.asarray(manual, bool),
        xy=np.asarray(xys).reshape(-1, 2),
    )
    segments = [(s.name, float(s.start_m), float(s.end_m)) for s in scenario.segments]
    queries = [e.data for e in nav.events if e.kind == "query"]
    metrics = trial_metrics(
        track,
        segments,
        interventions,
        method=method,
        seed=seed,
        collisions=[c["p_m"] for c in collisions],
        vlm_queries=len(queries),
    )
    return TrialResult(
        method=method,
        seed=seed,
        metrics=metrics,
        track=track,
        interventions=interventions,
        queries=queries,
        collisions=collisions,
        events=[e.to_dict() for e in nav.events],
        timings=timer.as_dict(),
        ticks=ticks,
        wall_s=time.perf_counter() - wall0,
        sim_time_s=float(env.time_s),
        completed=completed,
        route_m=float(path.length),
        bag=None if opts.bag is None else str(opts.bag),
        scenario=str(getattr(scenario, "name", "")),
        planner_calls=int(nav.planner_calls),
        plan_reuses=int(nav.plan_reuses),
        cpu_s=time.process_time() - cpu0,
    )


def _take_over(
    op: Operator,
    env: Any,
    nav: Any,
    request: Any,
    manual: list[bool],
    interventions: list[InterventionRecord],
    sample: Callable[[], None],
    true_progress: Callable[..., float],
    can_plan: Callable[[], bool] | None = None,
) -> None:
    manual[-1] = True  # the step from here to the handover is the operator's
    p0 = true_progress()
    takeover = op.take_over(env, request, p_m=p0, can_plan=can_plan)
    interventions.append(takeover.record)
    true_progress(takeover.p_end_m)
    sample()
    # A takeover may be tens of metres long: the navigator's and the planner's progress hints
    # (they search a few metres around the last projection) start again where the operator
    # handed back.
    nav.p_m = max(0.0, float(takeover.p_end_m) - 1.0)
    reset = getattr(nav.planner, "reset", None)
    if callable(reset):
        reset()
    nav.resume(env.pose, float(env.time_s))
