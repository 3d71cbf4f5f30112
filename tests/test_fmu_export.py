"""FMU export: every project FMU validates, simulates like its CasADi block, keeps its state and
its symbols to itself, and answers bad input with fmi2Error and a log line.

Each FMU is compiled once per test run (session-scoped fixtures).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.validation import validate_fmu

from ptczd_cosim.blocks.base import Block, Variable, vector_variables
from ptczd_cosim.blocks.reference import ReferenceParams, build_reference
from ptczd_cosim.blocks.sensor import SensorParams, build_sensor
from ptczd_cosim.errors import ExportError
from ptczd_cosim.fmu import export as export_module
from ptczd_cosim.fmu import export_fmu
from ptczd_cosim.fmu.build import (
    CATALOGUE,
    PROJECT_FMUS,
    FmuRecipe,
    build_all,
    ensure_fmu,
    fmu_guid,
    with_options,
)
from ptczd_cosim.fmu.codegen import ExportOptions, generate_sources
from ptczd_cosim.fmu.model_description import unit_exponents

#: FMU vs CasADi: the same operations in the same order (compiled without FMA contraction), so
#: the two differ at most by last-bit rounding of libm calls (~1e-16 each, a few thousand of
#: them per step at most); 1e-12 relative leaves that margin and still catches a wrong formula.
RTOL_FMU = 1e-12
#: The pneumatic plant: a chamber's acceleration is a difference of terms about 30 times larger
#: ((p_v_dot - p_dot) / T_p) and its tip outputs include columns that are round-off (J entries
#: that are zero by symmetry, ~1e-20), so last-bit differences reach ~3e-12 of a column's scale
#: (seen); 1e-10 keeps a 30-fold margin and still catches a wrong formula (>= 1e-3).
RTOL_FMU_BY_NAME = {"pcr_plant": 1e-10}
#: central differences with step 1e-6: truncation ~1e-12 |y'''|, rounding ~1e-16 |y| / 1e-6.
RTOL_FD = 1e-6
N_STEPS = 200

FMI2_ERROR = 3


def toy_block() -> Block:
    """A small block with state, feedthrough, a time dependence and a status check."""
    t, h = ca.SX.sym("t"), ca.SX.sym("h")
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 2), ca.SX.sym("p", 3)
    y = ca.vertcat(x[0] + p[0] * u[0] ** 2, ca.sin(x[1]) + t, x[0] * x[1] * u[1])
    x_next = ca.vertcat(x[0] + h * (-p[1] * x[0] + u[1]), x[1] + h * ca.cos(x[0]))
    code = ca.if_else(ca.fabs(u[0]) > 10, 1, 0)
    return Block(
        "toy",
        "toy block for the FMU tests",
        inputs=vector_variables("u", 2, "m", "input"),
        outputs=vector_variables("y", 3, "m", "output"),
        parameters=(
            Variable("k", "1/m", "feedthrough gain", 2.0, min=0.0, max=5.0),
            Variable("a", "1/s", "decay rate", 1.0),
            Variable("x2_0", "1", "initial value of x2 (only sets the initial state)", 0.5),
        ),
        state_names=("x1", "x2"),
        init=ca.Function("init", [p], [ca.vertcat(p[0], p[2])]),
        output=ca.Function("output", [t, x, u, p], [y]),
        update=ca.Function("update", [t, h, x, u, p], [x_next]),
        status=ca.Function("status", [t, x, u, p], [code]),
        status_messages=("|u[1]| > 10 m",),
        default_step=0.01,
        default_stop=1.0,
    )


# ---------------------------------------------------------------------------------- fixtures

ALL = ["toy", *PROJECT_FMUS]


@pytest.fixture(scope="session")
def built(fmu_dir) -> dict[str, tuple[Block, Path]]:
    """Every FMU of the catalogue plus the toy block, compiled once."""
    out = {}
    toy = toy_block()
    out["toy"] = (toy, export_fmu(toy, fmu_dir / "toy.fmu"))
    for res in build_all(PROJECT_FMUS, fmu_dir=fmu_dir):
        out[res.name] = (CATALOGUE[res.name].block(), res.path)
    return out


@pytest.fixture(scope="session")
def unzipped(built, tmp_path_factory) -> dict[str, Path]:
    return {name: Path(extract(str(path), unzipdir=str(tmp_path_factory.mktemp(name))))
            for name, (_, path) in built.items()}


class Logs:
    """Collects the messages the FMU sends to the logger callback."""

    def __init__(self) -> None:
        self.lines: list[tuple[int, str, str]] = []

        def logger(env, name, status, category, message):
            self.lines.append((status, category.decode(), message.decode()))

        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(_libc().calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(_libc().free)


def _libc():
    import ctypes
    import ctypes.util

    lib = ctypes.CDLL(ctypes.util.find_library("c"))
    lib.calloc.restype = ctypes.c_void_p
    lib.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
    lib.free.argtypes = [ctypes.c_void_p]
    return lib


@contextmanager
def instance(unzipdir: Path, logs: Logs | None = None, start: dict | None = None,
             name: str = "inst", initialize: bool = True) -> Iterator[tuple[FMU2Slave, dict]]:
    """An instantiated (and by default initialised) FMU with a name -> value reference map."""
    md = read_model_description(str(unzipdir))
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipdir),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    fmu.instantiate(callbacks=logs.callbacks if logs else None)
    try:
        if initialize:
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            for key, value in (start or {}).items():
                fmu.setReal([vrs[key]], [value])
            fmu.exitInitializationMode()
        yield fmu, vrs
    finally:
        fmu.freeInstance()


def drive_inputs(block: Block, n: int, h: float) -> np.ndarray:
    """Inputs for a test run: start values plus small smooth excursions (n + 1 rows), 1e-3 of
    the start value where that exceeds 1 (pressures of 5e4 Pa), else 1e-3 in the input's unit:
    an excursion at the round-off level of its start value would compare rounding noise that
    the pressure loops' high-frequency gain amplifies, not the model."""
    t = h * np.arange(n + 1)[:, None]
    k = np.arange(len(block.inputs))[None, :]
    start = block.default_inputs()
    amplitude = 1e-3 * np.maximum(1.0, np.abs(start))
    return start[None, :] + amplitude[None, :] * np.sin((1.0 + 0.37 * k) * 2 * np.pi * t)


