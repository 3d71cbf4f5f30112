"""The report's table of the rigid and the torsionally compliant CTR side by side.

:func:`compliant_ctr_lines` takes the paper job's run outcomes (:class:`~ptczd_cosim.paper.
RunOutcome`, group ``"scenario"``) of the rigid CTR's scenarios (robot ``ctr``) and of the
compliant one's (``ctr_cosserat``, :data:`~ptczd_cosim.scenarios.COMPLIANT_SCENARIOS`) and
writes one row per run: t_conv / t_c, the error after t_c, the Jacobian error of the estimate
J_A (median over the task and at its end), and, for the compliant runs, how far the compliant
robot's tip is from the rigid model's tip at the same actuator positions along the task (from
the run's recorded ``plant.phi`` and ``plant.r_a``: the rigid model evaluated at every sample).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from .ssp import ScenarioInfo

__all__ = ["compliant_ctr_lines", "rigid_tip_distance"]

#: the robots of the table, in its order
ROBOTS = ("ctr", "ctr_cosserat")


def rigid_tip_distance(signals: Mapping[str, np.ndarray], t_control: float) -> np.ndarray:
    """Distance (m) of the recorded tip ``plant.r_a`` from the rigid CTR's tip at the recorded
    actuator positions ``plant.phi``, at every sample of the task (time >= ``t_control``)."""
    from .plants.ctr import build_ctr

    t = np.asarray(signals["time"], float)
    task = t >= t_control - 1e-12
    phi = np.stack([np.asarray(signals[f"plant.phi[{i}]"], float)[task] for i in range(1, 7)])
    tip = np.stack([np.asarray(signals[f"plant.r_a[{i}]"], float)[task] for i in (1, 2, 3)])
    kin = build_ctr().kinematics
    rigid = np.asarray(kin.map(phi.shape[1])(phi), float)
    return np.linalg.norm(rigid - tip, axis=0)


def _fmt(v: float) -> str:
    return "n/a" if not math.isfinite(v) else f"{v:.2e}"


def compliant_ctr_lines(outcomes: Iterable, models_dir: str | Path,
                        runs_dir: str | Path) -> list[str]:
    """Markdown lines of the rigid-vs-compliant CTR table (empty when no such run).

    Parameters
    ----------
    outcomes : iterable of RunOutcome
        The paper job's outcomes; those of group ``"scenario"`` whose scenario's robot is
        ``ctr`` or ``ctr_cosserat`` are used.
    models_dir : path-like
        Folder of the scenarios' SSDs (the robot and t_control are read from them).
    runs_dir : path-like
        Folder of the runs' recorded signals (``RunOutcome.signals``, an NPZ name); a
        compliant run without them shows n/a for the tip distance.
    """
    models_dir, runs_dir = Path(models_dir), Path(runs_dir)
    rows = []
    for o in outcomes:
        if getattr(o, "group", None) != "scenario":
            continue
        info = ScenarioInfo.from_ssd(models_dir / f"{o.scenario}.ssd")
        if info.robot not in ROBOTS:
            continue
        med = mx = math.nan
        if info.robot == "ctr_cosserat" and o.signals and (runs_dir / o.signals).exists():
            with np.load(runs_dir / o.signals) as sig:
                d = rigid_tip_distance(sig, info.t_control)
            med, mx = float(np.median(d)), float(np.max(d))
        rows.append((ROBOTS.index(info.robot), o.scenario, info.robot, o, med, mx))
    if not rows:
        return []
    lines = ["", "## The rigid and the torsionally compliant CTR", "",
             "The same tube set and motor loops, the same controller (eq. 15, 20, probing of "
             "J_A(0)): the torsionally rigid model (`ctr`, 1 kHz) and the bending-torsion "
             "Cosserat model (`ctr_cosserat`, Rucker, Jones and Webster 2010; 100 Hz, started "
             "inside its stable region). Jacobian error: ||J_A - J||_F / ||J||_F against the "
             "plant's exact (implicit-function) Jacobian. Tip distance: the compliant robot's "
             "tip from the rigid model's at the same actuator positions, over the task.", "",
             "| robot | run | t_c (s) | t_conv / t_c | e_RMSE after t_c (m) | e_max after t_c "
             "(m) | median Jacobian error | Jacobian error at the end | tip distance "
             "compliant-rigid, median / max (mm) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for _, name, robot, o, med, mx in sorted(rows, key=lambda r: (r[0], r[1])):
        ratio = o.t_conv / o.t_conv_design if math.isfinite(o.t_conv) else float("inf")
        dist = "-" if robot == "ctr" else (
            "n/a" if not math.isfinite(med) else f"{1e3 * med:.1f} / {1e3 * mx:.1f}")
        lines.append(f"| {robot} | {name} | {o.t_conv_design:g} | {ratio:.3f} | "
                     f"{_fmt(o.e_rmse)} | {_fmt(o.e_max)} | {_fmt(o.jacobian_error_median)} | "
                     f"{_fmt(o.jacobian_rel_err_end)} | {dist} |")
    return lines
