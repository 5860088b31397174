"""C-BIT* benchmark: a seeded suite of local planning problems vs a fine-grid reference and OMPL BIT*.

Problems: 12 m window, q_max 2.5 m, 0.2 m costmaps; straight, curved (R 8-30 m) and S-shaped
taught paths; box and blob obstacles; graded-cost patches; some unsolvable (a wall across).
For each problem it reports success, time to the first solution, the cost at 50/100/200 ms and
the reference: a 16-connected Dijkstra on a 5 cm (p, q) lattice whose edges are integrated
with the planner's own exact edge-cost kernel (same cost function, same footprint). On the
straight-path, binary-obstacle subset (alpha = beta = 0, a point goal) OMPL's BIT* runs on the
same inflated map: once until its first solution (its time is set beside C-BIT*'s first
solution on the same problems) and once for 200 ms (its cost). Timings are taken warm: each
process first plans one problem untimed, as a running navigator is warm.

Footprint: ``--footprint bare`` (the default, the suite's problems as first published) plans
on the inscribed-radius inflation without the soft ring; ``--footprint default`` uses the
shipped ``PlannerConfig`` footprint (inflation 0.85 m, circumscribed cost 0.5), which closes
more gaps, so the problem set differs.

``pivot plan`` runs: every ``--cli-every``-th problem is written as a costmap and a taught
path and planned by ``pivot plan --json`` in a new process; its ``first_solution_ms`` (taken
after the command's own warm-up) is summarised.

Closed-loop sequence: on maps with a few boxes, plan once, then advance the robot 0.5 m along
its current plan per step for 20 steps, calling ``update`` (50 ms budget, as in the navigator)
each step; reports median/max update time, how often the kept solution was only polished
(``update_improve_ms``), and the cost ratio against a fresh ``plan`` from the same pose. A cold
start (a new process: ``CBitStar.__init__`` then the first ``plan``) shows what the numba
cache leaves to the first call.

Run: ``.venv/bin/python benchmarks/bench_planner.py [--problems 54] [--seed 0] [--no-ompl]
[--closed-loop-only] [--footprint bare|default] [--cli-every 4]``
(OMPL comes from the ``bench`` extra: ``pip install 'pivot-nav[bench]'``).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from pivot_nav.config import PlannerConfig, RobotConfig
from pivot_nav.costmap import Costmap
from pivot_nav.planning import CBitStar, Plan, TaughtPath
from pivot_nav.planning import _kernels as kernels
from pivot_nav.planning.field import build_field

TIMES_MS = (50.0, 100.0, 200.0)


@dataclass
class Problem:
    name: str
    kind: str
    path: TaughtPath
    costmap: Costmap
    start: tuple[float, float, float]
    cfg: PlannerConfig
    solvable_hint: bool
    binary_straight: bool


def _path(kind: str, rng: np.random.Generator) -> TaughtPath:
    if kind == "straight":
        return TaughtPath.from_points([[0.0, 0.0], [40.0, 0.0]])
    if kind == "curved":
        r = rng.uniform(8.0, 30.0)
        th = np.linspace(0.0, 30.0 / r, 400)
        sign = rng.choice([-1.0, 1.0])
        return TaughtPath.from_points(np.c_[r * np.sin(th), sign * r * (1 - np.cos(th))])
    s = np.linspace(0.0, 40.0, 800)
    amp = rng.uniform(1.5, 3.0)
    return TaughtPath.from_points(np.c_[s, amp * np.sin(s / rng.uniform(4.0, 7.0))])


def _stamp(cm: Costmap, mask: np.ndarray, cost: float | None) -> None:
    if cost is None:
        cm.lethal |= mask
        cm.cost[mask] = 1.0
    else:
        cm.cost[mask] = np.maximum(cm.cost[mask], cost)


def footprint_settings(footprint: str) -> dict[str, Any]:
    """PlannerConfig fields of a footprint: ``bare`` (inscribed radius, no ring) or ``default``."""
    if footprint == "bare":
        return {"inflation_radius": RobotConfig().inscribed_radius, "circumscribed_cost": 0.0}
    if footprint == "default":
        return {}
    raise SystemExit(f"unknown footprint {footprint!r}: use bare or default")


def make_suite(n: int, seed: int, footprint: str = "bare") -> list[Problem]:
    """The seeded problems: every 9th is unsolvable, a third use graded costs, the rest binary."""
    fp = footprint_settings(footprint)
    rng = np.random.default_rng(seed)
    out: list[Problem] = []
    kinds = ("straight", "curved", "s")
    for k in range(n):
        kind = kinds[k % 3]
        path = _path(kind, rng)
        p0 = 1.0
        sx, sy = path.to_xy(p0, 0.0)[0]
        centre = path.to_xy(p0 + 6.0, 0.0)[0]
        cm = Costmap.empty(size_x=40, size_y=40, resolution=0.2, center=(float(centre[0]), float(centre[1])))
        X, Y = cm.cell_centers()
        graded = k % 3 == 1
        unsolvable = k % 9 == 8
        binary_straight = kind == "straight" and not graded and not unsolvable
        n_obs = int(rng.integers(1, 5))
        for _ in range(n_obs):
            pc = rng.uniform(p0 + 2.5, p0 + 10.5)
            qc = rng.uniform(-1.8, 1.8)
            cx, cy = path.to_xy(pc, qc)[0]
            if rng.random() < 0.5:
                hx, hy = rng.uniform(0.2, 0.7, 2)
                mask = (np.abs(X - cx) <= hx) & (np.abs(Y - cy) <= hy)
            else:
                r = rng.uniform(0.3, 0.8)
                ang = np.arctan2(Y - cy, X - cx)
                rad = r * (1 + 0.3 * np.sin(3 * ang + rng.uniform(0, 6.28)))
                mask = np.hypot(X - cx, Y - cy) <= rad
            _stamp(cm, mask, None)
        if graded:
            for _ in range(int(rng.integers(1, 3))):
                pc = rng.uniform(p0 + 3.0, p0 + 10.0)
                qc = rng.uniform(-1.5, 1.5)
                cx, cy = path.to_xy(pc, qc)[0]
                mask = np.hypot(X - cx, Y - cy) <= rng.uniform(0.8, 1.8)
                _stamp(cm, mask & ~cm.lethal, float(rng.uniform(0.3, 0.9)))
        if unsolvable:
            pw = rng.uniform(p0 + 4.0, p0 + 10.0)
            pts = path.to_xy(np.full(61, pw), np.linspace(-4.0, 4.0, 61))
            for x, y in pts:
                _stamp(cm, np.hypot(X - x, Y - y) <= 0.25, None)
        if binary_straight:
            cfg = PlannerConfig(alpha=0.0, beta=0.0, end_segment=False, stall_batches=0, **fp)
        else:
            cfg = PlannerConfig(stall_batches=0, **fp)
        out.append(
            Problem(f"{k:02d}-{kind}{'-graded' if graded else ''}{'-wall' if unsolvable else ''}",
                    kind, path, cm, (float(sx), float(sy), 0.0), cfg, not unsolvable, binary_straight)
        )  # fmt: skip
    return out


def _inflation(cfg: PlannerConfig) -> float:
    return float(cfg.inflation_radius) if cfg.inflation_radius is not None else RobotConfig().inscribed_radius


def reference_cost(prob: Problem, h: float = 0.05) -> float:
    """16-connected Dijkstra on a (p, q) lattice, edges integrated exactly like the planner's."""
    cfg = prob.cfg
    robot = RobotConfig()
    p_r, q_r = prob.path.project(prob.start[0], prob.start[1])
    p_end = p_r + cfg.window_length
    f = build_field(
        prob.costmap, inflation=_inflation(cfg), circumscribed=robot.circumscribed_radius,
        circumscribed_cost=cfg.circumscribed_cost, unknown_is_lethal=cfg.unknown_is_lethal,
        unknown_cost=cfg.unknown_cost, alpha=cfg.alpha, beta=cfg.beta, edge_step=cfg.edge_step,
        start_xy=(prob.start[0], prob.start[1]),
    )  # fmt: skip
    ps = np.linspace(p_r, p_end, round((p_end - p_r) / h) + 1)
    qs = np.linspace(-cfg.q_max, cfg.q_max, round(2 * cfg.q_max / h) + 1)
    n_p, n_q = len(ps), len(qs)
    idx = np.arange(n_p * n_q).reshape(n_p, n_q)
    rows, cols, vals = [], [], []
    for di, dj in [(1, 0), (0, 1), (1, 1), (1, -1), (2, 1), (2, -1), (1, 2), (1, -2)]:
        i0 = np.arange(max(0, -di), n_p - max(0, di))
        j0 = np.arange(max(0, -dj), n_q - max(0, dj))
        I, J = np.meshgrid(i0, j0, indexing="ij")
        a, b = idx[I, J].ravel(), idx[I + di, J + dj].ravel()
        edges = np.ascontiguousarray(
            np.c_[ps[I.ravel()], qs[J.ravel()], ps[I.ravel() + di], qs[J.ravel() + dj]]
        )
        c = kernels.edge_costs(prob.path.array, f.blocked, f.cost, f.prm, edges)
        ok = np.isfinite(c)
        rows += [a[ok], b[ok]]
        cols += [b[ok], a[ok]]
        vals += [c[ok], c[ok]]
    g = coo_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_p * n_q,) * 2
    )
    start = int(idx[0, int(np.argmin(np.abs(qs - q_r)))])
    d = dijkstra(g.tocsr(), indices=start)
    if cfg.end_segment:
        return float(d[idx[-1]].min())
    # Point goal: the planner's root is (p_end, 0) slid to the nearest free q.
    end_xy = prob.path.to_xy(np.full(n_q, p_end), qs)
    free = ~f.blocked_at(end_xy)
    order = np.argsort(np.abs(qs), kind="stable")
    first = next((j for j in order if free[j]), None)
    return float(d[idx[-1, first]]) if first is not None else float("inf")


