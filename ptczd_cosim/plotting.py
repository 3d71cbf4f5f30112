"""Figures: the generic plot of a simulation result (one axis per unit) and the figures of the
paper's studies (:func:`paper_figures`: 3-D paths with robot shapes, tracking errors on a log
scale with t_c marked, actuator commands, Jacobian elements). matplotlib is imported only when
a figure is drawn, with the non-interactive Agg backend."""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ._io import atomic_write, atomic_write_text
from .metrics import error_norm, jacobian_error

if TYPE_CHECKING:  # pragma: no cover
    from .results import SimulationResult

__all__ = ["plot_result", "paper_figures", "monte_carlo_figure", "table1_figures",
           "equal_time_figures"]


def plot_result(
    result: SimulationResult,
    names: Sequence[str] | None = None,
    ax: Any = None,
    title: str | None = None,
):
    """Plot recorded variables over time, one subplot per unit.

    Parameters
    ----------
    result : SimulationResult
        The result to plot.
    names : sequence of str, optional
        Variables to plot (default: all recorded ones).
    ax : matplotlib Axes, optional
        Draw every variable on this axes instead of one subplot per unit.
    title : str, optional
        Figure title (default: the system name from the metadata).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    names = list(result.names if names is None else names)
    for n in names:
        result[n]  # raises KeyError naming the recorded variables
    if ax is not None:
        for n in names:
            ax.plot(result.time, result[n], label=n)
        ax.set_xlabel("time (s)")
        ax.legend(fontsize="small")
        return ax.figure
    groups: dict[str, list[str]] = {}
    for n in names:
        groups.setdefault(result.units.get(n, ""), []).append(n)
    fig, axes = plt.subplots(
        max(len(groups), 1),
        1,
        sharex=True,
        squeeze=False,
        figsize=(8, 2.2 * max(len(groups), 1) + 0.6),
    )
    for a, (unit, members) in zip(axes[:, 0], groups.items(), strict=False):
        for n in members:
            a.plot(result.time, result[n], label=n)
        a.set_ylabel(unit or "(no unit)")
        a.legend(fontsize="small", loc="best")
        a.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    if not result.completed:
        axes[0, 0].set_title(f"stopped: {result.reason}", fontsize="small", color="tab:red")
    fig.suptitle(title or str(result.metadata.get("system", "")), fontsize="medium")
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------------------- paper figures
def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, folder, stem: str) -> list[str]:
    from pathlib import Path

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    files = []
    for ext in ("png", "pdf"):
        path = folder / f"{stem}.{ext}"
        atomic_write(path, lambda tmp, ext=ext: fig.savefig(
            tmp, format=ext, dpi=130 if ext == "png" else None, bbox_inches="tight"),
            suffix=f".{ext}")
        files.append(f"figures/{path.name}")
    _pyplot().close(fig)
    return files


def _load(out, outcome):
    import numpy as np

    with np.load(f"{out}/runs/{outcome.signals}") as z:
        return {k: z[k] for k in z.files}


def _stack(d, fmt, idx):
    import numpy as np

    return np.stack([d[fmt.format(*i) if isinstance(i, tuple) else fmt.format(i)] for i in idx],
                    axis=1)


def _robot_model(robot: str):
    """The plant model whose backbone the figures draw, or None (not a drawn robot)."""
    from .plants.registry import ROBOTS

    entry = ROBOTS.get(robot)
    return entry.build() if entry is not None and entry.drawn else None


#: where a run's figures record what they were drawn from (``out/figures/.stamps/<key>.json``)
STAMPS = ".stamps"


@functools.lru_cache(maxsize=1)
def _code_digest() -> str:
    """SHA-256 of every source file of the package and of matplotlib's version: the figures'
    code (whatever module draws, loads or models what they show)."""
    import hashlib

    import matplotlib

    h = hashlib.sha256(matplotlib.__version__.encode())
    root = Path(__file__).resolve().parent
    for path in sorted(root.rglob("*.py")):
        h.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes())
    return h.hexdigest()


def _scenario_figures(out, outcome, sc) -> list[str]:
    """The figures of one scenario run (:func:`_draw_scenario_figures`), or the files drawn by
    an earlier call from the same recorded signals, scenario and code, when they are all still
    there (a rerun of the paper job reuses its finished runs, and with them their figures)."""
    import hashlib
    import json

    h = hashlib.sha256(Path(out, "runs", outcome.signals).read_bytes())
    h.update(repr((outcome.key, outcome.group, outcome.t_conv_design, sc)).encode())
    h.update(_code_digest().encode())
    stamp, record = h.hexdigest(), Path(out, "figures", STAMPS, f"{outcome.key}.json")
    try:
        kept = json.loads(record.read_text())
    except (OSError, ValueError):
        kept = None
    if (isinstance(kept, dict) and kept.get("stamp") == stamp
            and isinstance(kept.get("files"), list)
            and all(Path(out, f).is_file() for f in kept["files"])):
        return list(kept["files"])
    files = _draw_scenario_figures(out, outcome, sc)
    record.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(record, json.dumps({"stamp": stamp, "files": files}))
    return files


def _draw_scenario_figures(out, outcome, sc) -> list[str]:
    import numpy as np

    plt = _pyplot()
    d = _load(out, outcome)
    tau = d["time"] - sc.t_control
    rd = _stack(d, "reference.r_d[{}]", (1, 2, 3))
    ra = _stack(d, "plant.r_a[{}]", (1, 2, 3))
    phi = _stack(d, "plant.phi[{}]", range(1, 7))
    cmd = _stack(d, "controller.phi[{}]", range(1, 7))
    task = tau >= 0
    files = []
    # 3-D paths with a few robot shapes
    fig = plt.figure(figsize=(6.4, 5.4))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*(1e3 * rd[task]).T, "k--", lw=1.2, label="reference r_d")
    ax.plot(*(1e3 * ra[task]).T, "C3", lw=1.0, label="actual r_a")
    model = _robot_model(sc.robot)
    if model is not None:
        for j, t_shape in enumerate(np.linspace(0, tau[-1], 5)):
            k = int(np.searchsorted(tau, t_shape))
            pts = 1e3 * np.asarray(model.backbone(phi[min(k, len(phi) - 1)]), float)
            ax.plot(*pts, color="C0", alpha=0.35 + 0.13 * j, lw=2)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    ax.set_title(f"{outcome.key}: paths and robot shapes")
    ax.legend(fontsize="small")
    files += _save(fig, f"{out}/figures", f"{outcome.key}-paths")
    # tracking error per axis and its norm, log scale, t_c marked
    e = rd - ra
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    for i, lbl in enumerate("xyz"):
        axes[0].plot(tau[task], 1e3 * e[task, i], label=f"e_{lbl}")
    axes[0].set_ylabel("error (mm)")
    axes[0].legend(fontsize="small")
    axes[1].semilogy(tau[task], np.maximum(error_norm(rd[task], ra[task]), 1e-16), "k")
    for a in axes:
        a.axvline(sc.t_conv if outcome.group != "sweep" else outcome.t_conv_design,
                  color="C3", ls=":", label="t_c")
    axes[1].set_ylabel("||e|| (m)")
    axes[1].set_xlabel("task time (s)")
    axes[1].legend(fontsize="small")
    axes[0].set_title(f"{outcome.key}: tracking error")
    fig.tight_layout()
    files += _save(fig, f"{out}/figures", f"{outcome.key}-error")
    # actuator commands
    fig, ax = plt.subplots(figsize=(7, 3.4))
    scale = np.asarray(sc.actuator_scale or np.ones(6))
    for i in range(6):
        ax.plot(tau[task], cmd[task, i] * scale[i], label=f"phi_{i + 1}")
    ax.set_xlabel("task time (s)")
    ax.set_ylabel("command (plant units)")
    ax.set_title(f"{outcome.key}: actuator commands")
    ax.legend(fontsize="small", ncol=3)
    files += _save(fig, f"{out}/figures", f"{outcome.key}-commands")
    # Jacobian elements: the estimate (in plant units) against the plant's exact Jacobian
    fig, ax = plt.subplots(figsize=(7, 3.4))
    for c, (i, j) in enumerate(((1, 1), (2, 4), (3, 6))):
        ax.plot(tau[task], d[f"plant.J[{i},{j}]"][task], f"C{c}", label=f"J[{i},{j}]")
        ax.plot(tau[task], d[f"controller.J_A[{i},{j}]"][task] / scale[j - 1], f"C{c}--",
                label=f"J_A[{i},{j}]")
    ax.set_xlabel("task time (s)")
    ax.set_ylabel("element (m per actuator unit)")
    ax.set_title(f"{outcome.key}: Jacobian elements (solid exact, dashed estimated)")
    ax.legend(fontsize="small", ncol=3)
    files += _save(fig, f"{out}/figures", f"{outcome.key}-jacobian")
    return files


def _jacobian_figure(out, runs, scenarios, stem: str, label) -> list[str]:
    """J_A elements against the exact J and ``||J_A - J||_F / ||J||_F`` over the task, one row
    per run of ``runs`` (``label(run)`` titles it), in the controller's actuator units (J's
    columns times the scenario's actuator scale); ``figures/<stem>``."""
    import numpy as np

    plt = _pyplot()
    if not runs:
        return []
    elements = ((1, 1), (2, 4), (3, 6))
    pairs = [(i, j) for i in (1, 2, 3) for j in range(1, 7)]
    fig, axes = plt.subplots(len(runs), 2, figsize=(10, 2.6 * len(runs)), squeeze=False)
    for row, o in enumerate(runs):
        d = _load(out, o)
        sc = scenarios[o.scenario]
        scale = np.asarray(sc.actuator_scale or np.ones(6))
        tau = d["time"] - sc.t_control
        task = tau >= 0
        for c, (i, j) in enumerate(elements):
            axes[row, 0].plot(tau[task], d[f"plant.J[{i},{j}]"][task] * scale[j - 1], f"C{c}",
                              label=f"J[{i},{j}]")
            axes[row, 0].plot(tau[task], d[f"controller.J_A[{i},{j}]"][task], f"C{c}--",
                              label=f"J_A[{i},{j}]")
        J = _stack(d, "plant.J[{},{}]", pairs) * np.tile(scale, 3)
        JA = _stack(d, "controller.J_A[{},{}]", pairs)
        err = jacobian_error(JA, J)
        axes[row, 1].semilogy(tau[task], np.maximum(err[task], 1e-16), "k")
        axes[row, 0].set_title(f"{label(o)}: Jacobian elements (solid exact)")
        axes[row, 1].set_title(f"{label(o)}: ||J_A - J||_F / ||J||_F")
        axes[row, 0].legend(fontsize="x-small", ncol=3)
    for a in axes[-1]:
        a.set_xlabel("task time (s)")
    fig.tight_layout()
    return _save(fig, f"{out}/figures", stem)