def controller_inputs(n: int, h: float) -> np.ndarray:
    """Controller inputs recorded from a closed loop (reference -> controller <-> CDR plant)
    stepped in Python from the CasADi functions."""
    plant = CATALOGUE["cdr_plant"].block()
    ctrl = CATALOGUE["ptczd_controller"].block()
    pp, pc = plant.default_parameters(), ctrl.default_parameters()
    xp = np.asarray(plant.init(pp), dtype=float).ravel()
    up = plant.default_inputs()
    r0 = np.asarray(plant.output(0.0, xp, up, pp), dtype=float).ravel()[:3]
    ref = build_reference(ReferenceParams(center=tuple(r0), t_start=0.0,
                                          lissajous_amplitude=(0.005, 0.005, 0.0)))
    pr = ref.default_parameters()
    xc = np.asarray(ctrl.init(pc), dtype=float).ravel()
    rows = []
    for k in range(n + 1):
        t = k * h
        yr = np.asarray(ref.output(t, [], [], pr), dtype=float).ravel()
        yp = dict(zip(plant.output_names,
                      np.asarray(plant.output(t, xp, up, pp), dtype=float).ravel(), strict=True))
        sig = {**dict(zip(ref.output_names, yr, strict=True)), **yp}
        # by port name; the measured actuator positions phi_a come from the plant's phi, and
        # an input no block here provides keeps its start value
        uc = np.array([sig.get(v.name, sig.get(v.name.replace("phi_a[", "phi["), v.start))
                       for v in ctrl.inputs])
        rows.append(uc)
        yc = dict(zip(ctrl.output_names,
                      np.asarray(ctrl.output(t, xc, uc, pc), dtype=float).ravel(), strict=True))
        up_next = np.array([yc[name.replace("phi_cmd", "phi")] for name in plant.input_names])
        xc = np.asarray(ctrl.update(t, h, xc, uc, pc), dtype=float).ravel()
        xp = np.asarray(plant.update(t, h, xp, up, pp), dtype=float).ravel()
        up = up_next
    return np.array(rows)


