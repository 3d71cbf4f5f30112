"""A second path to the same numbers: fmpy's SSP simulator (``fmpy.ssp.simulation.simulate_ssp``,
a Jacobi scheme) runs the SSP our engine runs, and gives the same values bit for bit.

fmpy 0.3.32 records, in the row of time t_k, the connector values *after* the step from t_k
(values at t_{k+1}); it starts every connector at 0.0 and ignores parameter bindings in the SSD
(parameters go in as a parameter set). The systems here have every output 0 at t = 0 and a step
that is a power of two (fmpy accumulates ``time += step``), so both runs make identical FMI calls.
"""

from __future__ import annotations

import numpy as np
import pytest
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import read_ssv as fmpy_read_ssv

from ptczd_cosim.master import simulate
from ptczd_cosim.ssp import (
    Component,
    Connection,
    Connector,
    DefaultExperiment,
    ParameterBinding,
    ParameterSet,
    SystemStructure,
    write_ssp,
)


@pytest.fixture(scope="module")
def ssp(fmus, tmp_path_factory):
    io = (Connector("u", "input"), Connector("y", "output"))
    params = ParameterSet("params", {"src.a": 1.5, "osc.w": 3.0})
    s = SystemStructure(
        "oscillators",
        (
            Component("src", "resources/ramp.fmu", (Connector("y", "output"),)),
            Component("osc", "resources/sine.fmu", (Connector("y", "output"),)),
            Component("i1", "resources/integrator.fmu", io),
            Component("i2", "resources/integrator.fmu", io),
            Component("i3", "resources/integrator.fmu", io),
        ),
        (
            Connection("src", "y", "i1", "u"),
            Connection("i1", "y", "i2", "u"),
            Connection("osc", "y", "i3", "u"),
        ),
        parameter_bindings=(ParameterBinding(params, source="resources/params.ssv"),),
        default_experiment=DefaultExperiment(0.0, 2.0, 1 / 32),
    )
    path = tmp_path_factory.mktemp("fmpy") / "oscillators.ssp"
    return write_ssp(
        s, path, {f"resources/{n}.fmu": fmus[n] for n in ("ramp", "sine", "integrator")}
    )


def test_fmpy_simulate_ssp_gives_our_jacobi_result(ssp, tmp_path):
    import zipfile

    with zipfile.ZipFile(ssp) as zf:
        zf.extract("resources/params.ssv", tmp_path)
    parameter_set = fmpy_read_ssv(str(tmp_path / "resources/params.ssv"))
    theirs = simulate_ssp(str(ssp), stop_time=2.0, step_size=1 / 32, parameter_set=parameter_set)
    names = [n for n in theirs.dtype.names if n != "time"]
    ours = simulate(ssp, algorithm="jacobi", record=names)
    assert len(theirs) == 64 and len(ours) == 65
    np.testing.assert_array_equal(theirs["time"], ours.time[:-1])
    for n in names:
        assert theirs[n].tobytes() == ours[n][1:].tobytes(), n
    # and the parameters from the SSD's binding reached the FMUs
    np.testing.assert_allclose(ours["src.y"], 1.5 * ours.time, rtol=1e-15)