def _sweep_figure(out, outcomes, scenarios) -> list[str]:
    import numpy as np

    plt = _pyplot()
    sweep = [o for o in outcomes if o.group == "sweep" and o.signals]
    if not sweep:
        return []
    fig, ax = plt.subplots(figsize=(7, 3.8))
    for c, o in enumerate(sweep):
        d = _load(out, o)
        tau = d["time"] - scenarios[o.scenario].t_control
        task = tau >= 0
        e = error_norm(_stack(d, "reference.r_d[{}]", (1, 2, 3)),
                       _stack(d, "plant.r_a[{}]", (1, 2, 3)))
        ax.semilogy(tau[task], np.maximum(e[task], 1e-16), f"C{c}",
                    label=f"t_c = {o.t_conv_design:g} s")
        ax.axvline(o.t_conv_design, color=f"C{c}", ls=":")
    ax.set_xlabel("task time (s)")
    ax.set_ylabel("||e|| (m)")
    ax.set_title("CDR Lissajous: error for each predefined convergence time")
    ax.legend(fontsize="small")
    return _save(fig, f"{out}/figures", "sweep-t_c")


def paper_figures(out, outcomes, scenarios, workers: int = 0,
                  extra=None) -> dict[str, list[str]]:
    """Every figure of the paper's studies into ``out/figures``; returns name -> files
    (relative to ``out``). ``outcomes`` are :class:`~ptczd_cosim.paper.RunOutcome` objects whose
    signals were kept; ``scenarios`` maps system names to their
    :class:`~ptczd_cosim.ssp.ScenarioInfo` (read from the SSDs: t_control, robot, t_c,
    actuator scale). With ``workers`` > 1 the scenarios' figures are drawn in that many
    processes (spawned) while this one draws the rest: the same files, in a fraction of the
    time. ``extra`` maps more names to functions of no argument that draw and return their
    files, called here meanwhile."""
    shown = [o for o in outcomes if o.group == "scenario" and o.signals
             and o.status == "completed"]
    pool = None
    if workers > 1 and len(shown) > 1:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"))
    try:
        pending = ({o.key: pool.submit(_scenario_figures, out, o, scenarios[o.scenario])
                    for o in shown} if pool is not None else {})
        rest: dict[str, list[str]] = {}
        free = [o for o in outcomes if o.group == "table1"
                and o.labels.get("noise") == "free" and o.signals]
        jac = _jacobian_figure(out, free, scenarios, "table1-jacobians",
                               lambda o: o.labels["method"])
        if jac:
            rest["Table I Jacobian estimates"] = jac
        point = [o for o in shown if o.scenario.endswith("_point")]
        jac = _jacobian_figure(out, point, scenarios, "point-jacobians", lambda o: o.key)
        if jac:
            rest["point-to-point Jacobian estimates"] = jac
        sw = _sweep_figure(out, outcomes, scenarios)
        if sw:
            rest["t_c sweep"] = sw
        for name, draw in (extra or {}).items():
            rest[name] = draw()
        figs = {o.key: (pending[o.key].result() if pending
                        else _scenario_figures(out, o, scenarios[o.scenario])) for o in shown}
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    return {**figs, **rest}