def casadi_like_fmpy(block: Block, u_rows: np.ndarray, h: float, p: np.ndarray) -> np.ndarray:
    """What fmpy's CS loop records, computed by stepping the CasADi functions directly:
    inputs applied at t_k, doStep, then the outputs sampled at t_{k+1} with u_k still held."""
    x = np.asarray(block.init(p), dtype=float).ravel()
    ys = [np.asarray(block.output(0.0, x, u_rows[0], p), dtype=float).ravel()]
    for k in range(len(u_rows) - 1):
        x = np.asarray(block.update(k * h, h, x, u_rows[k], p), dtype=float).ravel()
        ys.append(np.asarray(block.output((k + 1) * h, x, u_rows[k], p), dtype=float).ravel())
    return np.array(ys)


def assert_close_rel(got: np.ndarray, ref: np.ndarray, rtol: float) -> None:
    """Relative to each signal's own scale (a signal that crosses zero has no relative error
    at the crossing)."""
    scale = np.maximum(np.max(np.abs(ref), axis=0), np.finfo(float).tiny)
    bound = np.broadcast_to(rtol * scale + np.finfo(float).tiny, ref.shape)
    np.testing.assert_array_less(np.abs(got - ref), bound)


START = {"sensor": {"sigma_r": 1e-3, "sigma_r_dot": 1e-2, "sigma_r_ddot": 1e-1,
                    "noise_depth": 0.5, "noise_omega": 3.0, "seed": 777.0},
         "reference": {"path": 1.0, "t_start": 0.05, "circle_tilt": 0.3}}


def run_inputs(name: str, block: Block, h: float, n: int) -> np.ndarray:
    return controller_inputs(n, h) if name == "ptczd_controller" else drive_inputs(block, n, h)


# ---------------------------------------------------------------------------------- tests


@pytest.mark.parametrize("name", ALL)
def test_validate_fmu_clean(built, name):
    assert validate_fmu(str(built[name][1])) == []


@pytest.mark.parametrize("name", ALL)
def test_simulate_matches_casadi(built, name):
    block, path = built[name]
    h, n = block.default_step, N_STEPS
    t = h * np.arange(n + 1)
    u = run_inputs(name, block, h, n)
    start = START.get(name, {})
    signals = None
    if block.inputs:
        signals = np.zeros(n + 1, dtype=[("time", float)] + [(v, float) for v in block.input_names])
        signals["time"] = t
        for j, v in enumerate(block.input_names):
            signals[v] = u[:, j]
    res = simulate_fmu(str(path), stop_time=n * h, output_interval=h, input=signals,
                       start_values=start)
    p = block.parameter_vector(start)
    ref = casadi_like_fmpy(block, u if block.inputs else np.zeros((n + 1, 0)), h, p)
    got = np.column_stack([res[v] for v in block.output_names])
    np.testing.assert_array_equal(res["time"], t)
    assert np.all(np.isfinite(got))
    assert np.ptp(got, axis=0).max() > 0, "the run must move"
    assert_close_rel(got, ref, RTOL_FMU_BY_NAME.get(name, RTOL_FMU))


@pytest.mark.parametrize("name", ALL)
def test_binary_exports_only_fmi2_and_links_only_libc(built, name, tmp_path):
    block, path = built[name]
    with zipfile.ZipFile(path) as zf:
        so = tmp_path / f"{name}.so"
        so.write_bytes(zf.read(f"binaries/linux64/{block.name}.so"))
        names = set(zf.namelist())
    assert {"sources/model.c", "sources/fmi2_wrapper.c", "sources/fmu_config.h",
            "sources/model.h", "sources/fmi2Functions.h"} <= names
    out = subprocess.run(["nm", "-D", "--defined-only", str(so)], check=True,
                         capture_output=True, text=True).stdout
    symbols = [line.split()[-1] for line in out.splitlines() if line.strip()]
    assert "fmi2DoStep" in symbols and "fmi2GetDirectionalDerivative" in symbols
    assert [s for s in symbols if not s.startswith("fmi2")] == []
    ldd = subprocess.run(["ldd", str(so)], check=True, capture_output=True, text=True).stdout
    libs = {line.split()[0] for line in ldd.splitlines() if line.strip()}
    system = re.compile(
        r"^(linux-vdso\.so\.1|libc\.so\.6|libm\.so\.6|/lib64/ld-linux-x86-64\.so\.2)$"
    )
    assert libs and all(system.match(lib) for lib in libs), libs


