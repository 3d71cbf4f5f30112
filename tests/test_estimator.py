"""The Jacobian estimator of eq. (15) through a point-to-point motion that comes to rest.

The plant is the quadratic test plant (its Jacobian ``A + B diag(phi)`` changes as it moves) and
its actuators measure what real motor loops driven by zero-order-held commands measure: the exact
rate, and an acceleration whose sample carries a bias ``-K_ALIAS phi_dot`` (the CTR's motor loops
showed a sampled ``phi_ddot`` of about ``-30 phi_dot``); the plant's tip acceleration is computed
from that same sample, as the plant blocks do. Eq. (15) with instantaneous accelerations turns
the bias into a positive feedback on the Jacobian error (``ptczd_cosim.controllers.interface``,
:func:`sampled_znd_estimator`), the sampled-data form does not.
"""

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest
from support.closed_loop import A_TRUE, B_QUAD, closed_loop, col, quadratic_plant

from ptczd_cosim.controllers import ControllerParams, build_controller, probing_duration
from ptczd_cosim.controllers.interface import assemble, znd_estimator
from ptczd_cosim.controllers.ptczd import ptczd_method
from ptczd_cosim.ptczd import activation

K_ALIAS = 30.0  # 1/s: bias of the sampled actuator acceleration per unit rate
T_CONV = 5.0  # s, the point-to-point task's t_c; nu_s = 1 / t_c (Sec. III-D)
T_END = 8.0  # s of task time: 3 s of rest after t_c
SETTLE = 0.01  # s, probing hold (the plant settles at once)
PARAMS = ControllerParams(t_conv=T_CONV, nu_s=1 / T_CONV, probe_settle=SETTLE,
                          probe_delta=1e-4, actuator_feedback=1)
T_CTRL = probing_duration(6, SETTLE)


def aliased_actuators(phi, phi_dot, phi_ddot):
    """Exact positions and rates; the acceleration sample biased by ``-K_ALIAS phi_dot``."""
    return phi, phi_dot, phi_ddot - K_ALIAS * phi_dot


def _old_update_block():
    """The PTCZD block with eq. (15) on instantaneous accelerations and the undamped
    ``pinv(phi_dot)`` (:func:`znd_estimator`, the OZND's form), with its former 1e-9 guard."""
    method = replace(
        ptczd_method(),
        estimator=lambda ctx: znd_estimator(
            ctx, lambda eps: ctx.P["nu_s"] * activation(eps, ctx.P["p"])),
        extra_state={}, extra_x0=lambda P: ca.DM.zeros(0, 1))
    return assemble(method, replace(PARAMS, phi_dot_min=1e-9, excite=0.0), 3, 6, 10)


def _jacobian(phi):
    return A_TRUE + B_QUAD @ np.diag(phi)


def _run(blk):
    tau, y, u, names = closed_loop(blk, T_CTRL, "point", T_END, plant=quadratic_plant,
                                   actuators=aliased_actuators, check_status=False)
    return tau, y, u, names


@pytest.fixture(scope="module")
def new_run():
    """The sampled-data update without the excitation at rest (``excite = 0``)."""
    return _run(build_controller(params=replace(PARAMS, excite=0.0)))


@pytest.fixture(scope="module")
def excited_run():
    """The PTCZD block as it comes: the sampled-data update and the excitation at rest."""
    return _run(build_controller(params=PARAMS))


def _full_error(tau, y, u, names):
    """``||J_A - J||_F / ||J||_F`` per sample."""
    JA = col(names, y, "J_A").reshape(-1, 3, 6)
    J = np.stack([_jacobian(p) for p in u[:, 15:21]])
    return np.linalg.norm(JA - J, axis=(1, 2)) / np.linalg.norm(J, axis=(1, 2))