def monte_carlo_figure(out, rows) -> list[str]:
    """Histograms of every run's steady-state e_max in the Monte Carlo sweeps
    (:func:`ptczd_cosim.montecarlo.run_monte_carlo`), one panel per sweep, the controller
    variants overlaid, the sweep's e_max bound dashed; written to ``out/figures/``."""
    import numpy as np

    plt = _pyplot()
    sweeps = list(dict.fromkeys(r.sweep for r in rows if r.variant in ("ours",
                                                                        "ours-paper-probe")))
    fig, axes = plt.subplots(1, len(sweeps), figsize=(5.5 * len(sweeps), 3.6), squeeze=False)
    for ax, sweep in zip(axes[0], sweeps, strict=True):
        sel = [r for r in rows if r.sweep == sweep and r.variant in ("ours", "ours-paper-probe")]
        vals = np.concatenate([r.e_max_runs for r in sel if r.e_max_runs] or [np.ones(1)])
        lo, hi = np.log10(vals.min()) - 0.1, np.log10(max(vals.max(), sel[0].bound)) + 0.1
        bins = np.logspace(lo, hi, 40)
        for r in sel:
            if r.e_max_runs:
                ax.hist(r.e_max_runs, bins=bins, alpha=0.6,
                        label=f"{r.variant} ({r.completed}/{r.runs} completed)")
        ax.axvline(sel[0].bound, color="k", ls="--", lw=1, label=f"bound {sel[0].bound:g} m")
        ax.set_xscale("log")
        ax.set_xlabel("steady-state e_max (m)")
        ax.set_ylabel("runs")
        ax.set_title(sel[0].label, fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, f"{out}/figures", "montecarlo-e-max")