_OMPL_SEEDED = False


def run_ompl(prob: Problem, budget_ms: float, seed: int, *, first: bool = False) -> tuple[float, float]:
    """OMPL BIT* (Euclidean length) in (p, q) = (x, y) on the same inflated map.

    Returns (cost, ms): with ``first`` it stops at its first solution and ``ms`` is the
    ``solve`` call's wall time; otherwise it runs ``budget_ms``. (inf, nan) when unsolved.
    """
    global _OMPL_SEEDED
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError:  # pragma: no cover - optional
        raise SystemExit("OMPL is missing: pip install 'pivot-nav[bench]' (or --no-ompl)") from None
    cfg = prob.cfg
    robot = RobotConfig()
    f = build_field(
        prob.costmap, inflation=_inflation(cfg), circumscribed=robot.circumscribed_radius,
        circumscribed_cost=0.0, unknown_is_lethal=False, unknown_cost=0.5, alpha=0.0, beta=0.0,
        edge_step=cfg.edge_step, start_xy=(prob.start[0], prob.start[1]),
    )  # fmt: skip
    p_r, _ = prob.path.project(prob.start[0], prob.start[1])
    p_end = p_r + cfg.window_length
    qs = np.linspace(0.0, cfg.q_max, 51)
    qs = np.r_[qs, -qs[1:]]
    qs = qs[np.argsort(np.abs(qs), kind="stable")]
    free_q = [q for q in qs if not f.blocked_at(np.array([[p_end, q]]))[0]]
    if not free_q:
        return float("inf"), float("nan")
    ou.setLogLevel(ou.LOG_WARN)
    if not _OMPL_SEEDED:  # once per process: OMPL refuses a new seed once its RNG is in use
        ou.RNG.setSeed(seed + 1)
        _OMPL_SEEDED = True
    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0, p_r - 0.5)
    bounds.setHigh(0, p_end)
    bounds.setLow(1, -cfg.q_max)
    bounds.setHigh(1, cfg.q_max)
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    blocked, res, (ox, oy) = f.blocked, prob.costmap.resolution, prob.costmap.origin
    h, w = blocked.shape

    def valid(state: Any) -> bool:
        j = int((state[0] - ox) // res)
        i = int((state[1] - oy) // res)
        return bool(0 <= i < h and 0 <= j < w and not blocked[i, j])

    checker = valid
    si.setStateValidityChecker(checker)
    si.setStateValidityCheckingResolution(cfg.edge_step / max(space.getMaximumExtent(), 1e-9) * 0.5)
    si.setup()
    start, goal = space.allocState(), space.allocState()
    start[0], start[1] = prob.start[0], prob.start[1]
    goal[0], goal[1] = p_end, float(free_q[0])
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(start, goal)
    pdef.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    planner = og.BITstar(si)
    planner.setProblemDefinition(pdef)
    if first:
        planner.setStopOnSolnImprovement(True)
    planner.setup()
    t0 = time.perf_counter()
    solved = planner.solve(budget_ms / 1000.0)
    ms = 1000.0 * (time.perf_counter() - t0)
    keep = (checker, start, goal)  # the bindings need these alive until here
    del keep
    if not solved or not pdef.hasExactSolution():
        return float("inf"), float("nan")
    return float(pdef.getSolutionPath().length()), ms


_COLD = """
import time, numpy as np
t0 = time.perf_counter()
from pivot_nav.costmap import Costmap
from pivot_nav.planning import CBitStar, TaughtPath
t1 = time.perf_counter()
path = TaughtPath.from_points([[0.0, 0.0], [40.0, 0.0]])
pl = CBitStar(path)
t2 = time.perf_counter()
cm = Costmap.empty(size_x=30, size_y=30, resolution=0.2, center=(10.1, 0.1))
X, Y = cm.cell_centers()
cm.lethal[(np.abs(X - 8) < 0.6) & (np.abs(Y) < 0.6)] = True
t3 = time.perf_counter()
r = pl.plan((2.0, 0.0, 0.0), cm, budget_ms=50)
t4 = time.perf_counter()
print(f"{1e3*(t1-t0):.0f} {1e3*(t2-t1):.0f} {1e3*(t4-t3):.1f} {r.first_solution_ms:.1f}")
"""


def cold_start() -> str:
    """Import, __init__ (kernel warm-up from the numba cache) and first plan in a new process."""
    import subprocess

    out = subprocess.run([sys.executable, "-c", _COLD], capture_output=True, text=True, check=True)
    imp, init, first, first_sol = out.stdout.split()
    return (f"cold start (new process): import {imp} ms, CBitStar() {init} ms, first plan {first} ms "
            f"(first solution {first_sol} ms, budget 50)")  # fmt: skip


def closed_loop(
    seed: int, *, footprint: str = "bare", steps: int = 20, advance: float = 0.5, budget_ms: float = 50.0
) -> None:
    """Advance the robot along its plan and update every step (see the module doc)."""
    rng = np.random.default_rng(seed + 77)
    upd: list[float] = []
    ratios: list[float] = []
    kept = 0
    calls = 0
    for kind in ("straight", "curved", "S"):
        for rep in range(2):
            path = _path(kind, rng)
            cm = Costmap.empty(size_x=40, size_y=40, resolution=0.2, center=tuple(path.to_xy(10.0, 0.0)[0]))
            X, Y = cm.cell_centers()
            for p_box in rng.uniform(5.0, 20.0, 4):
                q_box = rng.uniform(-1.5, 1.5)
                cx, cy = path.to_xy(float(p_box), float(q_box))[0]
                h = rng.uniform(0.2, 0.6)
                cm.lethal[(np.abs(X - cx) <= h) & (np.abs(Y - cy) <= h)] = True
            cm.cost[cm.lethal] = 1.0
            cfg = PlannerConfig(seed=rep, **footprint_settings(footprint))
            x, y = path.to_xy(1.0, 0.0)[0]
            pose = (float(x), float(y), float(path.heading(1.0)[0]))
            planner = CBitStar(path, cfg)
            res = planner.plan(pose, cm, budget_ms=budget_ms)
            for _ in range(steps):
                if not isinstance(res, Plan):
                    break
                s_ = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(res.xy, axis=0).T))])
                k = int(np.searchsorted(s_, advance))
                if k >= len(res.xy) - 1:
                    break
                pose = (float(res.xy[k, 0]), float(res.xy[k, 1]), float(res.yaw[k]))
                t0 = time.perf_counter()
                res = planner.update(pose, cm, budget_ms=budget_ms)
                upd.append(1000 * (time.perf_counter() - t0))
                calls += 1
                if isinstance(res, Plan):
                    kept += int(res.kept)
                    fresh = CBitStar(path, cfg).plan(pose, cm, budget_ms=budget_ms)
                    if isinstance(fresh, Plan) and fresh.cost > 0:
                        ratios.append(res.cost / fresh.cost)
    arr = np.asarray(upd)
    rat = np.asarray(ratios)
    print(
        f"closed-loop sequence: {calls} updates "
        f"(6 maps x {steps} steps of {advance} m, budget {budget_ms:.0f} ms)"
    )
    print(f"  update ms: median {np.median(arr):.1f}, p90 {np.percentile(arr, 90):.1f}, max {arr.max():.1f}; "
          f"kept+polished {kept}/{calls}")  # fmt: skip
    print(f"  cost / fresh plan at the same pose: median {np.median(rat):.4f}, max {rat.max():.4f}, "
          f"min {rat.min():.4f}")  # fmt: skip


