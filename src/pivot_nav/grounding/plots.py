"""Figures of the grounding (matplotlib, Agg backend, imported lazily).

* :func:`plot_prediction_scatter`: predicted score vs normalised measurement for one modality,
  least-squares line and R^2 (the paper's figure ``fig:power_gpt``).
* :func:`plot_tau_compare`: tau vs tau_ref, each window coloured by its geometry score
  (green = low, red = high geometric cost; the paper's ``fig:traver_score_compare``).
* :func:`plot_metrics_along_route`: the three normalised metrics against travelled distance.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.grounding.correlation import MODALITIES
from pivot_nav.grounding.pipeline import GroundingResult

__all__ = ["plot_all", "plot_metrics_along_route", "plot_prediction_scatter", "plot_tau_compare"]

_LABEL = {"power": "power consumption", "vibration": "vibration", "slip": "wheel slip"}
_COLOR = {"power": "#1f77b4", "vibration": "#2ca02c", "slip": "#d62728"}


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update(
        {"font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9, "legend.fontsize": 8, "savefig.dpi": 200}
    )
    return plt


def _fit_line(x: NDArray[np.float64], y: NDArray[np.float64]) -> tuple[float, float, float]:
    a, b = np.polyfit(x, y, 1)
    r = float(np.corrcoef(x, y)[0, 1])
    return float(a), float(b), r * r


def plot_prediction_scatter(result: GroundingResult, modality: str, path: str | Path) -> Path | None:
    """Scatter of one modality's predictions against its normalised measurements; None without data."""
    if result.predictions is None or modality not in result.available:
        return None
    j = MODALITIES.index(modality)
    x, y = result.predictions[:, j], result.normalised[:, j]
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3:
        return None
    x, y = x[ok], y[ok]
    plt = _plt()
    fig, ax = plt.subplots(figsize=(3.4, 3.0), constrained_layout=True)
    ax.scatter(x, y, s=14, alpha=0.7, color=_COLOR[modality], edgecolors="white", linewidths=0.4, zorder=3)
    if np.ptp(x) > 0:
        a, b, r2 = _fit_line(x, y)
        xs = np.linspace(0, 1, 50)
        ax.plot(xs, a * xs + b, color="black", lw=1.2, label=f"fit  $R^2$ = {r2:.2f}")
        ax.legend(loc="upper left", frameon=False)
    if (thr := result.calibration.thresholds) is not None:  # the recommended thresholds of tau
        for level, name, colour in ((thr.clear, "clear", "#2ca02c"), (thr.no_go, "no-go", "#d62728")):
            ax.axhline(level, color=colour, lw=0.9, ls=":", zorder=1)
            ax.text(1.02, level, f"{name} {level:.2f}", color=colour, fontsize=7, ha="right", va="bottom")
    ax.set_xlim(-0.03, 1.03)
    ax.set_ylim(-0.03, 1.03)
    ax.set_xlabel(f"predicted {_LABEL[modality]} score")
    ax.set_ylabel(f"normalised measured {_LABEL[modality]}")
    ax.set_title(f"{_LABEL[modality].capitalize()} (n = {int(ok.sum())})")
    ax.grid(alpha=0.3, lw=0.5)
    ax.set_aspect("equal")
    p = Path(path)
    fig.savefig(p)
    plt.close(fig)
    return p


def plot_tau_compare(result: GroundingResult, path: str | Path) -> Path | None:
    """tau against tau_ref, coloured by the geometry score when known, with the recommended clear
    and no-go thresholds when the drive gave them; None without predictions."""
    if result.tau is None:
        return None
    x, y = result.tau_ref, result.tau
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 2:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(3.8, 3.1), constrained_layout=True)
    geom = result.geometry
    if geom is not None and np.isfinite(geom[ok]).any():
        g = geom[ok]
        known = np.isfinite(g)
        sc = ax.scatter(
            x[ok][known], y[ok][known], c=g[known], cmap="RdYlGn_r", vmin=0, vmax=1, s=16,
            edgecolors="black", linewidths=0.3, zorder=3,
        )  # fmt: skip
        if (~known).any():
            ax.scatter(x[ok][~known], y[ok][~known], s=14, facecolors="none", edgecolors="grey",
                       linewidths=0.6, label="no geometry score", zorder=2)  # fmt: skip
            ax.legend(loc="lower right", frameon=False)
        fig.colorbar(sc, ax=ax, label="geometry-based score")
    else:
        ax.scatter(x[ok], y[ok], s=16, color="#555555", edgecolors="white", linewidths=0.4, zorder=3)
    ax.plot([0, 1], [0, 1], ls="--", color="grey", lw=0.8)
    if np.ptp(x[ok]) > 0:
        a, b, r2 = _fit_line(x[ok], y[ok])
        xs = np.linspace(0, 1, 50)
        ax.plot(xs, a * xs + b, color="black", lw=1.2, label=f"fit  $R^2$ = {r2:.2f}")
        ax.legend(loc="upper left", frameon=False)
    if (thr := result.calibration.thresholds) is not None:  # the recommended thresholds of tau
        for level, name, colour in ((thr.clear, "clear", "#2ca02c"), (thr.no_go, "no-go", "#d62728")):
            ax.axhline(level, color=colour, lw=0.9, ls=":", zorder=1)
            ax.text(1.02, level, f"{name} {level:.2f}", color=colour, fontsize=7, ha="right", va="bottom")
    ax.set_xlim(-0.03, 1.03)
    ax.set_ylim(-0.03, 1.03)
    ax.set_xlabel(r"reference score $\tau^{\mathrm{ref}}$")
    ax.set_ylabel(r"proposed score $\tau$")
    ax.set_title(r"$\tau$ vs $\tau^{\mathrm{ref}}$" + f" (n = {int(ok.sum())})")
    ax.grid(alpha=0.3, lw=0.5)
    p = Path(path)
    fig.savefig(p)
    plt.close(fig)
    return p


def plot_metrics_along_route(result: GroundingResult, path: str | Path) -> Path:
    """Normalised metrics (and tau_ref) against travelled distance."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.0, 2.6), constrained_layout=True)
    d = result.windows.d
    for j, m in enumerate(MODALITIES):
        if m in result.available:
            ax.plot(d, result.normalised[:, j], lw=0.9, color=_COLOR[m], label=_LABEL[m])
    ax.plot(d, result.tau_ref, lw=1.4, color="black", label=r"$\tau^{\mathrm{ref}}$")
    ax.set_xlabel("travelled distance d (m)")
    ax.set_ylabel("normalised metric")
    ax.set_ylim(-0.03, 1.03)
    ax.grid(alpha=0.3, lw=0.5)
    ax.legend(loc="upper right", ncol=4, frameon=False)
    p = Path(path)
    fig.savefig(p)
    plt.close(fig)
    return p


def plot_all(result: GroundingResult, out_dir: str | Path) -> dict[str, Path]:
    """Every figure that the data allows, as PNG files in ``out_dir``; name -> path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {"metrics": plot_metrics_along_route(result, out / "metrics_along_route.png")}
    for m in MODALITIES:
        if (p := plot_prediction_scatter(result, m, out / f"scatter_{m}.png")) is not None:
            files[f"scatter_{m}"] = p
    if (p := plot_tau_compare(result, out / "tau_vs_tau_ref.png")) is not None:
        files["tau_compare"] = p
    return files
