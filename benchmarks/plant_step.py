"""Time one plant step (1 ms communication step) of the CDR and CTR blocks, evaluated from Python,
and report the figures the plant models are judged by: the worst Jacobian mismatch against
central finite differences and the actuator loops' bandwidth and phase margin.

Run: ``python benchmarks/plant_step.py [--samples 200] [--repeat 2000]``.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from ptczd_cosim.plants import build_cdr, build_ctr, loop_performance

H = 1e-3  # communication step, s
FD_STEP = 1e-6  # central-difference step (m of tendon / tube, rad of tube rotation)


def best_time(fun, repeat: int) -> float:
    """Median wall time of one call over ``repeat`` calls, s (after a warm-up)."""
    fun()
    times = np.empty(repeat)
    for i in range(repeat):
        t0 = time.perf_counter()
        fun()
        times[i] = time.perf_counter() - t0
    return float(np.median(times))


def cdr_sample(rng, model) -> np.ndarray:
    d = np.repeat(model.params.routing.pitch_radii, 3)
    return rng.uniform(-1.2, 1.2, 6) * d


def ctr_sample(rng, model) -> np.ndarray:
    lengths = np.array(model.params.lengths)
    while True:
        b3 = rng.uniform(-0.1, -0.005)
        e3 = b3 + lengths[2]
        e2 = e3 + rng.uniform(0.005, 0.06)
        e1 = e2 + rng.uniform(0.005, 0.06)
        beta = np.array([e1 - lengths[0], e2 - lengths[1], b3])
        if beta[0] <= beta[1] <= beta[2] <= 0:
            return np.concatenate([rng.uniform(-math.pi, math.pi, 3), beta])


def worst_fd_mismatch(model, sampler, samples: int, rng) -> tuple[float, float]:
    """Worst over samples (and the straight/home configuration) of max|J - J_fd| / max|J|."""
    worst = 0.0
    configs = [np.asarray(model.phi_home, dtype=float)] + [sampler(rng, model)
                                                           for _ in range(samples)]
    for phi in configs:
        j_ad = np.asarray(model.jacobian(phi))
        cols = []
        for i in range(phi.size):
            e = np.zeros_like(phi)
            e[i] = FD_STEP
            cols.append((np.asarray(model.kinematics(phi + e)).ravel()
                         - np.asarray(model.kinematics(phi - e)).ravel()) / (2 * FD_STEP))
        worst = max(worst, float(np.max(np.abs(j_ad - np.column_stack(cols)))
                                 / np.max(np.abs(j_ad))))
    return worst, len(configs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=200, help="random configurations per robot")
    ap.add_argument("--repeat", type=int, default=2000, help="timed calls per function")
    args = ap.parse_args()
    rng = np.random.default_rng(2026)

    rows = []
    for name, build, sampler in (("cdr", build_cdr, cdr_sample), ("ctr", build_ctr, ctr_sample)):
        t0 = time.perf_counter()
        model = build()
        t_build = time.perf_counter() - t0
        b = model.block
        p = b.default_parameters()
        x = np.asarray(b.init(p), dtype=float).ravel()
        u = np.asarray(model.phi_home) + 1e-4
        for k in range(5):  # a moving state
            x = np.asarray(b.update(k * H, H, x, u, p)).ravel()
        step = b.step()
        phi = x[:model.n_actuators]
        timing = {
            "update": best_time(lambda b=b, x=x, u=u, p=p: b.update(0.0, H, x, u, p), args.repeat),
            "output": best_time(lambda b=b, x=x, u=u, p=p: b.output(0.0, x, u, p), args.repeat),
            "step": best_time(lambda s=step, x=x, u=u, p=p: s(0.0, H, x, u, p), args.repeat),
            "kinematics": best_time(lambda m=model, q=phi: m.kinematics(q), args.repeat),
        }
        worst, n_cfg = worst_fd_mismatch(model, sampler, args.samples, rng)
        rows.append((name, model, t_build, timing, worst, n_cfg))

    print(f"plant step from Python (casadi.Function calls, numpy in/out), h = {H * 1e3:g} ms, "
          f"median of {args.repeat} calls")
    print(f"{'robot':6}{'build s':>9}{'update us':>11}{'output us':>11}{'step us':>10}"
          f"{'kin us':>9}{'step/kin':>10}{'substeps':>10}")
    for name, model, t_build, tm, _, _ in rows:
        print(f"{name:6}{t_build:9.2f}{tm['update'] * 1e6:11.1f}{tm['output'] * 1e6:11.1f}"
              f"{tm['step'] * 1e6:10.1f}{tm['kinematics'] * 1e6:9.1f}"
              f"{tm['step'] / tm['kinematics']:10.1f}{model.block.metadata['n_substeps']:10d}")
    print(f"ctr/cdr step time ratio: {rows[1][3]['step'] / rows[0][3]['step']:.2f}")
    print()
    print(f"worst Jacobian mismatch vs central differences (step {FD_STEP:g}), "
          "max|J - J_fd| / max|J|:")
    for name, _, _, _, worst, n_cfg in rows:
        print(f"  {name}: {worst:.3e} over {n_cfg} configurations (home included)")
    print()
    print("actuator loops (python-control, linearised):")
    for name, model, *_ in rows:
        seen = set()
        for a in model.actuators:
            if a.transmission.kind in seen:
                continue
            seen.add(a.transmission.kind)
            perf = loop_performance(a)
            print(f"  {name} {a.transmission.kind:10} crossover {perf.crossover_hz:6.2f} Hz  "
                  f"PM {perf.phase_margin_deg:5.1f} deg  bandwidth {perf.bandwidth_hz:5.1f} Hz  "
                  f"rise {perf.rise_time * 1e3:5.2f} ms  overshoot {perf.overshoot:4.1f} %  "
                  f"GM +{perf.gain_margin_db:.1f} / {perf.gain_reduction_margin_db:.1f} dB")


if __name__ == "__main__":
    main()