def test_model_structure_from_sparsity(built):
    """Outputs list exactly the inputs they depend on (toy: y1 <- u1, y2 <- none, y3 <- u2)."""
    md = read_model_description(str(built["toy"][1]))
    deps = {u.variable.name: sorted(d.name for d in u.dependencies)
            for u in md.outputs}
    assert deps == {"y[1]": ["u[1]"], "y[2]": [], "y[3]": ["u[2]"]}
    init = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.initialUnknowns}
    # y1 = x1 + k u1^2 with x1(0) = k; y2 = sin(x2) + t with x2(0) = x2_0; y3 = x1 x2 u2
    assert init == {"y[1]": ["k", "u[1]"], "y[2]": ["x2_0"], "y[3]": ["k", "u[2]", "x2_0"]}
    variability = {v.name: v.variability for v in md.modelVariables if v.causality == "parameter"}
    assert variability == {"k": "tunable", "a": "tunable", "x2_0": "fixed"}
    units = {u.name for u in md.unitDefinitions}
    assert units == {"m", "1", "1/m", "1/s"}
    assert md.defaultExperiment.stepSize == "0.01" or float(md.defaultExperiment.stepSize) == 0.01


def test_every_fmu_carries_a_complete_default_experiment(built, tmp_path):
    """start, stop, tolerance and step size in the ``DefaultExperiment`` of every built FMU, in
    both FMI versions, read by fmpy (an independent parser), equal to the block's values."""
    for name, (block, path) in built.items():
        paths = [path, export_fmu(block, tmp_path / f"{name}3.fmu", fmi_version="3.0")] \
            if name == "toy" else [path]
        for fmu in paths:
            de = read_model_description(str(fmu)).defaultExperiment
            got = [de.startTime, de.stopTime, de.tolerance, de.stepSize]
            assert None not in got, (name, fmu, got)
            assert [float(v) for v in got] == [0.0, block.default_stop,
                                              block.default_tolerance, block.default_step]


@pytest.mark.parametrize(("unit", "exponents"), [
    ("m/s2", {"m": 1, "s": -2}), ("N.m", {"kg": 1, "m": 2, "s": -2}),
    ("rad/s", {"rad": 1, "s": -1}),
    ("1", {}), ("1/m", {"m": -1}), ("m2/s", {"m": 2, "s": -1}), ("Hz", {"s": -1}),
])
def test_unit_exponents(unit, exponents):
    assert unit_exponents(unit) == exponents


@pytest.mark.parametrize("unit", ["furlong", "m/s/s", "m^2"])
def test_unknown_unit_is_an_export_error(unit):
    with pytest.raises(ExportError, match="unit"):
        unit_exponents(unit)


def _run(fmu, vrs, block: Block, u_rows: np.ndarray, h_seq: np.ndarray, k0: int = 0):
    """Step an FMU instance from step ``k0`` on the grid ``t_k = sum(h_seq[:k])`` relative to
    ``k0`` (uniform steps: ``t_k = k h``), returning the outputs after each step."""
    in_vr = [vrs[v] for v in block.input_names]
    out_vr = [vrs[v] for v in block.output_names]
    uniform = np.all(h_seq == h_seq[0])
    ys = []
    for k, h in enumerate(h_seq):
        t = (k0 + k) * h if uniform else float(np.sum(h_seq[:k]))
        if in_vr:
            fmu.setReal(in_vr, list(u_rows[k]))
        fmu.doStep(t, h)
        ys.append(fmu.getReal(out_vr))
    return np.array(ys)


@pytest.mark.parametrize("name", ["toy", "sensor", "cdr_plant", "ptczd_controller"])
def test_state_get_set_serialize_bit_exact(built, unzipped, name):
    block, _ = built[name]
    n, k_save = 60, 25
    h = np.full(n, block.default_step)
    u = run_inputs(name, block, block.default_step, n)
    start = START.get(name, {})
    with instance(unzipped[name], start=start) as (a, vrs), \
            instance(unzipped[name], start=start, name="other") as (b, _):
        head = _run(a, vrs, block, u, h[:k_save])
        state = a.getFMUstate()
        blob = a.serializeFMUstate(state)
        tail = _run(a, vrs, block, u[k_save:], h[k_save:], k0=k_save)
        # roll back in place
        a.setFMUstate(state)
        again = _run(a, vrs, block, u[k_save:], h[k_save:], k0=k_save)
        a.freeFMUstate(state)
        # restore the serialised bytes into another instance
        restored = b.deSerializeFMUstate(blob)
        b.setFMUstate(restored)
        moved = _run(b, vrs, block, u[k_save:], h[k_save:], k0=k_save)
        b.freeFMUstate(restored)
    assert head.shape[0] == k_save
    np.testing.assert_array_equal(again, tail)
    np.testing.assert_array_equal(moved, tail)


