"""FMI 3.0 FMUs and the Model Exchange interface of the plants, against the FMI 2.0
Co-Simulation FMUs of the same blocks.

Second paths used: fmpy (an importer independent of our master) runs both versions and both
interfaces; the FMU's directional and adjoint derivatives are compared with CasADi's Jacobian of
the block's ``derivative`` and ``output`` evaluated in Python; our master runs the same system
with FMI 2.0 and with FMI 3.0 components.

The default selection builds the FMI 3.0 FMUs of the small master test blocks, of a damped
oscillator (a block with a continuous-time form, integrated by the plants' RK4 step) and of the
sensor, and uses the session's FMI 2.0 CDR plant; the FMI 3.0 plants (the Cosserat plant's Model
Exchange, whose outputs solve the rod, among them) and the rest of the catalogue are checked
under ``-m slow``.
"""

from __future__ import annotations

import ctypes
import zipfile

import casadi as ca
import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Model
from fmpy.fmi3 import FMU3Model, FMU3Slave
from fmpy.validation import validate_fmu
from support.blocks import BUILDERS, make_ssp
from test_cdr_cosserat import KEPT_JACOBIAN_REL_TOL

from ptczd_cosim.blocks.base import Block, Variable, vector_variables
from ptczd_cosim.fmu import export_fmu
from ptczd_cosim.fmu.build import CATALOGUE, build_all, ensure_fmu
from ptczd_cosim.master import simulate
from ptczd_cosim.plants.plant_block import rk4_step

#: FMI 3.0 against FMI 2.0 Co-Simulation: the same generated C and the same shared core
#: (fmu_core.h) perform the same floating-point operations in the same order, so the outputs are
#: equal bit for bit; 1e-12 is the agreement asked of them, checked alongside the equality.
TOL_VERSIONS = 1e-12
#: Model Exchange under CVODE (rtol 1e-10, fmpy's atol = rtol * nominal = 1e-10 on states of
#: order 1e-3 .. 1) against the Co-Simulation step (RK4, 10 sub-steps of 0.1 ms: |h lambda|
#: <= 0.5 for the fastest actuator mode, local error ~ (h lambda)^5 / 120 of a mode that has
#: decayed within a few ms): both errors are far below the 1e-5 m the interface must meet in tip
#: position at t = 1 s (measured: about 1e-10 m for the CDR).
TOL_TIP_ME = 1e-5
#: The oscillator under CVODE (rtol 1e-10) against its RK4 step (h |lambda| = 0.02 per
#: sub-step): RK4's global error ~ (h |lambda|)^4 / 120 ~ 1e-9 of the unit response.
TOL_OSCILLATOR_ME = 1e-8
#: The Cosserat plant's tip under Model Exchange (the rod solved by Newton at the present
#: actuator state) against Co-Simulation (solved by chord steps on a kept linearisation, or
#: Newton, to the same residual tolerance): the actuator integration as above, plus the two
#: solves' residuals (<= RESIDUAL_TOL = 1e-9 N) times the tip compliance (~2 m/N), ~2e-9 m
#: (test_cdr_cosserat.CHORD_TIP_TOL bounds it by 1e-8 m): the same 1e-5 m holds.
#: Its Jacobian output J is, in Co-Simulation, that of the last linearisation, within
#: relin_phi of the present state, and under Model Exchange that of the present state: they
#: differ by the kept Jacobian's error (test_cdr_cosserat.KEPT_JACOBIAN_REL_TOL, 2e-3 of
#: max |J|).
TOL_JACOBIAN_ME_COSSERAT = KEPT_JACOBIAN_REL_TOL
#: FMU directional derivatives against CasADi's Jacobian evaluated in Python: the same
#: expression graph, evaluated by generated C and by CasADi's virtual machine (last-bit
#: differences of libm calls only).
RTOL_JAC = 1e-10
#: step of phi_cmd[1] at t = 0 (m): a 1 mm tendon pull, well inside the actuator range.
STEP = 1e-3
#: the pneumatic plant's step on chamber 1, Pa (1 kPa: twice the scenarios' probe)
STEP_PA = 1e3
STOP = 1.0

