"""The simulated VLM: it sees the ground truth under the ROI, then errs as its error model says.

A ROI with a stopper in it (door, branch, person, wall, fence, car, trunk: any non-traversable
material over more than a small share of its cells, or a few cells of it) is answered no-go,
like a VLM looking at the views would, unless the stopper is overlooked (``stopper_miss_rate``:
the ROI is then answered as its traversable surroundings). A ROI without a stopper is answered
with its area-weighted physical scores (power from rolling resistance, vegetation drag and
grade, vibration from roughness, slip from slip tendency and grade), with probability
``confusion_rate`` those of another traversable material, with probability ``false_stop_rate``
as no-go (a stopper that is not there), plus Gaussian score noise. The default noise gives
the paper's R^2 to the window predictions over drives of the simulated route
(:mod:`pivot_nav.sim.vlm_noise`); with ``noise`` null it is ``sd(true scores) * sqrt(1/R^2 - 1)``
per score, the spread taken over the traversable materials of the table. Score noise and
confusion are properties of the terrain shown, not of the draw (:class:`ErrorField`,
correlation length ``noise_length_m``): a VLM shown the same ground twice errs the same way,
and two drives past it see the same error. The latency
of each answer is drawn from a log-normal (median ``latency_s``, shape ``latency_sigma``, at
least ``latency_min_s``), reported in ``Assessment.latency_s`` and, unless ``sleep`` is set, not
waited for here: the caller resolves the answer after that latency on its own clock. Every
answer is marked ``simulated=True`` and carries the model label ``cfg.model``.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.config.sim import SimVlmConfig
from pivot_nav.sim.materials import NO_MATERIAL, MaterialTable
from pivot_nav.sim.robot import GRAVITY
from pivot_nav.sim.world import World

__all__ = [
    "RATE_FIELDS",
    "ErrorField",
    "SimAssessor",
    "draw_latency",
    "draws_agree",
    "error_field",
    "material_scores",
    "region_scores",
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


def _roi_materials(world: World, pts: NDArray[np.float64]) -> NDArray[np.intp]:
    obj = world.object_material_at(pts)
    return np.where(obj != NO_MATERIAL, obj, world.ground_material_at(pts))


def _grade(world: World, pts: NDArray[np.float64], heading: float) -> float:
    """Uphill grade along ``heading`` of the ground plane fitted to the ROI cells (0 if degenerate)."""
    if pts.shape[0] < 3:
        return 0.0
    c = pts - pts.mean(axis=0)
    a = np.column_stack([c, np.ones(len(c))])
    if np.linalg.matrix_rank(a) < 3:
        return 0.0
    coef = np.linalg.lstsq(a, world.ground_height_at(pts), rcond=None)[0]
    return float(coef[0] * np.cos(heading) + coef[1] * np.sin(heading))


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


def region_scores(
    world: World,
    polygon: Any,
    rng: np.random.Generator,
    cfg: SimVlmConfig | None = None,
    *,
    mass: float = 280.0,
    heading: float | None = None,
    slope_slip_gain: float = 0.5,
    seen: NDArray[np.intp] | None = None,
    field: ErrorField | None = None,
    draws: list[tuple[str, float]] | None = None,
    parts: dict[str, NDArray[np.float64]] | None = None,
) -> tuple[float, float, float, str]:
    """Noisy (power, vibration, slip) for a world polygon, and the material it answered for.

    ``seen``: material ids of the LiDAR returns inside the ROI (the cyan points of the views),
    counted with the cells under the polygon: a door whose face is all the scan shows of it is
    still what the VLM looks at.

    A VLM looking at the views calls a door, a branch across the path or a person no-go however
    small a share of the ROI they cover: when non-traversable material covers more than
    ``cfg.stopper_fraction`` of the ROI cells, or at least ``cfg.stopper_min_cells`` of them,
    the answer is the stopper's (scores near 1 with ``cfg.stopper_noise``), unless the stopper
    is overlooked (probability ``cfg.stopper_miss_rate``). Otherwise the answer is the
    area-weighted scores of the traversable materials with the score noise
    (:func:`score_noise` plus ``cfg.noise_relative`` per unit score), with probability
    ``cfg.confusion_rate`` those of another traversable material, and with probability
    ``cfg.false_stop_rate`` a no-go (material ``"false-stop"``). With the direction of travel
    ``heading`` (rad, world frame) the uphill grade of the ROI's ground adds to power (grade
    resistance) and slip (``slope_slip_gain`` per unit grade), as the robot model has it.
    With ``field`` the score noise and the confusion come from the error field at the ROI's
    centre instead of ``rng`` (misses and false stops stay per query).

    ``draws``, when given, gets one ``(rate field, u)`` per rate the answer was decided on
    (``u < cfg.<field>`` took the branch): see :func:`draws_agree`.

    ``parts``, when given, gets the pieces of a traversable answer (nothing for a stopper or
    a false stop): ``"truth"`` the noise-free scores (3,), ``"base"`` the scores the noise is
    added to (another material's when confused), ``"z"`` the unit noise drawn. The answer is
    ``clip(base + sigma * z)`` with sigma as :func:`score_noise` and ``cfg.noise_relative`` say.
    """
    cfg = cfg or SimVlmConfig()
    poly = np.asarray(polygon, dtype=np.float64).reshape(-1, 2)
    table = material_scores(world.materials, mass=mass)
    pts = world.cell_centers_in(poly)
    mats = _roi_materials(world, pts)
    if seen is not None and seen.size:
        mats = np.concatenate([mats, np.asarray(seen, dtype=mats.dtype)])
    ids, counts = np.unique(mats, return_counts=True)
    known = ids != NO_MATERIAL
    ids, counts = ids[known], counts[known]
    trav = world.materials.traversable[ids]
    n_stop = int(counts[~trav].sum())
    n_all = int(counts.sum())
    stopper = n_stop > 0 and (n_stop >= cfg.stopper_min_cells or n_stop > cfg.stopper_fraction * n_all)
    # Every draw is made whatever the branch, so one query's answer does not shift the random
    # stream of the next.
    u_miss, u_conf, u_false = rng.uniform(size=3)
    noise = rng.standard_normal(3)
    u_which = float(rng.uniform())
    score_z = noise
    if field is not None and pts.shape[0]:
        z = field.at(pts.mean(axis=0))
        score_z, u_conf, u_which = z[:3], field.uniform(float(z[3])), field.uniform(float(z[4]))
    if draws is not None:
        if stopper and trav.any():
            draws.append(("stopper_miss_rate", float(u_miss)))
        elif not stopper:
            draws.append(("false_stop_rate", float(u_false)))
    if stopper and (u_miss >= cfg.stopper_miss_rate or not trav.any()):
        sid, scount = ids[~trav], counts[~trav]
        dominant = int(sid[np.argmax(scount)])
        scores = np.clip(table[dominant] - cfg.stopper_noise * np.abs(noise), 0.0, 1.0)
        return float(scores[0]), float(scores[1]), float(scores[2]), world.materials.name(dominant)
    if not stopper and u_false < cfg.false_stop_rate:
        scores = np.clip(1.0 - cfg.stopper_noise * np.abs(noise), 0.0, 1.0)
        return float(scores[0]), float(scores[1]), float(scores[2]), "false-stop"
    if not trav.any():
        # Nothing known under the ROI: answer the ground default.
        ids, counts = np.array([world.default_material]), np.array([1])
    else:
        ids, counts = ids[trav], counts[trav]
    dominant = int(ids[np.argmax(counts)])
    truth = (table[ids] * counts[:, None]).sum(axis=0) / counts.sum()
    scores = truth
    if draws is not None:
        draws.append(("confusion_rate", float(u_conf)))
    if u_conf < cfg.confusion_rate:
        others = [m.id for m in world.materials.materials if m.traversable and m.id != dominant]
        if others:
            dominant = int(others[min(int(u_which * len(others)), len(others) - 1)])
            scores = table[dominant].copy()
    if heading is not None:
        grade = _grade(world, pts, heading)
        slope = np.array([grade / _POWER_FULL, 0.0, slope_slip_gain * max(grade, 0.0) / _SLIP_FULL])
        truth, scores = truth + slope, scores + slope
    if parts is not None:
        parts.update(
            truth=np.clip(truth, 0.0, 1.0), base=scores.copy(), z=np.asarray(score_z, dtype=np.float64)
        )
    sigma = score_noise(cfg, world.materials, mass=mass) + np.asarray(cfg.noise_relative) * np.clip(
        scores, 0.0, 1.0
    )
    scores = np.clip(scores + sigma * score_z, 0.0, 1.0)
    return float(scores[0]), float(scores[1]), float(scores[2]), world.materials.name(dominant)


#: Returns higher than this above the ground under the robot are not what it drives into
#: (canopy, the top of a wall seen from afar); a Warthog is 0.83 m tall.
_SEEN_MAX_Z = 1.2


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


def _seen_materials(query: Any) -> NDArray[np.intp] | None:
    """Material ids of the query's LiDAR returns inside its ROI, up to ``_SEEN_MAX_Z`` (robot frame)."""
    cloud = getattr(query, "cloud", None)
    poly = getattr(query, "roi_polygon", None)
    if cloud is None or poly is None or "material" not in cloud.fields:
        return None
    mat = np.asarray(cloud.fields["material"]).reshape(-1)
    z = np.asarray(cloud.xyz, dtype=np.float64).reshape(-1, 3)[:, 2]
    inside = np.asarray(query.roi_points_mask(), dtype=bool) & (z <= _SEEN_MAX_Z)
    return np.asarray(mat[inside], dtype=np.intp)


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
        pose = getattr(query, "pose", None)
        heading = None if pose is None else float(np.asarray(pose, dtype=np.float64).ravel()[-1])
        p, v, s, material = region_scores(
            self.world,
            roi,
            self._rng,
            self.cfg,
            mass=self.mass,
            heading=heading,
            slope_slip_gain=self.slope_slip_gain,
            seen=_seen_materials(query),
            field=self.field,
            draws=self.draws,
        )
        latency = draw_latency(self.cfg, self._latency_rng)
        self.last_latency_s = latency
        if self.cfg.sleep:
            time.sleep(latency)
        self._count += 1
        reasoning = f"simulated: ground truth under the ROI is mostly {material}"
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