def test_deserialize_rejects_foreign_bytes(unzipped):
    logs = Logs()
    with instance(unzipped["sensor"], start=START["sensor"]) as (a, _):
        blob = a.serializeFMUstate(a.getFMUstate())
    with instance(unzipped["toy"], logs) as (b, _), pytest.raises(FMICallException) as err:
        b.deSerializeFMUstate(blob)
    assert err.value.status == FMI2_ERROR
    assert any("not a state of this FMU" in m or "size does not match" in m
               for _, _, m in logs.lines)


def test_two_instances_do_not_interfere(built, unzipped):
    """Interleaved stepping of two instances with different parameters equals solo runs."""
    block, _ = built["sensor"]
    n, h = 80, block.default_step
    u = drive_inputs(block, n, h)
    hs = np.full(n, h)
    starts = [{**START["sensor"], "seed": 11.0}, {**START["sensor"], "seed": 99.0,
                                                   "differentiator": 1.0}]
    solo = []
    for s in starts:
        with instance(unzipped["sensor"], start=s) as (f, vrs):
            solo.append(_run(f, vrs, block, u, hs))
    with instance(unzipped["sensor"], start=starts[0], name="a") as (a, vrs), \
            instance(unzipped["sensor"], start=starts[1], name="b") as (b, _):
        ya, yb = [], []
        for k in range(n):
            ya.append(_run(a, vrs, block, u[k:k + 1], hs[k:k + 1], k0=k)[0])
            yb.append(_run(b, vrs, block, u[k:k + 1], hs[k:k + 1], k0=k)[0])
    np.testing.assert_array_equal(np.array(ya), solo[0])
    np.testing.assert_array_equal(np.array(yb), solo[1])
    assert not np.array_equal(solo[0], solo[1])


def test_variable_step_matches_casadi(built, unzipped):
    block, _ = built["sensor"]
    start = {**START["sensor"], "differentiator": 1.0, "omega_f": 30.0}
    rng = np.random.default_rng(3)
    hs = rng.uniform(2e-4, 5e-3, size=50)
    ts = np.concatenate([[0.0], np.cumsum(hs)])
    u = drive_inputs(block, len(hs), 1e-3)
    with instance(unzipped["sensor"], start=start) as (f, vrs):
        got = _run(f, vrs, block, u, hs)
    p = block.parameter_vector(start)
    x = np.asarray(block.init(p), dtype=float).ravel()
    ref = []
    for k, h in enumerate(hs):
        x = np.asarray(block.update(ts[k], h, x, u[k], p), dtype=float).ravel()
        ref.append(np.asarray(block.output(ts[k + 1], x, u[k], p), dtype=float).ravel())
    assert_close_rel(got, np.array(ref), RTOL_FMU)


def test_reset_gives_a_fresh_run(built, unzipped):
    block, _ = built["toy"]
    n, h = 30, 0.01
    u = drive_inputs(block, n, h)
    hs = np.full(n, h)
    with instance(unzipped["toy"]) as (f, vrs):
        first = _run(f, vrs, block, u, hs)
        f.reset()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        second = _run(f, vrs, block, u, hs)
    np.testing.assert_array_equal(first, second)


def test_tunable_parameter_acts_at_once_and_fixed_one_is_refused(built, unzipped):
    block, _ = built["toy"]
    logs = Logs()
    with instance(unzipped["toy"], logs) as (f, vrs):
        f.setReal([vrs["u[1]"]], [0.5])
        f.doStep(0.0, 0.01)
        f.setReal([vrs["k"]], [3.0])
        y1 = f.getReal([vrs["y[1]"]])[0]
        x = block.update(0.0, 0.01, block.init([2.0, 1.0, 0.5]), [0.5, 0.0], [2.0, 1.0, 0.5])
        expected = float(block.output(0.01, x, [0.5, 0.0], [3.0, 1.0, 0.5])[0])
        assert y1 == pytest.approx(expected, rel=RTOL_FMU)
        with pytest.raises(FMICallException):
            f.setReal([vrs["x2_0"]], [0.7])
    assert "fixed parameter" in logs.lines[-1][2] and "x2_0" in logs.lines[-1][2]


