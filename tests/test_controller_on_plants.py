"""The PTCZD controller on the CDR plant with its motor PID loops (not ideal actuators)."""

import numpy as np
import pytest
from support.closed_loop import plant_loop

from ptczd_cosim.blocks.reference import ReferenceParams, build_reference
from ptczd_cosim.controllers import ControllerParams, build_controller, probing_duration
from ptczd_cosim.plants import build_cdr

H = 1e-3
T_CONV = 0.5
SETTLE = 0.1  # the 30 Hz position loops settle a probe to 2 % in ~90 ms
PHI0 = np.array([0.002, -0.001, -0.001, 0.012, -0.006, -0.006])  # a C-shaped bend, m


def _run(feedback: int):
    cdr = build_cdr()
    pp = cdr.block.parameter_vector({f"phi0[{i + 1}]": v for i, v in enumerate(PHI0)})
    r0 = np.asarray(cdr.kinematics(PHI0)).ravel()
    cpar = ControllerParams(t_conv=T_CONV, nu_s=1 / T_CONV, phi0=tuple(PHI0), probe_delta=1e-4,
                            probe_settle=SETTLE, actuator_feedback=feedback)
    ctrl = build_controller(params=cpar)
    t_ctrl = probing_duration(6, SETTLE)
    ref = build_reference(ReferenceParams(
        path=2, center=tuple(r0 + [0.0, -0.02, 0.0]), t_start=t_ctrl,
        lissajous_amplitude=(0.03, 0.02, 0.0)))
    t, yp, yc, yr, code = plant_loop(cdr.block, pp, ctrl, ctrl.parameter_vector(), ref,
                                     ref.parameter_vector(), H, t_ctrl + 1.5)
    assert np.all(code == 0)
    tau = t - t_ctrl
    e = np.linalg.norm(yr[:, 0:3] - yp[:, 0:3], axis=1)
    return tau, e


def test_with_measured_actuator_rates_the_error_converges_by_t_conv():
    tau, e = _run(feedback=1)
    assert e[tau >= 0][0] > 0.03
    # 3.7e-7 m seen after t_c with the 1 kHz loop; the bound leaves a factor ~30
    assert e[tau >= 1.05 * T_CONV].max() <= 1e-5


def test_with_own_commands_the_actuator_lag_is_read_as_a_jacobian_error():
    """The paper's idealisation (estimator fed with the block's own command rates) fails on
    real motor loops: their ~5 ms lag makes r_a_dot - J_A phi_dot large at the start of
    control, and eq. (15) turns that into a wrong J_A. This is why the guard exists."""
    tau, e = _run(feedback=0)
    assert e[tau >= 1.05 * T_CONV].max() > 1e-3


if __name__ == "__main__":  # pragma: no cover
    pytest.main([__file__])