def table1_figures(out, table1) -> list[str]:
    """Table I's figures (:func:`ptczd_cosim.table1.run_table1`): the tuning, mean e_RMSE on
    the calibration runs against each gain of each method (the other gains at their chosen
    values), and box plots of the reported per-seed e_RMSE and e_max, noise-polluted."""
    import math

    import numpy as np

    plt = _pyplot()
    methods = list(dict.fromkeys(r["method"] for r in table1.tuning))
    axes_of = {m: sorted({k for r in table1.tuning if r["method"] == m for k in r
                          if k.startswith("controller.")}) for m in methods}
    n = sum(len(v) for v in axes_of.values())
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n, 3.2), squeeze=False)
    k = 0
    for m in methods:
        for gain in axes_of[m]:
            ax = axes[0][k]
            k += 1
            for noise in ("free", "noisy"):
                best = table1.best[(m, noise)]
                rows = [r for r in table1.tuning if r["method"] == m and r["noise"] == noise
                        and all(r[g] == best[g] for g in axes_of[m] if g != gain)]
                xs = sorted({r[gain] for r in rows})
                ys = []
                for x in xs:
                    v = np.array([r["e_rmse_m"] for r in rows if r[gain] == x], float)
                    ys.append(float(v.mean()) if np.all(np.isfinite(v)) else math.nan)
                ax.plot(xs, ys, "o-", label=noise)
                ax.axvline(best[gain], ls=":", lw=1, color=ax.lines[-1].get_color())
            xs_all = [r[gain] for r in table1.tuning if r["method"] == m]
            if min(xs_all) > 0 and max(xs_all) / min(xs_all) >= 10:
                ax.set_xscale("log")  # a grid over decades; a narrow one (fading) stays linear
            ax.set_yscale("log")
            ax.set_xlabel(gain.split(".")[-1])
            ax.set_title(m, fontsize=9)
            ax.set_ylabel("mean e_RMSE (m)")
            ax.legend(fontsize=7)
    fig.tight_layout()
    files = _save(fig, f"{out}/figures", "table1-tuning")
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    names = [r["method"] for r in table1.rows if r["noise"] == "noisy"]
    for ax, (i, label) in zip(axes, ((0, "e_RMSE"), (1, "e_max")), strict=True):
        data = [np.array(table1.per_seed[(m, "noisy")][i], float) for m in names]
        ax.boxplot([d[np.isfinite(d)] for d in data], tick_labels=names)
        ax.set_yscale("log")
        ax.set_ylabel(f"steady-state {label} (m)")
        ax.set_title(f"noise-polluted, {len(table1.seeds)} seeds", fontsize=9)
        ax.tick_params(axis="x", labelsize=7)
    fig.tight_layout()
    return files + _save(fig, f"{out}/figures", "table1-boxplots")


