"""The report's section on every method at equal speed (:mod:`ptczd_cosim.equal_time`): its
three tables and the verdicts on the paper's claims, claim by claim, in the paper's words,
with the numbers of an :class:`~ptczd_cosim.equal_time.EqualTimeResult`."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from .equal_time import (
    MATCH_AIM,
    MATCH_TOL,
    METHODS,
    POINT_TASK_END,
    EqualTimeResult,
    FrontPoint,
    StartErrorRun,
)

__all__ = ["report_lines"]


def report_lines(result: EqualTimeResult, table1=None,
                 paper_table1: Mapping[tuple[str, str], tuple[float, float]] | None = None
                 ) -> list[str]:
    """The section's Markdown lines; ``table1``: Table I's result (its tuned rows are printed
    beside), ``paper_table1``: the paper's Table I, (method, noise) -> (e_RMSE, e_max) (m)."""
    return _report_lines(result, table1, paper_table1 or {})


def _fmt(v: float) -> str:
    return "n/a" if not math.isfinite(v) else f"{v:.2e}"


def _at_speed(points: Sequence[FrontPoint], t: float) -> float:
    """A front's median e_RMSE at the noise-free t_conv ``t`` (s), interpolated linearly in
    log e_RMSE against log t_conv between its two neighbouring points; NaN outside the front."""
    pts = sorted((p.t_conv, p.row()["e_rmse_median_m"]) for p in points
                 if math.isfinite(p.t_conv) and math.isfinite(p.row()["e_rmse_median_m"]))
    if len(pts) < 2 or not pts[0][0] <= t <= pts[-1][0]:
        return math.nan
    ts, es = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.exp(np.interp(math.log(t), ts, es)))


def _slope(runs: Sequence[StartErrorRun], attr: str) -> float:
    """Least-squares slope of a t_conv (s) against log10 e(0): seconds per decade."""
    x = np.log10([r.e0 for r in runs])
    y = np.array([getattr(r, attr) for r in runs], float)
    ok = np.isfinite(x) & np.isfinite(y)
    return float(np.polyfit(x[ok], y[ok], 1)[0]) if ok.sum() >= 2 else math.nan


