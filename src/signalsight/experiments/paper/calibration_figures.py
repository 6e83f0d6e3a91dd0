"""The paper's Figs. 3-4 for our calibration data: speed-density with the fitted line,
flow-density with the derived parabola."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from signalsight.experiments.paper.calibration_data import Observations
from signalsight.experiments.paper.qmax import paper_qmax_veh_h
from signalsight.traffic.greenshields import GreenshieldsFit

__all__ = ["FLOW_DENSITY_PNG", "SPEED_DENSITY_PNG", "write_figures"]

SPEED_DENSITY_PNG = "speed_density.png"
FLOW_DENSITY_PNG = "flow_density.png"


def write_figures(
    observations: Observations,
    fit: GreenshieldsFit,
    out_dir: Path | str,
    *,
    reference_qmax_veh_h: float | None = None,
) -> tuple[Path, Path]:
    """Draw the paper's Figs. 3-4 for our data: speed-density with the fitted line, flow-density
    with the derived parabola, ``q_max`` and ``k_c`` marked, and the paper's 1679 veh/h beside it.

    Args:
        observations: the data points.
        fit: the fitted model.
        out_dir: folder for ``speed_density.png`` and ``flow_density.png`` (created).
        reference_qmax_veh_h: the reference line on the flow figure; the paper's when omitted.

    Returns:
        The two image paths.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    reference = paper_qmax_veh_h() if reference_qmax_veh_h is None else reference_qmax_veh_h
    k_max = max(fit.k_j_veh_km, float(observations.density_veh_km.max())) * 1.05
    k_line = np.linspace(0.0, fit.k_j_veh_km, 400)
    point_style: dict[str, Any] = {"s": 4, "alpha": 0.25, "color": "tab:blue", "linewidths": 0}
    label = f"observations (n = {fit.n_points})"

    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=120)
    ax.scatter(observations.density_veh_km, observations.speed_kmh, label=label, **point_style)
    ax.plot(
        k_line,
        fit.speed_kmh(k_line),
        color="tab:red",
        lw=2,
        label=(
            f"Greenshields fit: v = {fit.v_f_kmh:.1f}·(1 - k/{fit.k_j_veh_km:.1f})  "
            f"R² = {fit.r2:.3f}"
        ),
    )
    ax.set(
        xlabel="density k (veh/km)",
        ylabel="speed v (km/h)",
        title="Speed-density relation",
        xlim=(0, k_max),
        ylim=(0, max(fit.v_f_kmh, float(observations.speed_kmh.max())) * 1.08),
    )
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right")
    fig.tight_layout()
    speed_path = out / SPEED_DENSITY_PNG
    fig.savefig(speed_path)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=120)
    flow = observations.speed_kmh * observations.density_veh_km
    ax.scatter(observations.density_veh_km, flow, label=f"{label}, q = v·k", **point_style)
    ax.plot(k_line, fit.flow_veh_h(k_line), color="tab:red", lw=2, label="q = v_f·k·(1 - k/k_j)")
    ax.plot([fit.k_c_veh_km], [fit.q_max_veh_h], "o", color="black", ms=7, zorder=5)
    ax.vlines(fit.k_c_veh_km, 0, fit.q_max_veh_h, colors="black", linestyles=":", lw=1)
    ax.annotate(
        f"q_max = {fit.q_max_veh_h:.0f} veh/h\nat k_c = {fit.k_c_veh_km:.1f} veh/km",
        (fit.k_c_veh_km, fit.q_max_veh_h),
        xytext=(10, 12),
        textcoords="offset points",
    )
    ax.axhline(reference, color="tab:green", ls="--", lw=1.5, label=f"paper: {reference:.0f} veh/h")
    ax.set(
        xlabel="density k (veh/km)",
        ylabel="flow q (veh/h)",
        title="Flow-density relation",
        xlim=(0, k_max),
        ylim=(0, max(fit.q_max_veh_h, reference, float(flow.max())) * 1.15),
    )
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")
    fig.tight_layout()
    flow_path = out / FLOW_DENSITY_PNG
    fig.savefig(flow_path)
    plt.close(fig)
    return speed_path, flow_path