def cli_runs(suite: list[Problem], every: int) -> list[float]:
    """``pivot plan --json`` in a new process on every ``every``-th problem; first_solution_ms each."""
    import json
    import subprocess
    import tempfile
    from pathlib import Path

    defaults = PlannerConfig().model_dump()
    out: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, prob in enumerate(suite[::every]):
            d = Path(tmp) / f"p{k}"
            d.mkdir()
            npz = prob.costmap.save(d / "map.npz")
            np.savetxt(d / "taught.csv", prob.path.points, delimiter=",", header="x,y", comments="")
            sets = [
                f"planner.{key}={value}"
                for key, value in prob.cfg.model_dump().items()
                if value != defaults[key]
            ]
            cmd = [sys.executable, "-c", "from pivot_nav.cli.main import main; main()", "plan", str(npz),
                   "--path", str(d / "taught.csv"), "--start", ",".join(map(str, prob.start)),
                   "--budget-ms", "200", "--out", str(d / "run"), "--json"]  # fmt: skip
            for item in sets:
                cmd += ["--set", item]
            res = subprocess.run(cmd, capture_output=True, text=True, check=True)
            summary = json.loads(res.stdout.strip().splitlines()[-1])
            if summary["status"] == "ok":
                out.append(float(summary["first_solution_ms"]))
    return out