def test_estimator_stays_on_and_converges_in_the_excited_directions(new_run):
    tau, y, u, names = new_run
    assert np.all(np.isfinite(y))
    ctrl = tau > 0
    phi, v = u[:, 15:21], u[:, 21:27]  # measured actuator positions and rates
    JA = col(names, y, "J_A").reshape(-1, 3, 6)
    speed = np.linalg.norm(v, axis=1)
    moving = ctrl & (speed > 0.01 * speed[ctrl].max())
    # the error of J_A along the direction of motion, relative to ||J||_F: J_A phi_dot must
    # follow r_a_dot although J changes by about 5 % of ||J||_F over the motion; the sampled
    # update lags the change of J by about one period (1.5e-4 seen), 1e-3 leaves a factor 6
    J = np.stack([_jacobian(p) for p in phi])
    units = v / np.maximum(speed, 1e-300)[:, None]
    along = np.linalg.norm(np.einsum("kij,kj->ki", J - JA, units), axis=1)
    rel = along / np.linalg.norm(J, axis=(1, 2))
    assert rel[moving].max() <= 1e-3
    change = np.linalg.norm(J[moving][-1] - J[moving][0]) / np.linalg.norm(J[moving][0])
    assert change >= 0.03, "the plant's Jacobian must change over the motion"
    # at rest (from t_c + 1 s) J_A is finite and still: the damped pinv(phi_dot) lets the
    # rounding-level rates move it by less than 1e-9 of its size
    rest = tau >= T_CONV + 1.0
    drift = np.abs(JA[rest] - JA[rest][0]).max() / np.abs(JA[rest][0]).max()
    assert drift <= 1e-9
    # and the task converged by t_c: e below 1e-3 of e(0) from 1.05 t_c on
    e = np.linalg.norm(u[:, 0:3] - u[:, 6:9], axis=1)
    assert e[tau >= 1.05 * T_CONV].max() <= 1e-3 * e[ctrl][0]
    # the estimator applied its update in every control step but the first
    active = y[:, names.index("estimator_active")][ctrl]
    assert active.mean() >= 0.99


def test_excitation_at_rest_learns_every_column(new_run, excited_run):
    """Without excitation J_A at rest is right only along the path: the rest of the change of
    J over the motion (about 3.5 % of ||J||_F here) stays. With the excitation at rest the
    estimator learns J in every direction within the 3 s of rest, while the tip stays within
    ``excite |e(0)|`` of the target (the bound of its amplitudes, ``_excitation``)."""
    err_off = _full_error(*new_run)
    err_on = _full_error(*excited_run)
    tau, y, u, names = excited_run
    ctrl = tau > 0
    assert np.all(np.isfinite(y))
    # both start from the same probe: the runs differ only once the reference is at rest
    assert err_on[ctrl][0] == err_off[ctrl][0]
    assert err_off[-1] >= 0.02, "the unexcited part of J's change must remain without excitation"
    # 7.2e-4 seen; 2e-3 is 17 times below the unexcited error and leaves a factor 2.7
    assert err_on[-1] <= 2e-3
    e = np.linalg.norm(u[:, 0:3] - u[:, 6:9], axis=1)
    assert e[tau >= 1.05 * T_CONV].max() <= PARAMS.excite * e[ctrl][0]
    active = y[:, names.index("estimator_active")][ctrl]
    assert active.mean() >= 0.99


def test_old_update_diverges_on_the_aliased_accelerations():
    """Eq. (15) with instantaneous accelerations: ``-(a . v / |v|^2) = K_ALIAS`` while the
    motion runs, against ``nu_s H`` with ``nu_s = 0.2 1/s``: the error along ``phi_dot`` grows
    until the run leaves the finite numbers or J_A is off by more than ||J||."""
    tau, y, u, names = _run(_old_update_block())
    JA = col(names, y, "J_A").reshape(-1, 3, 6)
    J = np.stack([_jacobian(p) for p in u[:, 15:21]])
    err = np.linalg.norm(JA - J, axis=(1, 2)) / np.linalg.norm(J, axis=(1, 2))
    finite = np.all(np.isfinite(y), axis=1)
    assert (not finite.all()) or err[tau > 0].max() > 1.0