def _report_lines(res: EqualTimeResult, table1, paper_table1) -> list[str]:
    lines = ["", "## Every method at equal speed; convergence against the initial error", "",
             f"Wall time of this section {res.wall_seconds:.1f} s ({res.run_seconds:.1f} s of "
             "its runs' own times summed, as recorded: a run reused from an earlier call counts "
             "its original time). "
             "Every method keeps the gains other than its IK speed that Table I chose for it, "
             "noise-free in the noise-free runs (t_conv), noisy in the noisy ones "
             "(`ptczd_cosim/equal_time.py`; every run in `equal_time/`).", "",
             "### Speed-accuracy fronts (`pareto.csv`, `figures/equal-time-front.png`)", "",
             "The CDR Lissajous task with each method's IK speed swept (ours t_c, OZND gamma_c, "
             "AKF K_c). t_conv: the noise-free run's first time after which ||e|| stays below "
             "1e-3 ||e(0)||. e_RMSE, e_max: the Table I noise over Table I's reported seeds, "
             f"steady state task time {res.steady_from:g} s to the end of the run (the same "
             "window for every point, after the slowest point's t_conv).", "",
             "| method | IK speed | t_conv (s) | seeds | e_RMSE median (IQR) (m) | "
             "e_max median (m) |",
             "|---|---|---|---|---|---|"]
    for p in res.front:
        r = p.row()
        lines.append(f"| {p.method} | {p.gain.split('.')[-1]} = {p.value:g} | {p.t_conv:.3f} | "
                     f"{r['n_seeds']} | {_fmt(r['e_rmse_median_m'])} ({_fmt(r['e_rmse_iqr_m'])})"
                     f" | {_fmt(r['e_max_median_m'])} |")
    late = [p for p in res.front if not p.t_conv <= res.steady_from]
    if late:
        lines += ["", "Points whose noise-free t_conv is not before the steady state (their "
                  "e_RMSE holds a transient): " + ", ".join(
                      f"{p.method} {p.gain.split('.')[-1]} = {p.value:g} ({p.t_conv:.2f} s)"
                      for p in late) + "."]
    fastest = {m: min((p for p in res.front if p.method == m), key=lambda p: p.t_conv)
               for m in dict.fromkeys(p.method for p in res.front)}
    lines += ["", "Fastest noise-free t_conv on each front: " + "; ".join(
        f"{m} {p.t_conv:.3f} s ({p.gain.split('.')[-1]} = {p.value:g})"
        for m, p in fastest.items()) + "."]
    over = [p for p in res.front if p.method == "ours" and not p.t_conv <= p.value]
    if over:
        lines += ["", "Ours' points whose noise-free t_conv exceeds their t_c (the predefined time "
                  "not met on the Lissajous task, e(0) = 36 mm): " + ", ".join(
                      f"t_c = {p.value:g} s: {p.t_conv:.3f} s" for p in over) + "."]
    tuned = ({r["method"]: r for r in table1.rows if r["noise"] == "noisy"}
             if table1 is not None else {})
    ours = res.table[0]
    lines += ["", "### Table I at equal convergence time (`table1_equal_time.csv`)", "",
              f"Ours as Table I runs it (t_c = {res.t_c:g} s, its tuned gains); each "
              "baseline's IK gain "
              "found by bisection in log gain on the noise-free Table I run (`equal_time/match/`)"
              f" until its t_conv is within {MATCH_AIM:.0%} of ours (required: "
              f"{MATCH_TOL:.0%}); then the same reported seeds and Table I's steady state "
              "(task time >= 1 s). p: two-sided paired Wilcoxon signed-rank test of the per-seed "
              "e_RMSE against ours.", "",
              "| method | gains | t_conv (s) | t_conv / ours | runs | e_RMSE mean (median) (m) | "
              "e_max mean (m) | p vs ours | noise-free e_RMSE / e_max (m) | Table I (tuned, "
              "unequal speed) e_RMSE / noisy gains | paper's Table I e_RMSE, noisy (m) |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in res.table:
        st = r.stats
        g = "; ".join(f"{noise}: " + ", ".join(f"{k.split('.')[-1]} = {v:.4g}"
                                                for k, v in sorted(r.gains[noise].items()))
                      for noise in ("free", "noisy"))
        tr = tuned.get(r.method)
        tuned_txt = "" if tr is None else (
            f"{_fmt(tr['e_rmse_m'])} / " + ", ".join(
                f"{k.split('.')[-1]} = {v:g}" for k, v in sorted(tr["gains"].items())))
        paper = paper_table1.get((r.method, "noisy"), (math.nan, math.nan))[0]
        p = "" if math.isnan(st["wilcoxon_p"]) else f"{st['wilcoxon_p']:.2g}"
        lines.append(f"| {r.method} | {g} | {r.t_conv:.3f} | {r.t_conv / ours.t_conv:.4f} | "
                     f"{st['n_runs']} ({st['n_failed']} failed) | {_fmt(st['e_rmse_m'])} "
                     f"({_fmt(st['e_rmse_median_m'])}) | {_fmt(st['e_max_m'])} | {p} | "
                     f"{_fmt(r.free_e_rmse)} / {_fmt(r.free_e_max)} | {tuned_txt} | "
                     f"{_fmt(paper)} |")
    lines += ["", "### Convergence against the initial error (`predefined_time.csv`, "
              "`figures/predefined-time.png`)", "",
              f"The point-to-point tasks from {len({r.distance for r in res.predefined})} "
              "start errors per robot (log-spaced, each target checked reachable), every method "
              "at its gains of the table above, noise-free, the excitation at rest off; runs "
              f"end {POINT_TASK_END:g} s after the start of control (inf: not converged by "
              "then). t_rel: to 1e-3 e(0); t_abs: to 10 um.", "",
              "| robot | method | e(0) (m) | t_rel min / max (s) | t_abs min / max (s) | "
              "t_abs slope (s per decade of e(0)) | t_rel <= t_c | t_abs <= t_c |",
              "|---|---|---|---|---|---|---|---|"]
    groups: dict[tuple[str, str], list[StartErrorRun]] = {}
    for r in res.predefined:
        groups.setdefault((r.robot, r.method), []).append(r)
    for (robot, method), runs in groups.items():
        rel = np.array([r.t_conv_rel for r in runs])
        ab = np.array([r.t_conv_abs for r in runs])
        e0 = [r.e0 for r in runs]
        lines.append(f"| {robot} | {method} | {_fmt(min(e0))} .. {_fmt(max(e0))} | "
                     f"{rel.min():.3f} / {rel.max():.3f} | {ab.min():.3f} / {ab.max():.3f} | "
                     f"{_slope(runs, 't_conv_abs'):.3f} | "
                     f"{int(np.sum(rel <= runs[0].t_c))} / {len(runs)} | "
                     f"{int(np.sum(ab <= runs[0].t_c))} / {len(runs)} |")
    lines += ["", "### The paper's claims at equal speed", ""]
    lines += _verdict_magnitude(res)
    lines += _verdict_predefined(res, groups)
    return lines


def _verdict_magnitude(res: EqualTimeResult) -> list[str]:
    ours = res.table[0]
    others = res.table[1:]
    out = ["- \"The errors achieved by our method are one order of magnitude smaller than those "
           "achieved by existing two methods in both the noise-free and the noise-polluted "
           "cases\" (Sec. IV-A-4)."]
    for label, key in (("noise-polluted e_RMSE", "e_rmse_m"), ("noise-polluted e_max",
                                                                 "e_max_m")):
        ratios = {r.method: r.stats[key] / ours.stats[key] for r in others}
        out.append(_ratio_line(f"At equal convergence time ({ours.t_conv:.3f} s), "
                               f"{label}", ratios))
    ratios = {r.method: r.free_e_rmse / ours.free_e_rmse for r in others}
    out.append(_ratio_line("At equal convergence time, noise-free e_RMSE", ratios))
    fronts = {m: [p for p in res.front if p.method == m] for m in METHODS}
    per_speed = []
    for p in fronts["ours"]:
        mine = p.row()["e_rmse_median_m"]
        vals = {m: _at_speed(fronts[m], p.t_conv) / mine for m in METHODS[1:]}
        if all(math.isfinite(v) for v in vals.values()):
            per_speed.append((p.t_conv, min(vals, key=vals.get), min(vals.values())))
    if per_speed:
        worst = min(per_speed, key=lambda x: x[2])
        best = max(per_speed, key=lambda x: x[2])
        verdict = "holds" if worst[2] >= 10 else "fails"
        out.append(f"  - Along the fronts (median e_RMSE under noise, the baselines interpolated "
                   f"to ours' t_conv at {len(per_speed)} of ours' speeds): the best baseline is "
                   f"{worst[2]:.2f} times ours at worst ({worst[1]}, t_conv {worst[0]:.2f} s) and "
                   f"{best[2]:.2f} times at best ({best[1]}, {best[0]:.2f} s): the claim "
                   f"{verdict} at every speed" + ("." if verdict == "holds" else
                                                  " (it needs 10 times)."))
    return out


def _ratio_line(label: str, ratios: Mapping[str, float]) -> str:
    vals = {m: v for m, v in ratios.items() if math.isfinite(v)}
    if len(vals) < len(ratios):
        return f"  - {label}: cannot be judged (a method has no steady state)."
    best = min(vals, key=vals.get)
    verdict = "holds" if vals[best] >= 10 else "fails"
    each = ", ".join(f"{m} {v:.2g} times ours" for m, v in vals.items())
    return f"  - {label}: {each}; the claim {verdict} (best baseline {best}, {vals[best]:.2g})."


def _first_lines(mine: Sequence[StartErrorRun], others) -> str:
    """Where ours reaches the 10 um band before every baseline (same start errors)."""
    others = [o for o in others if len(o) == len(mine)]
    if not others:
        return ""
    first = [m.t_conv_abs < min(o[i].t_conv_abs for o in others) for i, m in enumerate(mine)]
    e0 = [m.e0 for m, f in zip(mine, first, strict=True) if f]
    return (f"; ours reaches 10 um before both baselines from {sum(first)} of {len(mine)} start "
            "errors" + (f" (e(0) {_fmt(min(e0))} to {_fmt(max(e0))} m)" if e0 else ""))


def _verdict_predefined(res: EqualTimeResult, groups) -> list[str]:
    out = ["- Theorem 1: \"Starting from initial error xi(0) != 0, the PTCZD model (2) ensures "
           "that the error-monitoring function xi(t) converges to zero in predefined time t_c\"; "
           "Sec. III: \"the proposed control system can drive the tracking error (in tracking "
           "tasks) or position error (in point-to-point tasks) to zero in predefined time\". "
           "(The paper does not write \"regardless of the initial state\"; Theorem 1's "
           "\"starting from initial error xi(0) != 0\" is that claim.)"]
    for robot in sorted({k[0] for k in groups}):
        mine = groups[(robot, "ours")]
        t_c = mine[0].t_c
        ab = np.array([r.t_conv_abs for r in mine])
        rel = np.array([r.t_conv_rel for r in mine])
        e0 = [r.e0 for r in mine]
        held = bool(np.all(ab <= t_c) and np.all(rel <= t_c))
        out.append(f"  - {robot.upper()}, ours, e(0) {_fmt(min(e0))} to {_fmt(max(e0))} m: "
                   f"within 10 um by {ab.max():.3f} s at the latest and within 1e-3 e(0) by "
                   f"{rel.max():.3f} s, t_c = {t_c:g} s: "
                   + ("holds for every start error" if held else
                      f"fails for {int(np.sum((ab > t_c) | (rel > t_c)))} of {len(mine)}")
                   + f"; t_abs grows {_slope(mine, 't_conv_abs'):.3f} s per decade of e(0)"
                   + _first_lines(mine, [groups.get((robot, m), []) for m in METHODS[1:]])
                   + ".")
        for method in METHODS[1:]:
            runs = groups.get((robot, method), [])
            if not runs:
                continue
            ab_b = np.array([r.t_conv_abs for r in runs])
            slope = _slope(runs, "t_conv_abs")
            # where the fitted growth would carry t_abs past t_c
            reach = max(r.e0 for r in runs) * 10 ** ((t_c - ab_b.max()) / slope) if (
                slope > 0 and ab_b.max() <= t_c) else math.nan
            out.append(f"  - {robot.upper()}, {method} (same t_conv as ours on the Lissajous "
                       f"task): t_abs {ab_b.min():.3f} to {ab_b.max():.3f} s, growing "
                       f"{slope:.3f} s per decade of e(0); {int(np.sum(ab_b <= t_c))} of "
                       f"{len(runs)} within t_c" + (
                           f"; at that growth t_abs passes t_c from e(0) = {reach:.2g} m on"
                           if math.isfinite(reach) else "") + ".")
    return out