@pytest.mark.parametrize("name", ["toy", "sensor", "ptczd_controller"])
def test_directional_derivative(built, unzipped, name):
    """fmi2GetDirectionalDerivative equals CasADi's Jacobian and central differences."""
    block, _ = built[name]
    n = 20
    u = run_inputs(name, block, block.default_step, n)
    start = START.get(name, {})
    with instance(unzipped[name], start=start) as (f, vrs):
        _run(f, vrs, block, u, np.full(n, block.default_step))
        in_vr = [vrs[v] for v in block.input_names]
        out_vr = [vrs[v] for v in block.output_names]
        u0 = np.array(f.getReal(in_vr))
        jac = np.column_stack([
            f.getDirectionalDerivative(out_vr, in_vr, list(np.eye(len(in_vr))[j]))
            for j in range(len(in_vr))
        ])
        fd = np.empty_like(jac)
        for j in range(len(in_vr)):
            d = 1e-6 * max(1.0, abs(u0[j]))
            hi, lo = u0.copy(), u0.copy()
            hi[j] += d
            lo[j] -= d
            f.setReal(in_vr, list(hi))
            y_hi = np.array(f.getReal(out_vr))
            f.setReal(in_vr, list(lo))
            y_lo = np.array(f.getReal(out_vr))
            fd[:, j] = (y_hi - y_lo) / (2 * d)
        f.setReal(in_vr, list(u0))
        state = f.getFMUstate()
        f.freeFMUstate(state)
    feed = block.feedthrough()
    assert np.all(jac[~feed] == 0), "no derivative where the sparsity says none"
    assert np.any(jac != 0)
    np.testing.assert_allclose(jac, fd, rtol=RTOL_FD, atol=RTOL_FD * max(1.0, np.abs(jac).max()))


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_input_is_an_error_with_a_log_line(unzipped, value):
    logs = Logs()
    with instance(unzipped["toy"], logs) as (f, vrs):
        with pytest.raises(FMICallException) as err:
            f.setReal([vrs["u[2]"]], [value])
        assert err.value.status == FMI2_ERROR
        with pytest.raises(FMICallException):
            f.doStep(0.0, 0.01)  # the instance is in the error state now
    errors = [m for s, c, m in logs.lines if s == FMI2_ERROR and c == "logStatusError"]
    assert errors and "u[2]" in errors[0] and "finite" in errors[0]


def test_parameter_out_of_range_and_status_are_errors(unzipped):
    logs = Logs()
    with instance(unzipped["toy"], logs) as (f, vrs):
        with pytest.raises(FMICallException):
            f.setReal([vrs["k"]], [7.5])
    assert "k = 7.5" in logs.lines[-1][2] and "[0, 5]" in logs.lines[-1][2]

    logs = Logs()
    with instance(unzipped["toy"], logs) as (f, vrs):
        f.setReal([vrs["u[1]"]], [11.0])  # admissible as a number, refused by status()
        with pytest.raises(FMICallException):
            f.doStep(0.0, 0.01)
        # outputs keep their last finite values; they are never NaN
        assert np.all(np.isfinite(f.getReal([vrs["y[1]"], vrs["y[2]"]])))
    assert "|u[1]| > 10 m" in logs.lines[-1][2]

    logs = Logs()
    with instance(unzipped["reference"], logs, start={"path": 1.5}) as (f, vrs), \
            pytest.raises(FMICallException):
        f.getReal([vrs["r_d[1]"]])
    assert "path must be 0" in logs.lines[-1][2]


def test_wrong_time_and_step_are_errors(unzipped):
    logs = Logs()
    with instance(unzipped["toy"], logs) as (f, _):
        with pytest.raises(FMICallException):
            f.doStep(0.5, 0.01)
    assert "does not match the FMU time" in logs.lines[-1][2]
    logs = Logs()
    with instance(unzipped["toy"], logs) as (f, _), pytest.raises(FMICallException):
        f.doStep(0.0, -0.01)
    assert "communicationStepSize" in logs.lines[-1][2]