def equal_time_figures(out, result) -> list[str]:
    """The figures of :func:`ptczd_cosim.equal_time.run_equal_time`: each method's
    speed-accuracy front (median steady-state e_RMSE under noise against the noise-free
    t_conv, bars from the first to the third quartile, the equal-time rows marked) and the
    convergence times of the point-to-point runs against the initial error (one panel per
    robot and band, t_c dashed)."""
    import numpy as np

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.0, 4.2))
    methods = list(dict.fromkeys(p.method for p in result.front))
    for m in methods:
        pts = sorted((p for p in result.front if p.method == m), key=lambda p: p.t_conv)
        t = np.array([p.t_conv for p in pts])
        q = np.array([np.nanpercentile(np.asarray(p.e_rmse, float), [25, 50, 75])
                      for p in pts])
        ax.errorbar(t, q[:, 1], yerr=[q[:, 1] - q[:, 0], q[:, 2] - q[:, 1]], marker="o",
                    capsize=3, label=f"{m} ({pts[0].gain.split('.')[-1]} "
                    f"{pts[0].value:g}..{pts[-1].value:g})")
    for r in result.table:
        ax.plot(r.t_conv, r.stats["e_rmse_median_m"], "k*", ms=9)
    if result.table:
        ax.plot([], [], "k*", ms=9, label="Table I at equal t_conv")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("noise-free t_conv (s)")
    ax.set_ylabel("steady-state e_RMSE under noise (m)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    files = _save(fig, f"{out}/figures", "equal-time-front")
    robots = list(dict.fromkeys(r.robot for r in result.predefined))
    if not robots:
        return files
    fig, axes = plt.subplots(2, len(robots), figsize=(5.0 * len(robots), 6.0), squeeze=False,
                             sharex=True)
    for j, robot in enumerate(robots):
        for i, (attr, band) in enumerate((("t_conv_rel", "1e-3 e(0)"), ("t_conv_abs", "10 um"))):
            ax = axes[i][j]
            for m in dict.fromkeys(r.method for r in result.predefined):
                runs = sorted((r for r in result.predefined if r.robot == robot
                               and r.method == m), key=lambda r: r.e0)
                ax.plot([r.e0 for r in runs], [getattr(r, attr) for r in runs], "o-", ms=3,
                        label=m)
            t_c = result.predefined[0].t_c
            ax.axhline(t_c, color="k", ls="--", lw=1, label=f"t_c = {t_c:g} s")
            ax.set_xscale("log")
            ax.set_title(f"{robot.upper()}: t_conv to {band}", fontsize=9)
            ax.set_ylabel("t_conv (s)")
            if i == 1:
                ax.set_xlabel("initial error e(0) (m)")
            ax.legend(fontsize=7)
    fig.tight_layout()
    return files + _save(fig, f"{out}/figures", "predefined-time")
