"""An independent solution of the compliant CTR's mechanics, for the tests only.

Written apart from :mod:`ptczd_cosim.plants.ctr_cosserat` (numpy and scipy, no CasADi, no code
shared): a twist-free (Bishop) backbone frame parametrised by a unit quaternion instead of tube
1's material frame and a rotation matrix, the absolute tube angles ``psi_i`` instead of the
relative ones, the bending moment in the backbone frame instead of the base frame, and
collocation (``scipy.integrate.solve_bvp``, the sections stacked on one unit interval with
continuity conditions) instead of RK4 shooting. The mechanics are the same (Rucker, Jones and
Webster 2010): in the Bishop frame ``B`` (``B' = B [u]_x``, ``u_z = 0``) with tube ``i``'s
material frame ``B R_z(psi_i)``,

    u_xy = (m_xy + sum_i k_i R_z(psi_i) u*_i) / sum_i k_i,
    m' = -u x m - e3 x (B^T F),   psi_i' = u_iz,
    G_i J_i u_iz' = k_i (u_ix u*_iy - u_iy u*_ix),   u_i = R_z(psi_i)^T u,

``psi_i(0) = alpha_i - beta_i u_iz(0)``, ``u_iz = 0`` at every tube end and ``m = 0`` at the tip.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_bvp


def _quat_rot(q):
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def _sections(tubes, phi):
    """``(length, present (n), curved (n), ends_here (n))`` of the nonzero sections."""
    n = len(tubes.lengths)
    beta = np.asarray(phi[n:], float)
    ends = np.maximum(0.0, beta + np.asarray(tubes.lengths))
    starts = np.maximum(0.0, beta + np.asarray(tubes.lengths) - np.asarray(tubes.curved_lengths))
    pts = np.unique(np.concatenate([[0.0], starts, ends]))
    out = []
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        if b - a < 1e-12:
            continue
        mid = 0.5 * (a + b)
        present = mid < ends
        curved = present & (mid > starts)
        out.append((b - a, present, curved, np.isclose(ends, b, atol=1e-12)))
    return out, ends


def solve_compliant_ctr(tubes, gj, phi, tip_force=(0.0, 0.0, 0.0), nodes=30, tol=1e-9):
    """Tip position (m) of the compliant CTR by collocation; raises when it does not converge.

    ``tubes`` is a :class:`~ptczd_cosim.plants.ctr.CtrParams` (read as plain numbers), ``gj`` the
    torsional stiffnesses (N m^2), ``phi`` the actuators, ``tip_force`` N in the base frame.
    """
    n = len(tubes.lengths)
    k = np.asarray(tubes.youngs_moduli) * np.asarray(tubes.second_moments)
    kap = np.asarray(tubes.precurvatures, float)
    gj = np.asarray(gj, float)
    alpha, beta = np.asarray(phi[:n], float), np.asarray(phi[n:], float)
    force = np.asarray(tip_force, float)
    secs, _ = _sections(tubes, phi)
    ns = len(secs)
    d = 10 + 2 * n  # p (3), q (4), m (3), psi (n), uz (n)

    def f_sec(y, length, present, curved):
        q, m = y[3:7], y[7:10]
        psi, uz = y[10:10 + n], y[10 + n:]
        kk = k * present
        ksum = kk.sum()
        ws = kk * curved * kap
        ux = (m[0] - np.sum(ws[:, None] * np.sin(psi), axis=0)) / ksum
        uy = (m[1] + np.sum(ws[:, None] * np.cos(psi), axis=0)) / ksum
        rot = np.stack([_quat_rot(q[:, j]) for j in range(q.shape[1])])  # (M, 3, 3)
        dp = rot[:, :, 2].T
        # q' = 1/2 q (x) (0, u), u = (ux, uy, 0)
        w, x, yy, z = q
        dq = 0.5 * np.array([-x * ux - yy * uy, w * ux - z * uy, w * uy + z * ux,
                             x * uy - yy * ux])
        fb = np.einsum("mji,j->im", rot, force)  # B^T F
        u = np.array([ux, uy, np.zeros_like(ux)])
        e3xf = np.array([-fb[1], fb[0], np.zeros_like(ux)])
        dm = -np.cross(u.T, m.T).T - e3xf
        dpsi = present[:, None] * uz
        uix = np.cos(psi) * ux + np.sin(psi) * uy
        duz = (present * curved * k * kap / gj)[:, None] * uix
        return length * np.vstack([dp, dq, dm, dpsi, duz])

    def fun(x, Y):
        out = np.empty_like(Y)
        for j, (length, present, curved, _) in enumerate(secs):
            out[j * d:(j + 1) * d] = f_sec(Y[j * d:(j + 1) * d], length, present, curved)
        return out

    def bc(ya, yb):
        res = []
        y0 = ya[:d]
        res += list(y0[0:3])
        res += list(y0[3:7] - np.array([1.0, 0, 0, 0]))
        res += list(y0[10:10 + n] + beta * y0[10 + n:] - alpha)
        for j in range(ns - 1):
            res += list(ya[(j + 1) * d:(j + 2) * d] - yb[j * d:(j + 1) * d])
        yt = yb[(ns - 1) * d:]
        res += list(yt[7:10])
        res.append(yt[10 + n])
        # each tube's torque vanishes at its end (held beyond it); tube 1's is the tip's m_z
        for i in range(1, n):
            j_end = next((j for j, s in enumerate(secs) if s[3][i]), None)
            val = (yb[j_end * d + 10 + n + i] if j_end is not None else ya[10 + n + i])
            res.append(val)
        return np.array(res)

    x = np.linspace(0.0, 1.0, nodes)
    Y = np.zeros((ns * d, nodes))
    s0 = 0.0
    for j, (length, *_rest) in enumerate(secs):
        Y[j * d + 2] = s0 + length * x
        Y[j * d + 3] = 1.0
        Y[j * d + 10:j * d + 10 + n] = alpha[:, None]
        s0 += length
    sol = solve_bvp(fun, bc, x, Y, tol=tol, max_nodes=20000)
    if not sol.success:
        raise RuntimeError(f"solve_bvp: {sol.message}")
    return sol.sol(1.0)[(ns - 1) * d:(ns - 1) * d + 3]