DEFAULT_FMUS = ["sensor"]
OTHER_FMUS = sorted(set(CATALOGUE) - set(DEFAULT_FMUS))
PLANTS_ME = ["cdr_plant", "ctr_plant", "pcr_plant", "cdr_cosserat_plant"]


def oscillator_block() -> Block:
    """A damped oscillator driven by ``u`` (Model Exchange and Co-Simulation):
    ``x1' = x2``, ``x2' = w^2 (u - x1) - 2 zeta w x2``; outputs ``x1`` and ``x2 + u / 2`` (direct
    feedthrough); its update is the plants' RK4 step of that right-hand side (10 sub-steps)."""
    t, h = ca.SX.sym("t"), ca.SX.sym("h")
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("p", 2)
    xs, up = ca.SX.sym("xs", 2), ca.SX.sym("up", 3)  # up = [u; w; zeta]
    w, zeta = up[1], up[2]
    rhs = ca.Function("rhs", [xs, up],
                      [ca.vertcat(xs[1], w**2 * (up[0] - xs[0]) - 2 * zeta * w * xs[1])])
    return Block(
        "oscillator", "damped oscillator for the Model Exchange tests",
        inputs=(Variable("u", "m", "position command", 0.0),),
        outputs=vector_variables("y", 2, "m", "position, rate plus half the command"),
        parameters=(Variable("w", "rad/s", "natural frequency", 20.0, min=0.0),
                    Variable("zeta", "1", "damping ratio", 0.3, min=0.0)),
        state_names=("x1", "x2"),
        init=ca.Function("init", [p], [ca.SX.zeros(2)]),
        output=ca.Function("output", [t, x, u, p], [ca.vertcat(x[0], x[1] + u / 2)]),
        update=ca.Function("update", [t, h, x, u, p],
                           [rk4_step(rhs, x, ca.vertcat(u, p), h, 10)]),
        derivative=ca.Function("derivative", [t, x, u, p], [rhs(x, ca.vertcat(u, p))]),
        default_step=0.01, default_stop=1.0,
    )


@pytest.fixture(scope="session")
def project3(fmu_dir, tmp_path_factory):
    """name -> (FMI 2.0 path, FMI 3.0 path) of the FMUs of the default selection (built once;
    the catalogue's FMI 2.0 FMUs are the session's, shared with the other tests)."""
    out = {name: (ensure_fmu(name, fmu_dir).path,
                  ensure_fmu(name, fmu_dir, fmi_version="3.0").path) for name in DEFAULT_FMUS}
    root = tmp_path_factory.mktemp("oscillator")
    block = oscillator_block()
    out["oscillator"] = tuple(export_fmu(block, root / v / "oscillator.fmu", fmi_version=v)
                              for v in ("2.0", "3.0"))
    return out


def _pair(project3, fmu_dir, name):
    if name in project3:
        return project3[name]
    return tuple(ensure_fmu(name, fmu_dir, fmi_version=v).path for v in ("2.0", "3.0"))


def _step_input(path, step: float = STEP) -> dict[str, float]:
    """A step on the FMU's first input; none for an FMU without inputs (a source such as the
    reference or the disturbance: its free run is compared)."""
    md = read_model_description(str(path))
    first = next((v for v in md.modelVariables if v.causality == "input"), None)
    return {} if first is None else {first.name: float(first.start) + step}


def _cs(path, start):
    return simulate_fmu(str(path), fmi_type="CoSimulation", stop_time=STOP, start_values=start,
                        output_interval=1e-3)


# ---------------------------------------------------------------------------------- archives

@pytest.mark.parametrize("name", [*DEFAULT_FMUS, "oscillator"])
def test_fmi3_fmu_validates(project3, name):
    path2, path3 = project3[name]
    assert validate_fmu(str(path3)) == []
    assert validate_fmu(str(path2)) == []  # with its Model Exchange part for the oscillator
    md = read_model_description(str(path3))
    assert md.fmiVersion == "3.0" and md.coSimulation.canGetAndSetFMUstate
    assert (md.modelExchange is not None) == (name == "oscillator")
    with zipfile.ZipFile(path3) as zf:
        names = set(zf.namelist())
    assert {f"binaries/x86_64-linux/{name}.so", "sources/fmi3_wrapper.c", "sources/fmu_core.h",
            "sources/model.c", "sources/buildDescription.xml"} <= names


