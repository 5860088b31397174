"""The simulated VLM: it sees the query's LiDAR returns inside the ROI, then errs as its error model says.

The answer is drawn from the returns the views show in cyan (:class:`RoiReturns`: the ROI's
returns below :data:`SEEN_MAX_Z`, each with the material the simulated scan hit), never from
world cells the scan did not reach. A non-traversable material (door, branch, person, rock,
wall, fence, car, trunk) with ``n`` returns in the ROI is recognised with probability
``1 - exp(-n / stopper_evidence_points)`` (never at ``n = 0``) and answered no-go, unless it is
overlooked as well (``stopper_miss_rate``); a ROI with fewer than ``min_roi_returns`` returns
is answered no-go ("no-evidence": nothing to clear it on). Otherwise the answer is the
return-weighted physical scores of the traversable returns' materials (power from rolling
resistance, vegetation drag and the grade of the ground returns, vibration from roughness,
slip from slip tendency and grade), with probability ``confusion_rate`` those of another
traversable material, with probability ``false_stop_rate`` a no-go (a stopper that is not
there), plus Gaussian score noise. The default noise gives the paper's R^2 to the window
predictions over drives of the simulated route (:mod:`pivot_nav.sim.vlm_noise`); with
``noise`` null it is ``sd(true scores) * sqrt(1/R^2 - 1)`` per score, the spread taken over the
traversable materials of the table. Score noise and confusion are properties of the terrain
shown, not of the draw (:class:`ErrorField`, correlation length ``noise_length_m``): a VLM
shown the same ground twice errs the same way, and two drives past it see the same error. The
latency of each answer is drawn from a log-normal (median ``latency_s``, shape
``latency_sigma``, at least ``latency_min_s``), reported in ``Assessment.latency_s`` and,
unless ``sleep`` is set, not waited for here: the caller resolves the answer after that
latency on its own clock. Every answer is marked ``simulated=True``, carries the model label
``cfg.model`` and its evidence (``Assessment.evidence``: returns per material, the stopper
recognised, and, for evaluation only, the stoppers under the ROI with no return on them).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.config.sim import SimVlmConfig
from pivot_nav.costmap.polygon import points_in_polygon
from pivot_nav.sim.materials import NO_MATERIAL, MaterialTable
from pivot_nav.sim.robot import GRAVITY
from pivot_nav.sim.world import World
from pivot_nav.transforms import from_frame2d

__all__ = [
    "RATE_FIELDS",
    "SEEN_MAX_Z",
    "ErrorField",
    "RoiReturns",
    "SimAssessor",
    "draw_latency",
    "draws_agree",
    "error_field",
    "evidence_scores",
    "hidden_stoppers",
    "material_scores",
    "recognition_probability",
    "score_noise",
    "sim_assessor_factory",
]

# Normalisers mapping physical parameters to [0, 1] scores. Power and slip grow linearly with
# the effort (rolling resistance + drag) and the slip tendency; the vibration score follows the
# vibration energy (band power grows with the square of roughness at a given speed).
_POWER_FULL = 0.28
_VIB_FULL = 0.035
_VIB_EXPONENT = 2.0
_SLIP_FULL = 0.35


def material_scores(materials: MaterialTable, *, mass: float = 280.0) -> NDArray[np.float64]:
    """Noise-free (power, vibration, slip) scores (M, 3) of every material id."""
    effort = materials.rolling_resistance + materials.drag / (mass * GRAVITY)
    out = np.stack(
        [
            np.clip(effort / _POWER_FULL, 0.0, 1.0),
            np.clip(materials.roughness / _VIB_FULL, 0.0, 1.0) ** _VIB_EXPONENT,
            np.clip(materials.slip / _SLIP_FULL, 0.0, 1.0),
        ],
        axis=1,
    )
    out[~materials.traversable] = 1.0
    return out


def score_noise(cfg: SimVlmConfig, materials: MaterialTable, *, mass: float = 280.0) -> NDArray[np.float64]:
    """Score noise standard deviation (3,) of (power, vibration, slip).

    ``cfg.noise`` when set (the default: solved for the paper's R^2 over the route by
    :func:`pivot_nav.sim.vlm_noise.noise_for_r2`); when null, from the R^2 of ``cfg.score_r2``
    by the closed form for unclipped scores: a prediction that is the true score plus
    independent noise has R^2 = var(true) / (var(true) + sigma^2), so sigma = sd(true)
    sqrt(1/R^2 - 1), with sd(true) the spread of the noise-free scores over the traversable
    materials of the table. Over the route this is much noisier than the R^2 says for
    vibration and slip (most windows are benign and clip at 0).
    """
    given = cfg.noise_per_score
    if given is not None:
        return np.asarray(given, dtype=np.float64)
    table = material_scores(materials, mass=mass)[materials.traversable]
    spread = table.std(axis=0, ddof=1) if table.shape[0] > 1 else np.zeros(3)
    r2 = np.asarray(cfg.score_r2, dtype=np.float64)
    return np.asarray(spread * np.sqrt(1.0 / r2 - 1.0), dtype=np.float64)


class ErrorField:
    """The simulated VLM's errors over the ground: smooth Gaussian fields seeded per world.

    Five unit-variance fields (noise of power, vibration and slip; whether the material is
    confused; which material it is confused with) with squared-exponential correlation of
    length ``length_m``, drawn as random Fourier features (``features`` cosines each). The
    answer for a ROI takes their values at the ROI's centre, so asking about the same terrain
    again, or from another drive past it, gives the same error.
    """

    CHANNELS = 5

    def __init__(self, *, seed: int, length_m: float, features: int = 256) -> None:
        if not length_m > 0:
            raise ValueError(f"ErrorField needs length_m > 0, got {length_m}")
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 7227]))
        self.length_m = float(length_m)
        self._omega = rng.standard_normal((self.CHANNELS, features, 2)) / self.length_m
        self._phase = rng.uniform(0.0, 2.0 * np.pi, (self.CHANNELS, features))
        self._scale = math.sqrt(2.0 / features)

    def at(self, xy: Any) -> NDArray[np.float64]:
        """The five field values (standard normal marginals) at a world point."""
        p = np.asarray(xy, dtype=np.float64).reshape(2)
        return np.asarray(self._scale * np.cos(self._omega @ p + self._phase).sum(axis=1), dtype=np.float64)

    @staticmethod
    def uniform(z: float) -> float:
        """A field value mapped to a uniform in [0, 1) (the standard normal CDF)."""
        return min(0.5 * (1.0 + math.erf(z / math.sqrt(2.0))), 1.0 - 1e-12)


def error_field(cfg: SimVlmConfig, seed: int) -> ErrorField | None:
    """The error field of ``cfg`` for a seed (None when ``noise_length_m`` is 0: per-query draws)."""
    return ErrorField(seed=seed, length_m=cfg.noise_length_m) if cfg.noise_length_m > 0 else None


#: Returns higher than this above the ground under the robot are not what it drives into
#: (canopy, the top of a wall seen from afar); a Warthog is 0.83 m tall. The simulated VLM
#: judges the ROI's returns below this cut.
SEEN_MAX_Z = 1.2


@dataclass(frozen=True)
class RoiReturns:
    """The LiDAR returns a query shows inside its ROI (the cyan points), below :data:`SEEN_MAX_Z`.

    Attributes:
        material: (n,) material id of each return (the simulated scan's ground truth).
        xyz: (n, 3) the returns in the gravity-aligned robot frame of the query.
    """

    material: NDArray[np.intp]
    xyz: NDArray[np.float64]

    @staticmethod
    def of(query: Any) -> RoiReturns:
        """The returns of a :class:`~pivot_nav.semantic.Query` inside its ROI (none when its
        cloud carries no ``material`` field: a real scan shows the simulated VLM nothing)."""
        cloud = getattr(query, "cloud", None)
        if cloud is None or "material" not in cloud.fields:
            return RoiReturns(np.zeros(0, dtype=np.intp), np.zeros((0, 3)))
        xyz = np.asarray(cloud.xyz, dtype=np.float64).reshape(-1, 3)
        mat = np.asarray(cloud.fields["material"]).reshape(-1)
        inside = np.asarray(query.roi_points_mask(), dtype=bool)
        with np.errstate(invalid="ignore"):
            inside &= xyz[:, 2] <= SEEN_MAX_Z
        return RoiReturns(np.asarray(mat[inside], dtype=np.intp), xyz[inside])

    def __len__(self) -> int:
        return int(self.material.shape[0])


def recognition_probability(n: int | NDArray[np.int64], evidence_points: float) -> NDArray[np.float64]:
    """Probability that a stopper with ``n`` returns in the ROI is recognised: ``1 - exp(-n / k)``
    with ``k = evidence_points`` (0 at ``n = 0``: nothing is named that the LiDAR did not hit)."""
    n_arr = np.maximum(np.asarray(n, dtype=np.float64), 0.0)
    return np.asarray(-np.expm1(-n_arr / float(evidence_points)), dtype=np.float64)


#: A grade is judged from at least this many ground returns spanning at least
#: :data:`_GRADE_MIN_SPAN_M` along the heading; fewer show no slope (a plane through a few
#: clustered points is noise, not a grade).
_GRADE_MIN_POINTS = 10
_GRADE_MIN_SPAN_M = 1.0


def _returns_grade(materials: MaterialTable, returns: RoiReturns, heading: float) -> float:
    """Uphill grade along ``heading`` (robot frame) of the plane fitted to the ROI's ground returns
    (solid traversable surfaces: vegetation returns are not the ground); 0 when they are fewer
    than :data:`_GRADE_MIN_POINTS` or span less than :data:`_GRADE_MIN_SPAN_M` along the heading."""
    mid = returns.material
    ok = (mid >= 0) & (mid < len(materials))
    ground = np.zeros(mid.shape[0], dtype=bool)
    ground[ok] = materials.traversable[mid[ok]] & (materials.porosity[mid[ok]] >= 1.0)
    pts = returns.xyz[ground]
    if pts.shape[0] < _GRADE_MIN_POINTS:
        return 0.0
    along = pts[:, 0] * np.cos(heading) + pts[:, 1] * np.sin(heading)
    if float(np.ptp(along)) < _GRADE_MIN_SPAN_M:
        return 0.0
    c = pts[:, :2] - pts[:, :2].mean(axis=0)
    a = np.column_stack([c, np.ones(len(c))])
    if np.linalg.matrix_rank(a) < 3:
        return 0.0
    coef = np.linalg.lstsq(a, pts[:, 2], rcond=None)[0]
    return float(coef[0] * np.cos(heading) + coef[1] * np.sin(heading))


def evidence_scores(
    world: World,
    returns: RoiReturns,
    rng: np.random.Generator,
    cfg: SimVlmConfig | None = None,
    *,
    mass: float = 280.0,
    heading: float = 0.0,
    slope_slip_gain: float = 0.5,
    centre_xy: Any = None,
    field: ErrorField | None = None,
    draws: list[tuple[str, float]] | None = None,
    parts: dict[str, NDArray[np.float64]] | None = None,
    evidence: dict[str, Any] | None = None,
) -> tuple[float, float, float, str]:
    """Noisy (power, vibration, slip) from the ROI's LiDAR returns, and the material answered for.

    The answer is drawn from ``returns`` only (never from world cells the scan did not hit):

    - fewer than ``cfg.min_roi_returns`` returns: nothing to judge, answered no-go (material
      ``"no-evidence"``): a region the VLM was shown no points of is never cleared;
    - a non-traversable material with ``n`` returns (all such returns together) is recognised
      with probability ``1 - exp(-n / cfg.stopper_evidence_points)`` (never at ``n = 0``), then
      overlooked with probability ``cfg.stopper_miss_rate``; recognised, the answer is the
      stopper's (scores near 1 with ``cfg.stopper_noise``);
    - otherwise the return-weighted scores of the traversable returns' materials (ground returns
      included), with probability ``cfg.confusion_rate`` those of another traversable material,
      with probability ``cfg.false_stop_rate`` a no-go (``"false-stop"``), plus the score noise
      (:func:`score_noise` plus ``cfg.noise_relative`` per unit score). A stopper that was not
      recognised is answered as the traversable returns around it; with none, as "no-evidence".

    The uphill grade along ``heading`` (rad, robot frame: 0 is the robot's +x) of the plane
    through the ground returns adds to power (grade resistance) and slip (``slope_slip_gain``
    per unit grade), as the robot model has it. With ``field`` the score noise and the
    confusion come from the error field at ``centre_xy`` (world) instead of ``rng``.

    ``draws`` gets one ``(rate field, u)`` per rate the answer was decided on (see
    :func:`draws_agree`); ``parts`` the pieces of a traversable answer (``"truth"`` noise-free
    scores, ``"base"`` the scores the noise is added to, ``"z"`` the unit noise); ``evidence``
    what the answer was drawn from: ``returns`` (material name: count), ``stopper_returns``,
    ``recognise_p``, ``stopper`` (the stopper recognised, or None) and ``answer`` (the material
    answered for).
    """
    cfg = cfg or SimVlmConfig()
    mats = world.materials
    table = material_scores(mats, mass=mass)
    mid = returns.material
    mid = mid[(mid >= 0) & (mid < len(mats)) & (mid != NO_MATERIAL)]
    ids, counts = np.unique(mid, return_counts=True)
    trav = mats.traversable[ids] if ids.size else np.zeros(0, dtype=bool)
    n_stop = int(counts[~trav].sum())
    n_all = int(counts.sum())
    # Every draw is made whatever the branch, so one query's answer does not shift the random
    # stream of the next.
    u_miss, u_conf, u_false = rng.uniform(size=3)
    noise = rng.standard_normal(3)
    u_which = float(rng.uniform())
    u_seen = float(rng.uniform())
    score_z = noise
    if field is not None and centre_xy is not None:
        z = field.at(centre_xy)
        score_z, u_conf, u_which = z[:3], field.uniform(float(z[3])), field.uniform(float(z[4]))
    empty = n_all < cfg.min_roi_returns
    p_seen = float(recognition_probability(n_stop, cfg.stopper_evidence_points))
    recognised = not empty and n_stop > 0 and u_seen < p_seen
    ev: dict[str, Any] = {
        "returns": {mats.name(int(i)): int(c) for i, c in zip(ids, counts, strict=True)},
        "stopper_returns": n_stop,
        "recognise_p": round(p_seen, 4),
        "stopper": None,
    }
    if evidence is not None:
        evidence.update(ev)

    def answered(scores: NDArray[np.float64], name: str) -> tuple[float, float, float, str]:
        if evidence is not None:
            evidence["answer"] = name
        return float(scores[0]), float(scores[1]), float(scores[2]), name

    if draws is not None and not empty:
        draws.append(
            ("stopper_miss_rate", float(u_miss)) if recognised else ("false_stop_rate", float(u_false))
        )
    if recognised and u_miss >= cfg.stopper_miss_rate:
        sid, scount = ids[~trav], counts[~trav]
        dominant = int(sid[np.argmax(scount)])
        scores = np.clip(table[dominant] - cfg.stopper_noise * np.abs(noise), 0.0, 1.0)
        if evidence is not None:
            evidence["stopper"] = mats.name(dominant)
        return answered(scores, mats.name(dominant))
    no_go = np.clip(1.0 - cfg.stopper_noise * np.abs(noise), 0.0, 1.0)
    if empty or not trav.any():
        return answered(no_go, "no-evidence")
    if not recognised and u_false < cfg.false_stop_rate:
        return answered(no_go, "false-stop")
    ids, counts = ids[trav], counts[trav]
    dominant = int(ids[np.argmax(counts)])
    truth = (table[ids] * counts[:, None]).sum(axis=0) / counts.sum()
    scores = truth
    if draws is not None:
        draws.append(("confusion_rate", float(u_conf)))
    if u_conf < cfg.confusion_rate:
        others = [m.id for m in mats.materials if m.traversable and m.id != dominant]
        if others:
            dominant = int(others[min(int(u_which * len(others)), len(others) - 1)])
            scores = table[dominant].copy()
    grade = _returns_grade(mats, returns, heading)
    slope = np.array([grade / _POWER_FULL, 0.0, slope_slip_gain * max(grade, 0.0) / _SLIP_FULL])
    truth, scores = truth + slope, scores + slope
    if parts is not None:
        parts.update(
            truth=np.clip(truth, 0.0, 1.0), base=scores.copy(), z=np.asarray(score_z, dtype=np.float64)
        )
    sigma = score_noise(cfg, mats, mass=mass) + np.asarray(cfg.noise_relative) * np.clip(scores, 0.0, 1.0)
    return answered(np.clip(scores + sigma * score_z, 0.0, 1.0), mats.name(dominant))


def hidden_stoppers(world: World, roi_world: Any, returns: RoiReturns, pose: Any) -> list[str]:
    """Names of the world's stoppers (objects of kind ``"stopper"``) under the ROI with no return
    on them (evaluation only: what the simulated VLM could not have seen)."""
    poly = np.asarray(roi_world, dtype=np.float64).reshape(-1, 2)
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    out: list[str] = []
    hits_xy: NDArray[np.float64] | None = None
    for o in world.objects:
        if o.kind != "stopper":
            continue
        olo, ohi = o.polygon.min(axis=0), o.polygon.max(axis=0)
        if (olo > hi).any() or (ohi < lo).any():
            continue
        cells = world.cell_centers_in(poly)
        if not cells.shape[0] or not points_in_polygon(cells, o.polygon).any():
            continue
        if hits_xy is None:
            hits_xy = from_frame2d(returns.xyz[:, :2], pose) if len(returns) else np.zeros((0, 2))
        mine = returns.material == world.materials.id(o.material)
        near = hits_xy[mine]
        # A return on the object lies on its surface (range noise 1.5 cm): within a cell of it.
        pad = world.resolution
        on = (near >= olo - pad).all(axis=1) & (near <= ohi + pad).all(axis=1) if near.size else []
        if not np.any(on):
            out.append(o.name)
    return out


#: The error model's rates: each answer's branch is ``u < rate`` for a uniform ``u`` drawn
#: whatever the rate, so the rate changes nothing else.
RATE_FIELDS = ("stopper_miss_rate", "false_stop_rate", "confusion_rate")


def draws_agree(
    draws: Sequence[tuple[str, float]], rates_a: Mapping[str, float], rates_b: Mapping[str, float]
) -> bool:
    """Whether every recorded decision ``u < rate`` comes out the same under both sets of rates.

    ``draws`` are the ``(rate field, u)`` of a deterministic run at ``rates_a`` (see
    :attr:`SimAssessor.draws`). Answers are decided only through these comparisons, and the
    draws are made whatever the branch, so a run at ``rates_b`` that differs from it in no other
    setting asks the same questions, gets the same answers and is the same run, up to the first
    decision that comes out differently; when none does, it is the same run throughout.
    Both mappings need every field the draws name.
    """
    for name, u in draws:
        a, b = float(rates_a[name]), float(rates_b[name])
        if a == b:
            continue
        if (u < a) != (u < b):
            return False
    return True


def draw_latency(cfg: SimVlmConfig, rng: np.random.Generator) -> float:
    """One latency (s): log-normal with median ``cfg.latency_s`` and shape ``cfg.latency_sigma``."""
    z = float(rng.standard_normal())
    return max(float(cfg.latency_min_s), float(cfg.latency_s) * float(np.exp(cfg.latency_sigma * z)))


class SimAssessor:
    """The ``sim`` assessor of the semantic registry (see :mod:`pivot_nav.semantic`).

    ``last_latency_s`` is the latency drawn for the latest answer (also its
    ``Assessment.latency_s``); ``draws`` the ``(rate field, u)`` of every decision its answers
    were taken on (:func:`draws_agree`).
    """

    simulated = True

    def __init__(
        self,
        world: World,
        cfg: SimVlmConfig | None = None,
        *,
        seed: int = 0,
        mass: float = 280.0,
        slope_slip_gain: float = 0.5,
    ) -> None:
        self.world = world
        self.slope_slip_gain = slope_slip_gain
        self.cfg = cfg or SimVlmConfig()
        self.name = "sim"
        self.model = self.cfg.model
        self.mass = mass
        # Answers and latencies from separate streams: a latency setting does not change answers.
        answers, latencies = np.random.SeedSequence([int(seed), 7007]).spawn(2)
        self._rng = np.random.default_rng(answers)
        self._latency_rng = np.random.default_rng(latencies)
        self.seed = int(seed)
        self.field = error_field(self.cfg, self.seed)
        self.last_latency_s = 0.0
        self.draws: list[tuple[str, float]] = []
        self._count = 0

    def assess(self, query: Any) -> Any:
        """Answer a :class:`pivot_nav.semantic.Query` with an ``Assessment`` (simulated=True)."""
        from pivot_nav.semantic import Assessment

        roi = np.asarray(query.roi_world(), dtype=np.float64)
        pose = query.pose
        returns = RoiReturns.of(query)
        cells = self.world.cell_centers_in(roi)  # where the ROI lies (the error field), not what
        evidence: dict[str, Any] = {}
        p, v, s, material = evidence_scores(
            self.world,
            returns,
            self._rng,
            self.cfg,
            mass=self.mass,
            slope_slip_gain=self.slope_slip_gain,
            centre_xy=cells.mean(axis=0) if cells.shape[0] else None,
            field=self.field,
            draws=self.draws,
            evidence=evidence,
        )
        evidence["hidden_stoppers"] = hidden_stoppers(self.world, roi, returns, pose)
        latency = draw_latency(self.cfg, self._latency_rng)
        self.last_latency_s = latency
        if self.cfg.sleep:
            time.sleep(latency)
        self._count += 1
        seen = ", ".join(f"{k} {n}" for k, n in sorted(evidence["returns"].items(), key=lambda kv: -kv[1]))
        reasoning = f"simulated: {len(returns)} returns in the ROI ({seen or 'none'}); answered {material}"
        raw = json.dumps(
            {
                "vibration score": v,
                "power consumption score": p,
                "wheel slip score": s,
                "reasoning": reasoning,
            }
        )
        return Assessment(
            power=p,
            vibration=v,
            slip=s,
            reasoning=reasoning,
            raw=raw,
            model=self.model,
            latency_s=latency,
            usage={},
            request_id=f"sim-{self._count}",
            cached=False,
            simulated=True,
            evidence=evidence,
        )


def sim_assessor_factory(cfg: Any = None, **kwargs: Any) -> SimAssessor:
    """Registry factory: ``make_assessor("sim", semantic_cfg, world=..., sim_cfg=..., seed=...)``."""
    world = kwargs.get("world")
    if world is None:
        from pivot_nav.sim.errors import SimError

        raise SimError(
            "the sim assessor needs world=<pivot_nav.sim.world.World> (make_assessor('sim', cfg, world=...))"
        )
    vlm_cfg = kwargs.get("vlm_cfg") or kwargs.get("sim_cfg")
    gain = 0.5
    if vlm_cfg is not None and hasattr(vlm_cfg, "vlm"):
        gain = float(vlm_cfg.response.slope_slip_gain)
        vlm_cfg = vlm_cfg.vlm
    return SimAssessor(
        world,
        vlm_cfg,
        seed=int(kwargs.get("seed", 0)),
        mass=float(kwargs.get("mass", 280.0)),
        slope_slip_gain=gain,
    )