def _stat(v: list[float]) -> tuple[float, float]:
    v = [x for x in v if np.isfinite(x)]
    return (statistics.median(v), float(np.percentile(v, 90))) if v else (float("nan"), float("nan"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", type=int, default=54)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-ompl", action="store_true")
    ap.add_argument("--closed-loop-only", action="store_true")
    ap.add_argument("--footprint", choices=("bare", "default"), default="bare")
    ap.add_argument("--cli-every", type=int, default=4, help="pivot plan on every N-th problem (0 = none)")
    args = ap.parse_args(argv)
    print(f"footprint: {args.footprint}")
    print(cold_start())
    closed_loop(args.seed, footprint=args.footprint)
    if args.closed_loop_only:
        return 0
    suite = make_suite(args.problems, args.seed, args.footprint)
    warm = CBitStar(suite[0].path, suite[0].cfg)
    warm.plan(suite[0].start, suite[0].costmap, budget_ms=50)
    if not args.no_ompl:
        run_ompl(suite[0], 50.0, args.seed, first=True)
    rows = []
    print(f"{'problem':<22}{'ok':>4}{'first ms':>10}{'c@50':>9}{'c@100':>9}{'c@200':>9}{'ref':>9}"
          f"{'ratio':>7}{'ompl@200':>10}{'ompl 1st':>10}{'nopath ms':>10}{'upd ms':>8}")  # fmt: skip
    for prob in suite:
        costs: dict[float, float] = {}
        first = float("nan")
        firsts: list[float] = []
        nopath_ms = float("nan")
        for t in TIMES_MS:
            res = CBitStar(prob.path, prob.cfg).plan(prob.start, prob.costmap, budget_ms=t)
            if isinstance(res, Plan):
                costs[t] = res.cost
                first = res.first_solution_ms
                firsts.append(res.first_solution_ms)
            else:
                costs[t] = float("inf")
                nopath_ms = res.elapsed_ms
        # Replanning: plan, advance 1 m along the taught path, update.
        planner = CBitStar(prob.path, prob.cfg.model_copy(update={"stall_batches": 3}))
        upd_ms = float("nan")
        if isinstance(planner.plan(prob.start, prob.costmap, budget_ms=200), Plan):
            p_r, _ = prob.path.project(prob.start[0], prob.start[1])
            nx, ny = prob.path.to_xy(p_r + 1.0, 0.0)[0]
            t0 = time.perf_counter()
            up = planner.update((float(nx), float(ny), 0.0), prob.costmap, budget_ms=200)
            upd_ms = 1000 * (time.perf_counter() - t0) if isinstance(up, Plan) else float("nan")
            upd_first = up.first_solution_ms if isinstance(up, Plan) else float("nan")
        else:
            upd_first = float("nan")
        ref = reference_cost(prob)
        ompl, ompl_first = float("nan"), float("nan")
        if prob.binary_straight and not args.no_ompl:
            ompl, _ = run_ompl(prob, 200.0, args.seed)
            _, ompl_first = run_ompl(prob, 200.0, args.seed, first=True)
        ok = np.isfinite(costs[200.0])
        ratio = costs[200.0] / ref if ok and np.isfinite(ref) else float("nan")
        best_first = min(firsts) if firsts else float("nan")
        rows.append(dict(name=prob.name, ok=ok, solvable=np.isfinite(ref), first=first, c=costs, ref=ref,
                         best_first=best_first,
                         ratio=ratio, ompl=ompl, ompl_first=ompl_first, nopath=nopath_ms, upd=upd_ms,
                         upd_first=upd_first, binary=prob.binary_straight))  # fmt: skip
        print(f"{prob.name:<22}{'y' if ok else 'n':>4}{first:>10.1f}{costs[50.0]:>9.3f}{costs[100.0]:>9.3f}"
              f"{costs[200.0]:>9.3f}{ref:>9.3f}{ratio:>7.3f}{ompl:>10.3f}{ompl_first:>10.2f}"
              f"{nopath_ms:>10.1f}{upd_ms:>8.1f}")  # fmt: skip
    solv = [r for r in rows if r["solvable"]]
    uns = [r for r in rows if not r["solvable"]]

    def med(v: list[float]) -> float:
        return _stat(v)[0]

    print()
    print(f"problems {len(rows)}: solvable {len(solv)}, unsolvable {len(uns)}")
    print(f"success on solvable: {sum(r['ok'] for r in solv)}/{len(solv)}")
    print(f"false success on unsolvable: {sum(r['ok'] for r in uns)}/{len(uns)}")
    f_med, f_p90 = _stat([r["first"] for r in solv])
    print(f"first solution on solvable (the 200 ms run): median {f_med:.2f} ms, p90 {f_p90:.2f} ms "
          "(target: median <= 5)")  # fmt: skip
    # The same seeded search up to its first solution runs in each of the 3 budgets: the least
    # of the three times is that work with the machine's preemptions filtered out.
    b_med, b_p90 = _stat([r["best_first"] for r in solv])
    print(
        f"first solution on solvable, least of the 3 runs per problem: median {b_med:.2f} ms, "
        f"p90 {b_p90:.2f} ms"
    )
    for t in TIMES_MS:
        print(f"median cost ratio at {t:.0f} ms: {med([r['c'][t] / r['ref'] for r in solv]):.4f}")
    print(f"median cost at 200 ms / reference: {med([r['ratio'] for r in solv]):.4f} (target <= 1.03)")
    binr = [r for r in solv if r["binary"] and np.isfinite(r["ompl"])]
    if binr:
        ratio_o = med([r["c"][200.0] / r["ompl"] for r in binr])
        wins = sum(r["c"][200.0] <= r["ompl"] * 1.0001 for r in binr)
        print(
            f"OMPL subset ({len(binr)}): median C-BIT*/OMPL cost at 200 ms = {ratio_o:.4f}, "
            f"C-BIT* <= OMPL on {wins}/{len(binr)}"
        )
        c_med, c_p90 = _stat([r["first"] for r in binr])
        o_med, o_p90 = _stat([r["ompl_first"] for r in binr])
        print(
            f"OMPL subset first solution: C-BIT* median {c_med:.2f} / p90 {c_p90:.2f} ms, "
            f"OMPL BIT* median {o_med:.2f} / p90 {o_p90:.2f} ms (its Python validity checker included); "
            f"C-BIT*/OMPL median {c_med / o_med:.2f}"
        )
    worst = max([r["nopath"] for r in uns] or [float("nan")])
    print(
        f"NoPath decided in (median/max): {med([r['nopath'] for r in uns]):.1f} / {worst:.1f} ms (budget 200)"
    )
    print(f"update after 1 m: median first solution {med([r['upd_first'] for r in solv]):.1f} ms, "
          f"median whole update {med([r['upd'] for r in solv]):.1f} ms")  # fmt: skip
    if args.cli_every > 0:
        cli = cli_runs(suite, args.cli_every)
        c_med, c_p90 = _stat(cli)
        print(f"pivot plan (new process each, {len(cli)} plans, every {args.cli_every}-th problem): "
              f"first_solution_ms median {c_med:.2f}, p90 {c_p90:.2f} (target: median <= 5)")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