@pytest.mark.slow
@pytest.mark.parametrize("name", OTHER_FMUS)
def test_fmi3_fmu_validates_rest_of_catalogue(project3, fmu_dir, name):
    _, path3 = _pair(project3, fmu_dir, name)
    assert validate_fmu(str(path3)) == []


def test_build_writes_both_versions_from_one_generation(tmp_path):
    res = build_all(["sensor"], tmp_path, fmi_versions=("2.0", "3.0"))
    assert [(r.fmi_version, r.path.relative_to(tmp_path).as_posix(), r.built) for r in res] == [
        ("2.0", "sensor.fmu", True), ("3.0", "fmi3/sensor.fmu", True)]
    again = build_all(["sensor"], tmp_path, fmi_versions=("2.0", "3.0"))
    assert not any(r.built for r in again)  # cached, per version
    with zipfile.ZipFile(res[0].path) as z2, zipfile.ZipFile(res[1].path) as z3:
        assert z2.read("sources/model.c") == z3.read("sources/model.c")
        assert z2.read("sources/fmu_core.h") == z3.read("sources/fmu_core.h")


# ---------------------------------------------------------------------------------- FMI 3 vs 2

def _compare_versions(path2, path3):
    start = _step_input(path2)
    r2, r3 = _cs(path2, start), _cs(path3, start)
    assert r2.dtype.names == r3.dtype.names and len(r2) == len(r3) == 1001
    worst = max(float(np.max(np.abs(r2[n] - r3[n]))) for n in r2.dtype.names)
    assert worst <= TOL_VERSIONS
    for n in r2.dtype.names:
        np.testing.assert_array_equal(r2[n], r3[n])


@pytest.mark.parametrize("name", [*DEFAULT_FMUS, "oscillator"])
def test_fmi3_cs_equals_fmi2_cs_under_fmpy(project3, name):
    _compare_versions(*project3[name])


@pytest.mark.slow
@pytest.mark.parametrize("name", OTHER_FMUS)
def test_fmi3_cs_equals_fmi2_cs_rest_of_catalogue(project3, fmu_dir, name):
    _compare_versions(*_pair(project3, fmu_dir, name))


# ---------------------------------------------------------------------------------- Model Exchange

def _me_against_cs(paths, outputs, tol, relative=(), rtol=0.0, step=STEP):
    """Model Exchange under CVODE against Co-Simulation (FMI 2.0), at t = STOP, for each archive
    in ``paths``: ``outputs`` within ``tol``, ``relative`` within ``rtol`` of their largest
    magnitude; returns the largest difference of ``outputs``."""
    start = _step_input(paths[0], step)
    cs = _cs(paths[0], start)
    end_cs = np.array([cs[n][-1] for n in outputs])
    rel_cs = np.array([cs[n][-1] for n in relative])
    assert cs["time"][-1] == pytest.approx(STOP)
    worst = 0.0
    for path in paths:
        me = simulate_fmu(str(path), fmi_type="ModelExchange", solver="CVode",
                          relative_tolerance=1e-10, stop_time=STOP, start_values=start,
                          output_interval=1e-3, output=[*outputs, *relative])
        assert me["time"][-1] == pytest.approx(STOP)
        end_me = np.array([me[n][-1] for n in outputs])
        worst = max(worst, float(np.max(np.abs(end_me - end_cs))))
        # the step moved the outputs (the comparison is not between two systems at rest):
        # by 1 mm (oscillator), 13 mm (CDR tip), 35 um (CTR tip, 1 mrad on tube 1)
        assert np.max(np.abs(end_me - np.array([cs[n][0] for n in outputs]))) > 1e-5
        if relative:
            rel_me = np.array([me[n][-1] for n in relative])
            assert np.max(np.abs(rel_me - rel_cs)) <= rtol * np.max(np.abs(rel_cs))
    assert worst <= tol
    return worst