def test_debug_logging_traces_calls(unzipped):
    logs = Logs()
    with instance(unzipped["toy"], logs) as (f, _):
        f.setDebugLogging(True, ["logCalls"])
        f.doStep(0.0, 0.01)
        with pytest.raises(FMICallException):
            f.setDebugLogging(True, ["noSuchCategory"])
    assert any(c == "logCalls" and m.startswith("fmi2DoStep: t = 0") for _, c, m in logs.lines)
    assert any("noSuchCategory" in m for s, _, m in logs.lines if s == FMI2_ERROR)


def test_guid_mismatch_refuses_to_instantiate(unzipped):
    md = read_model_description(str(unzipped["toy"]))
    fmu = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}",
                    unzipDirectory=str(unzipped["toy"]),
                    modelIdentifier=md.coSimulation.modelIdentifier)
    with pytest.raises(Exception, match="Failed to instantiate"):
        fmu.instantiate(callbacks=Logs().callbacks)
    fmu.freeLibrary()


def test_sources_rebuild_the_binary(built, unzipped, tmp_path):
    """The archive's sources/ alone rebuild a binary that simulates bit for bit alike."""
    block, path = built["sensor"]
    rebuilt = tmp_path / "rebuilt"
    shutil.copytree(unzipped["sensor"], rebuilt)
    so = rebuilt / "binaries" / "linux64" / "sensor.so"
    so.unlink()
    src = rebuilt / "sources"
    subprocess.run(["gcc", "-shared", "-fPIC", "-O2", "-ffp-contract=off", "-fvisibility=hidden",
                    "-I", str(src), str(src / "model.c"), str(src / "fmi2_wrapper.c"),
                    "-o", str(so), "-lm"], check=True, capture_output=True)
    n = 40
    u = drive_inputs(block, n, block.default_step)
    hs = np.full(n, block.default_step)
    outs = []
    for folder in (unzipped["sensor"], rebuilt):
        with instance(folder, start=START["sensor"]) as (f, vrs):
            outs.append(_run(f, vrs, block, u, hs))
    np.testing.assert_array_equal(outs[0], outs[1])


# ---------------------------------------------------------------------------------- cache


def test_cache_skips_unchanged_and_rebuilds_changed(tmp_path):
    recipes = {"sensor": FmuRecipe("ptczd_cosim.blocks.sensor", "build_sensor")}
    first = ensure_fmu("sensor", tmp_path, catalogue=recipes)
    guid = fmu_guid(first.path)
    mtime = first.path.stat().st_mtime_ns
    second = ensure_fmu("sensor", tmp_path, catalogue=recipes)
    assert first.built and not second.built and second.path.stat().st_mtime_ns == mtime
    assert second.source_hash == first.source_hash
    # a different start value changes the sources -> rebuilt, with a new GUID
    changed = {"sensor": FmuRecipe("ptczd_cosim.blocks.sensor", "build_sensor",
                                   {"params": SensorParams(seed=4242)})}
    third = ensure_fmu("sensor", tmp_path, catalogue=changed)
    assert third.built and third.source_hash != first.source_hash
    assert fmu_guid(third.path) != guid
    # other compiler options -> rebuilt; back to the first recipe -> rebuilt, then cached
    opt = {"sensor": FmuRecipe("ptczd_cosim.blocks.sensor", "build_sensor",
                               options=ExportOptions(optimisation="-O1"))}
    assert ensure_fmu("sensor", tmp_path, catalogue=opt).built
    assert ensure_fmu("sensor", tmp_path, catalogue=recipes).built
    assert not ensure_fmu("sensor", tmp_path, catalogue=recipes).built
    assert fmu_guid(first.path) == guid
    # an FMU damaged behind the manifest's back, or a lost manifest -> rebuilt
    first.path.write_bytes(b"not a zip")
    assert ensure_fmu("sensor", tmp_path, catalogue=recipes).built
    (tmp_path / "manifest.json").unlink()
    assert ensure_fmu("sensor", tmp_path, catalogue=recipes).built
    assert ensure_fmu("sensor", tmp_path, catalogue=recipes, force=True).built
    assert not ensure_fmu("sensor", tmp_path, catalogue=recipes).built


def test_source_hash_sees_what_only_reaches_model_description():
    """A description or a default step changes no C line but changes the FMU: new hash."""
    import dataclasses

    base = toy_block()
    h0 = generate_sources(base).source_hash
    assert generate_sources(toy_block()).source_hash == h0  # deterministic
    renamed = dataclasses.replace(base, description="another description")
    longer = dataclasses.replace(base, default_stop=2.0)
    hashes = {h0, generate_sources(renamed).source_hash, generate_sources(longer).source_hash}
    assert len(hashes) == 3


