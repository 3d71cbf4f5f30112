"""The numbers behind the foundation's claims, over the full grids (the tests assert bounds).

Prints the worst |t_s - t_c| / t_c over xi0 in {±1e-6, ±1e-3, ±0.1, ±0.5, ±1, ±2, ±3} and
t_c in {0.1, 1, 5} s (closed form of eq. 8, and the time a Radau integration of eq. 2 at
rtol 1e-10 reaches |xi| <= 1e-40), the worst relative deviation of that integration from the
exact trajectory while |xi| > 1e-6, and the worst tracking error after 1.05 t_c of the
controller block on the linear test plant (t_c in {0.5, 1, 5} s, tracking and point-to-point).

Run: python benchmarks/convergence_grid.py   (about 2 minutes)
"""

import sys
from pathlib import Path

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from ptczd_cosim import ptczd
from ptczd_cosim.controllers import ControllerParams, build_controller, probing_duration

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from support.closed_loop import closed_loop  # noqa: E402

P = 0.9
XI0 = [s * v for v in (1e-6, 1e-3, 0.1, 0.5, 1.0, 2.0, 3.0) for s in (1, -1)]


def main() -> None:
    z = ca.SX.sym("z")
    h_fun = ca.Function("H", [z], [ptczd.activation(z, P)])
    dh_fun = ca.Function("dH", [z], [ca.jacobian(ptczd.activation(z, P), z)])
    worst_ts = worst_reach = worst_traj = 0.0
    for t_c in (0.1, 1.0, 5.0):
        for x0 in XI0:
            nu = ptczd.convergence_speed(x0, P, t_c)
            worst_ts = max(worst_ts, abs(ptczd.settling_time(x0, P, nu) - t_c) / t_c)
            clip = max(abs(x0), 5.0)

            def rhs(_t, y, nu=nu, clip=clip):
                return [-nu * float(h_fun(np.clip(y[0], -clip, clip)))]

            def jac(_t, y, nu=nu, clip=clip):
                return [[-nu * float(dh_fun(np.clip(y[0], -clip, clip))) if y[0] != 0 else 0.0]]

            def reached(_t, y):
                return abs(y[0]) - 1e-40

            reached.terminal = True
            first = min(1e-3 * abs(x0) / (nu * abs(ptczd.activation(x0, P))), 1e-3 * t_c)
            sol = solve_ivp(rhs, (0, 2 * t_c), [x0], method="Radau", rtol=1e-10, atol=1e-300,
                            jac=jac, first_step=first, events=reached)
            worst_reach = max(worst_reach, abs(sol.t_events[0][0] - t_c) / t_c)
            keep = np.abs(sol.y[0]) > 1e-6
            if keep.any():
                exact = ptczd.exact_trajectory(sol.t[keep], x0, P, nu)
                worst_traj = max(worst_traj, float(np.max(np.abs(sol.y[0][keep] / exact - 1))))
    print(f"worst |t_s - t_c|/t_c, closed form (eq. 8):          {worst_ts:.3e}")
    print(f"worst |t_reach - t_c|/t_c, Radau rtol 1e-10:          {worst_reach:.3e}")
    print(f"worst deviation from the exact trajectory (|xi|>1e-6): {worst_traj:.3e}")
    worst = 0.0
    for t_c in (0.5, 1.0, 5.0):
        for task in ("tracking", "point"):
            blk = build_controller(params=ControllerParams(t_conv=t_c, nu_s=1 / t_c,
                                                           probe_settle=0.01))
            tau, _, u, _ = closed_loop(blk, probing_duration(6, 0.01), task, 1.2 * t_c + 1.0)
            e = np.linalg.norm(u[:, 0:3] - u[:, 6:9], axis=1)
            worst = max(worst, float(e[tau >= 1.05 * t_c].max()))
    print(f"worst ||e|| after 1.05 t_c on the linear plant:       {worst:.3e} m")


if __name__ == "__main__":
    main()