TIP = ("r_a[1]", "r_a[2]", "r_a[3]")
JACOBIAN_CDR = tuple(f"J[{i + 1},{k + 1}]" for i in range(3) for k in range(6))


def test_model_exchange_under_cvode_matches_co_simulation(project3, fmu_dir):
    _me_against_cs(project3["oscillator"], ("y[1]", "y[2]"), TOL_OSCILLATOR_ME)
    # the CDR plant's FMI 2.0 archive (the session's): tip position at t = 1 s
    _me_against_cs((ensure_fmu("cdr_plant", fmu_dir).path,), TIP, TOL_TIP_ME)


@pytest.mark.slow
@pytest.mark.parametrize("name", PLANTS_ME)
def test_model_exchange_matches_co_simulation_plants_both_versions(project3, fmu_dir, name):
    if name == "cdr_cosserat_plant":
        _me_against_cs(_pair(project3, fmu_dir, name), TIP, TOL_TIP_ME, JACOBIAN_CDR,
                       TOL_JACOBIAN_ME_COSSERAT)
    else:
        _me_against_cs(_pair(project3, fmu_dir, name), TIP, TOL_TIP_ME,
                       step=STEP_PA if name == "pcr_plant" else STEP)


#: the transient check of the Cosserat plant (its Model Exchange run to STOP takes ~30 s)
STOP_TRANSIENT = 0.05


@pytest.mark.slow  # building the Cosserat FMU takes minutes; tests/test_cdr_cosserat.py checks
# the Model Exchange form of the block in the default suite
def test_cosserat_model_exchange_follows_co_simulation_in_a_transient(tmp_path):
    """The Cosserat plant's FMI 2.0 archive under CVODE against Co-Simulation along the first
    50 ms of a 1 mm step on tendon 1, mid-motion: the step comes at the second communication
    point (1 ms), where the Co-Simulation drives leave their first-step hold, so both interfaces
    see the same command and differ by their integration (RK4 against CVODE, TOL_TIP_ME's
    derivation; measured 1.1e-8 m on a 10 mm motion) and the rod's solves (~2e-9 m)."""
    path = ensure_fmu("cdr_cosserat_plant", tmp_path, model_exchange=True).path
    md = read_model_description(str(path))
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    times = [0.0, 1e-3, 1e-3, STOP]
    signal = np.zeros(len(times), dtype=[("time", float)] + [(v.name, float) for v in inputs])
    signal["time"] = times
    for v in inputs:
        signal[v.name] = float(v.start)
    signal["phi_cmd[1]"][2:] += STEP
    runs = [simulate_fmu(str(path), fmi_type=kind, stop_time=STOP_TRANSIENT, input=signal,
                         output_interval=1e-3, output=list(TIP),
                         **({"solver": "CVode", "relative_tolerance": 1e-10}
                            if kind == "ModelExchange" else {}))
            for kind in ("CoSimulation", "ModelExchange")]
    cs, me = (np.array([r[n][-1] for n in TIP]) for r in runs)
    assert runs[1]["time"][-1] == runs[0]["time"][-1] == pytest.approx(STOP_TRANSIENT)
    moved = np.max(np.abs(cs - np.array([runs[0][n][0] for n in TIP])))
    assert moved > 1e-3  # mid-motion: the tip has moved by millimetres
    assert np.max(np.abs(me - cs)) <= TOL_TIP_ME


@pytest.mark.slow
@pytest.mark.parametrize("name", PLANTS_ME)
def test_plant_archives_with_model_exchange_validate(project3, fmu_dir, name):
    """Both archives of every plant with Model Exchange pass fmpy's validation and declare the
    block's continuous states (the Cosserat plant's: its actuator states alone) as theirs."""
    block = CATALOGUE[name].block()
    for path in _pair(project3, fmu_dir, name):
        assert validate_fmu(str(path)) == []
        md = read_model_description(str(path))
        assert md.modelExchange is not None and md.coSimulation is not None
        states = [v.name for v in md.modelVariables if v.name.startswith("state.")]
        assert states == [f"state.{s}" for s in block.state_names[:block.n_continuous]]