def test_same_sources_give_the_same_bytes(tmp_path):
    block = build_reference()
    a = export_fmu(block, tmp_path / "a" / "reference.fmu").read_bytes()
    b = export_fmu(block, tmp_path / "b" / "reference.fmu").read_bytes()
    assert a == b


@pytest.mark.parametrize("stage", ["compile", "rename"])
def test_failed_build_leaves_no_partial_fmu(tmp_path, monkeypatch, stage):
    block = build_sensor()
    good = export_fmu(block, tmp_path / "sensor.fmu")
    before = good.read_bytes()

    def broken(*args, **kwargs):
        raise ExportError(f"{stage} exploded")

    if stage == "compile":
        monkeypatch.setattr(export_module, "compile_binary", broken)
    else:  # the archive is complete but the process dies before the rename
        monkeypatch.setattr(export_module.os, "replace", broken)
    with pytest.raises(ExportError, match="exploded"):
        export_fmu(build_sensor(SensorParams(seed=5)), tmp_path / "sensor.fmu")
    with pytest.raises(ExportError, match="exploded"):
        export_fmu(block, tmp_path / "new.fmu")
    assert good.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sensor.fmu"]


def test_unknown_catalogue_name(tmp_path):
    with pytest.raises(ValueError, match="no FMU named 'nope'"):
        ensure_fmu("nope", tmp_path)


def test_build_all_keeps_going_past_a_missing_builder(tmp_path):
    recipes = {"missing": FmuRecipe("ptczd_cosim.no_such_module", "build"),
               "reference": FmuRecipe("ptczd_cosim.blocks.reference", "build_reference")}
    with pytest.raises(ExportError, match="not available"):
        build_all(fmu_dir=tmp_path, catalogue=recipes)
    res = build_all(fmu_dir=tmp_path, catalogue=recipes, keep_going=True)
    assert [r.name for r in res] == ["missing", "reference"]
    assert "not available" in res[0].error and not res[0].built
    assert res[1].built and res[1].error == "" and validate_fmu(str(res[1].path)) == []


def test_cli_build_lists_and_builds(tmp_path, capsys):
    from ptczd_cosim.cli import main

    assert main(["build", "--list"]) == 0
    assert "reference" in capsys.readouterr().out
    cache = ["--cache-dir", str(tmp_path / "cache")]
    assert main(["build", "reference", "--fmu-dir", str(tmp_path), *cache]) == 0
    assert main(["build", "reference", "--fmu-dir", str(tmp_path), *cache]) == 0
    out = capsys.readouterr().out.splitlines()
    # FMI 2.0 and FMI 3.0 (fmus/fmi3/) by default (in the order they finish), then both up
    # to date in the folder
    assert [line.split()[0] for line in out] == ["built", "built", "unchanged", "unchanged"]
    assert sorted("fmi3/reference.fmu" in line for line in out[:2]) == [False, True]
    # another folder takes both from the build cache; --no-cache compiles them again
    assert main(["build", "reference", "--fmu-dir", str(tmp_path / "b"), *cache]) == 0
    assert main(["build", "reference", "--fmu-dir", str(tmp_path / "c"), "--no-cache"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in out] == ["cached", "cached", "built", "built"]
    assert main(["build", "reference", "--no-cache", *cache]) == 2
    assert main(["build", "nope", "--fmu-dir", str(tmp_path)]) == 2
    assert main(["build", "reference", "--option", "reference=3"]) == 2


def test_build_option_changes_controller_dimensions(tmp_path):
    """Other controller dimensions come from a build option (m = 2, n = 4)."""
    cat = with_options(CATALOGUE, ["ptczd_controller.m=2", "ptczd_controller.n=4"])
    res = ensure_fmu("ptczd_controller", tmp_path, catalogue=cat)
    md = read_model_description(str(res.path))
    names = {v.name for v in md.modelVariables}
    assert "J_A[2,4]" in names and "J_A[3,1]" not in names and "J_A[2,5]" not in names
    assert validate_fmu(str(res.path)) == []
    with pytest.raises(ValueError, match="NAME.KEY=VALUE"):
        with_options(CATALOGUE, ["ptczd_controller=4"])