def _me_instance(cls, path, tmp_path):
    md = read_model_description(str(path))
    unzip = extract(str(path), unzipdir=str(tmp_path))
    ident = md.modelExchange.modelIdentifier
    fmu = cls(guid=md.guid, unzipDirectory=unzip, modelIdentifier=ident, instanceName="me")
    return md, fmu


#: The Cosserat plant's outputs solve the rod by Newton (to 1e-12 in the residual) from the
#: FMU's kept solution and, in Python, from the state's: their derivatives (second and third
#: of the shooting for J and r_a_ddot) are taken at solutions that differ by that tolerance times
#: the conditioning of the shooting (~1e6, as test_cdr_cosserat.RTOL_FMU). Measured: 0 (both
#: Newton iterations end on the same iterate at this state).
RTOL_JAC_SOLVED = 1e-6


@pytest.mark.parametrize("name, version", [
    ("cdr_plant", "2.0"), ("oscillator", "3.0"),
    pytest.param("cdr_plant", "3.0", marks=pytest.mark.slow),
    pytest.param("ctr_plant", "2.0", marks=pytest.mark.slow),
    pytest.param("cdr_cosserat_plant", "3.0", marks=pytest.mark.slow),
])
def test_model_exchange_jacobian_is_casadis(project3, fmu_dir, name, version, tmp_path):
    """d(dx/dt)/dx, d(dx/dt)/du and dy/dx of the FMU equal CasADi's Jacobians at a state off the
    initial one; FMI 3.0's adjoint is their transpose."""
    if name == "oscillator":
        block, path = oscillator_block(), project3[name][1]
    else:
        block = CATALOGUE[name].block()
        path = ensure_fmu(name, fmu_dir, fmi_version=version).path
    md, fmu = _me_instance(FMU2Model if version == "2.0" else FMU3Model, path, tmp_path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    nx, nu, nxc = block.n_state, len(block.inputs), block.n_continuous
    states = [vr[f"state.{s}"] for s in block.state_names[:nxc]]
    ders = [vr[f"der(state.{s})"] for s in block.state_names[:nxc]]
    inputs = [vr[v.name] for v in block.inputs]
    outputs = [vr[v.name] for v in block.outputs]
    p = block.default_parameters()
    u = np.array([v.start for v in block.inputs]) + STEP
    rng = np.random.default_rng(7)
    x = np.asarray(block.init(p), dtype=float).ravel()
    x[:nxc] += 1e-4 * rng.standard_normal(nxc)
    t = 0.25
    fmu.instantiate()
    try:
        if version == "2.0":
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            fmu.setReal(inputs, list(u))
        else:
            fmu.enterInitializationMode(startTime=0.0)
            fmu.setFloat64(inputs, list(u))
        fmu.exitInitializationMode()
        fmu.enterContinuousTimeMode()
        fmu.setTime(t)
        fmu.setContinuousStates((ctypes.c_double * nxc)(*x[:nxc]), nxc)

        def column(unknowns, known):
            return np.array(fmu.getDirectionalDerivative(unknowns, [known], [1.0]))

        got_fx = np.column_stack([column(ders, k) for k in states])
        got_fu = np.column_stack([column(ders, k) for k in inputs])
        got_yx = np.column_stack([column(outputs, k) for k in states])
        if version == "3.0":
            seed = rng.standard_normal(nxc)
            adj = np.array(fmu.getAdjointDerivative(ders, states, list(seed), nSensitivity=nxc))
            np.testing.assert_allclose(adj, got_fx.T @ seed, rtol=RTOL_JAC, atol=1e-12)
        fmu.terminate()
    finally:
        fmu.freeInstance()
    xs, held, us = ca.MX.sym("x", nxc), ca.MX.sym("held", nx - nxc), ca.MX.sym("u", nu)
    x_all = ca.vertcat(xs, held)
    f = block.derivative(t, x_all, us, p)
    if block.continuous_output is None:
        y, rtol_y = block.output(t, x_all, us, p), RTOL_JAC
    else:  # a rod solved at the present state, from the same kept solution
        y, rtol_y = block.continuous_output(t, x_all, us, p)[0], RTOL_JAC_SOLVED
    # CasADi's forward mode, one direction at a time as the FMU's J s (CasADi's evaluation of
    # several directions at once gives NaN in the Cosserat plant's r_a_ddot rows, whose
    # derivative is finite in each direction)
    sx, su = ca.MX.sym("sx", nxc), ca.MX.sym("su", nu)
    fwd = ca.Function("fwd", [xs, held, us, sx, su],
                      [ca.jtimes(f, xs, sx), ca.jtimes(f, us, su), ca.jtimes(y, xs, sx)])
    eye_x, eye_u = np.eye(nxc), np.eye(nu)
    cols_x = [fwd(x[:nxc], x[nxc:], u, eye_x[j], np.zeros(nu)) for j in range(nxc)]
    cols_u = [fwd(x[:nxc], x[nxc:], u, np.zeros(nxc), eye_u[j]) for j in range(nu)]
    want_fx = np.column_stack([np.asarray(c[0], dtype=float).ravel() for c in cols_x])
    want_fu = np.column_stack([np.asarray(c[1], dtype=float).ravel() for c in cols_u])
    want_yx = np.column_stack([np.asarray(c[2], dtype=float).ravel() for c in cols_x])
    assert np.abs(want_fx).max() > 0 and np.abs(want_fu).max() > 0  # not a trivial comparison
    for got, want, rtol in ((got_fx, want_fx, RTOL_JAC), (got_fu, want_fu, RTOL_JAC),
                            (got_yx, want_yx, rtol_y)):
        scale = np.abs(want).max()
        np.testing.assert_allclose(got, want, rtol=rtol, atol=rtol * scale)


# ---------------------------------------------------------------------------------- our master

@pytest.fixture(scope="session")
def fmus3(tmp_path_factory):
    """The small test blocks of support/blocks.py as FMI 3.0 FMUs."""
    root = tmp_path_factory.mktemp("master_fmus3")
    return {name: export_fmu(BUILDERS[name](), root / f"{name}.fmu", fmi_version="3.0")
            for name in ("ramp", "integrator", "gain", "fragile", "guarded")}


H = 1 / 64


def _chain(fmus, path):
    return make_ssp(
        path, fmus,
        [("src", "ramp", [("y", "output")]),
         ("i1", "integrator", [("u", "input"), ("y", "output")]),
         ("g", "gain", [("u", "input"), ("y", "output")]),
         ("f", "fragile", [("u", "input"), ("y", "output")])],
        [("src", "y", "i1", "u"), ("i1", "y", "g", "u"), ("g", "y", "f", "u", 0.5, 0.0)],
        start_time=0.0, stop_time=1.0, step=H,
    )


@pytest.mark.parametrize("fast", [False, True])
def test_master_runs_fmi3_system_like_fmi2(fmus, fmus3, tmp_path, fast):
    """The same system with FMI 2.0 and with FMI 3.0 components gives the same bytes, with
    step retries from saved FMU states (fragile: steps longer than h_max fail)."""
    ssp2 = _chain(fmus, tmp_path / "chain2.ssp")
    ssp3 = _chain(fmus3, tmp_path / "chain3.ssp")
    params = {"src.a": 3.0, "g.k": 2.0, "f.h_max": 0.75 * H}
    r2 = simulate(ssp2, algorithm="gauss-seidel", parameters=params, retry=1, fast=fast)
    r3 = simulate(ssp3, algorithm="gauss-seidel", parameters=params, retry=1, fast=fast)
    assert r2.completed and r3.completed and len(r3) == 65
    for name in ("i1.y", "g.y", "f.y"):
        np.testing.assert_array_equal(r3[name], r2[name])
    assert np.abs(r3["f.y"]).max() > 0
    # without the retry the first step of the fragile component fails, as with FMI 2.0
    stopped = simulate(ssp3, parameters=params, retry=0, fast=fast)
    assert stopped.status == "stopped" and len(stopped) == 1


def test_fmi3_state_serialisation_round_trip(fmus3, tmp_path):
    """A state serialised after 10 steps and restored into a fresh instance continues as the
    original does (fmi3SerializeFMUState / fmi3DeserializeFMUState)."""
    path = fmus3["integrator"]
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(str(path), unzipdir=str(tmp_path))

    def run(instance, steps, t0):
        for k in range(steps):
            instance.doStep(currentCommunicationPoint=t0 + k * H, communicationStepSize=H)
        return instance.getFloat64([vr["y"]])[0]

    a = FMU3Slave(guid=md.guid, unzipDirectory=unzip,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="a")
    a.instantiate()
    a.enterInitializationMode(startTime=0.0)
    a.setFloat64([vr["u"]], [2.0])
    a.exitInitializationMode()
    run(a, 10, 0.0)
    blob = a.serializeFMUState(a.getFMUState())
    b = FMU3Slave(guid=md.guid, unzipDirectory=unzip,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="b")
    b.instantiate()
    b.enterInitializationMode(startTime=0.0)
    b.exitInitializationMode()
    b.setFMUState(b.deserializeFMUState(blob))
    ya, yb = run(a, 5, 10 * H), run(b, 5, 10 * H)
    assert ya == yb == pytest.approx(2.0 * 15 * H, rel=1e-15)
    for inst in (a, b):
        inst.terminate()
        inst.freeInstance()


def test_fmi3_rejects_bad_input_with_a_log_line(fmus3, tmp_path):
    """Out-of-range and non-finite values, a wrong communication point and a violated status
    answer fmi3Error with a message naming the cause (as the FMI 2.0 FMUs do)."""
    from fmpy.fmi1 import FMICallException

    path = fmus3["guarded"]
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(str(path), unzipdir=str(tmp_path))
    log: list[tuple[int, str]] = []

    def fresh():
        fmu = FMU3Slave(guid=md.guid, unzipDirectory=unzip,
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName="g")
        fmu.instantiate(logMessage=lambda env, status, cat, msg: log.append((status, msg.decode())))
        return fmu

    cases = [
        (lambda f: f.setFloat64([vr["x_max"]], [-1.0]), "x_max = -1; expected a value in [0"),
        (lambda f: f.setFloat64([vr["u"]], [float("nan")]), "expected a finite number"),
        (lambda f: f.setFloat64([vr["y"]], [1.0]), "an output cannot be set"),
        (lambda f: f.setFloat64([vr["time"]], [1.0]), "time cannot be set"),
    ]
    for call, text in cases:
        fmu = fresh()
        try:
            with pytest.raises(FMICallException):
                call(fmu)
            assert log[-1][0] == 3 and text in log[-1][1]  # fmi3Error
        finally:
            fmu.freeInstance()
    fmu = fresh()
    try:
        fmu.enterInitializationMode(startTime=0.0)
        fmu.setFloat64([vr["u"], vr["x_max"]], [4.0, 0.3])
        fmu.exitInitializationMode()
        with pytest.raises(FMICallException):
            fmu.doStep(currentCommunicationPoint=0.5, communicationStepSize=H)
        assert "does not match the FMU time" in log[-1][1]
    finally:
        fmu.freeInstance()
    fmu = fresh()
    try:
        fmu.enterInitializationMode(startTime=0.0)
        fmu.setFloat64([vr["u"], vr["x_max"]], [4.0, 0.3])
        fmu.exitInitializationMode()
        t = 0.0
        with pytest.raises(FMICallException):
            for _ in range(64):  # x = 4 t passes x_max = 0.3 within 0.1 s
                fmu.doStep(currentCommunicationPoint=t, communicationStepSize=H)
                t += H
        assert "the state exceeds x_max" in log[-1][1]
        assert fmu.getFloat64([vr["time"]])[0] == pytest.approx(5 * H)
    finally:
        fmu.freeInstance()
