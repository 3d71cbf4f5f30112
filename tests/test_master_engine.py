"""The master against closed forms, with FMUs exported from small blocks (tests/support/blocks.py).

Closed forms used (h the step, t_k = k h, the ramp source r(t) = a t):

* forward-Euler integrator fed by the ramp: Jacobi uses r(t_k) over step k (the source's value at
  the start), Gauss-Seidel with the source first uses r(t_{k+1}) (its new value), so
  ``x_N = a h^2 N(N-1)/2`` (Jacobi) and ``a h^2 N(N+1)/2`` (Gauss-Seidel);
* a second integrator behind the first: every Jacobi stage adds one step of delay,
  ``x_N = a h^3 N(N-1)(N-2)/6`` (Jacobi) against ``a h^3 N(N+1)(N+2)/6`` (Gauss-Seidel);
* a feedthrough gain ``y = k u`` is consistent at every communication point in both schemes;
* a 10 Hz sample-and-hold in a 1 kHz loop holds ``r(t_{100 floor(k/100)})``;
* the algebraic loop ``s = r + k c s`` is solved by fixed-point iteration as ``r / (1 - k c)``.

The master object (:class:`~ptczd_cosim.master.Master`) against second paths to the same numbers:
a run driven step by step (``step``/``advance_to``) against one ``run``, a run after
``fmi2Reset`` against :func:`simulate` on fresh instances; equality is exact (the bytes of the
recorded data), since both paths perform the same FMI calls and floating-point operations.
"""

from __future__ import annotations

import tempfile

import numpy as np
import pytest
from support.blocks import make_ssp

from ptczd_cosim.errors import AlgebraicLoopError, SimulationError
from ptczd_cosim.master import Master, simulate

#: Relative error allowed against the closed forms: a few roundings per step accumulated over
#: at most 1000 steps of sums of order one.
REL_TOL = 1e-12
#: Absolute error allowed for values of order one computed through the FMU time t = t_prev + h
#: (it may differ from k h by a few ulps).
ABS_TOL = 1e-12

H = 1 / 64  # a power of two: t_k = k h is exact
N = 64


@pytest.fixture(scope="module")
def chain(fmus, tmp_path_factory):
    path = tmp_path_factory.mktemp("chain") / "chain.ssp"
    return make_ssp(
        path,
        fmus,
        [
            ("src", "ramp", [("y", "output")]),
            ("i1", "integrator", [("u", "input"), ("y", "output")]),
            ("g", "gain", [("u", "input"), ("y", "output")]),
            ("i2", "integrator", [("u", "input"), ("y", "output")]),
        ],
        [("src", "y", "i1", "u"), ("i1", "y", "g", "u"), ("g", "y", "i2", "u", 0.5, 0.0)],
        start_time=0.0,
        stop_time=1.0,
        step=H,
    )


@pytest.mark.parametrize("fast", [False, True])
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_integrator_chain_closed_form(chain, algorithm, fast):
    r = simulate(chain, algorithm=algorithm, parameters={"src.a": 3.0, "g.k": 2.0}, fast=fast)
    assert r.completed and len(r) == N + 1
    k = np.arange(N + 1)
    a = 3.0
    # i2 integrates 0.5 * g.y = 0.5 * 2 * i1.y = i1.y; under Jacobi the gain's output is read
    # before its input changes, so i2 sees i1.y one step late: the sum of C(m - 1, 2) for m < k
    if algorithm == "jacobi":
        x1 = a * H**2 * k * (k - 1) / 2
        x2 = a * H**3 * (k - 1) * (k - 2) * (k - 3) / 6
    else:
        x1 = a * H**2 * k * (k + 1) / 2
        x2 = a * H**3 * k * (k + 1) * (k + 2) / 6
    np.testing.assert_allclose(r["i1.y"], np.maximum(x1, 0), rtol=REL_TOL, atol=ABS_TOL)
    np.testing.assert_allclose(r["i2.y"], np.maximum(x2, 0), rtol=REL_TOL, atol=ABS_TOL)


def test_jacobi_and_gauss_seidel_differ_as_predicted(chain):
    """Gauss-Seidel is Jacobi advanced by one step per stage: the first integrator's difference is
    exactly h * r(t_N) (one more right-endpoint sample), and GS's x at t_k equals Jacobi's at
    t_{k+1} shifted by the missing first sample (zero for the ramp); Jacobi passes the gain's
    (direct-feedthrough) output one more step late, so the second integrator is three steps
    behind."""
    rj = simulate(chain, algorithm="jacobi")
    rg = simulate(chain, algorithm="gauss-seidel")
    t = rj.time
    np.testing.assert_allclose(rg["i1.y"] - rj["i1.y"], H * t, rtol=REL_TOL, atol=ABS_TOL)
    np.testing.assert_allclose(rg["i1.y"][:-1], rj["i1.y"][1:], rtol=REL_TOL, atol=ABS_TOL)
    np.testing.assert_allclose(rg["i2.y"][:-3], rj["i2.y"][3:], rtol=REL_TOL, atol=ABS_TOL)
    assert rj.metadata["order"] == ["src", "i1", "g", "i2"]


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_feedthrough_gain_consistent_at_every_point(chain, algorithm):
    """Gauss-Seidel makes the feedthrough gain consistent at every point; Jacobi reads its output
    right after the step, before its input changes (consistent at t_0 only), as fmpy and
    libcosim do."""
    r = simulate(
        chain, algorithm=algorithm, parameters={"g.k": 3.0}, record=["i1.y", "g.u", "g.y", "i2.u"]
    )
    # one multiplication in the FMU, the same rounding as here: exact equality
    np.testing.assert_array_equal(r["g.u"], r["i1.y"])
    if algorithm == "jacobi":
        np.testing.assert_array_equal(r["g.y"][1:], 3.0 * r["i1.y"][:-1])
        assert r["g.y"][0] == 3.0 * r["i1.y"][0]
    else:
        np.testing.assert_array_equal(r["g.y"], 3.0 * r["i1.y"])
    # the connection's linear transformation 0.5 * g.y + 0.0
    np.testing.assert_array_equal(r["i2.u"], 0.5 * r["g.y"] + 0.0)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_sample_and_hold_10hz_in_1khz_loop(fmus, tmp_path, algorithm):
    ssp = make_ssp(
        tmp_path / "hold.ssp",
        fmus,
        [
            ("src", "ramp", [("y", "output")]),
            ("zoh", "hold", [("u", "input"), ("y", "output")], 100),
            ("i", "integrator", [("u", "input"), ("y", "output")]),
        ],
        [("src", "y", "zoh", "u"), ("zoh", "y", "i", "u")],
        start_time=0.0,
        stop_time=1.0,
    )
    h = 1e-3
    r = simulate(ssp, step=h, algorithm=algorithm)
    k = np.arange(1001)
    # the hold's output is y = u (feedthrough): Jacobi reads it before its input is sampled, so
    # the sample of t_j shows from t_{j + 100}
    late = 1 if algorithm == "jacobi" else 0
    held = h * (100 * np.maximum(k // 100 - late, 0))
    np.testing.assert_allclose(r["zoh.y"], held, rtol=0, atol=ABS_TOL)
    assert r.metadata["rates"]["zoh"] == 100
    # the integrator behind the hold: h * sum of the held values over the completed steps
    # (Jacobi: samples 0..k-1; Gauss-Seidel: the hold is slow, so also 0..k-1)
    x = h * np.concatenate([[0.0], np.cumsum(held[:-1])])
    np.testing.assert_allclose(r["i.y"], x, rtol=REL_TOL, atol=ABS_TOL)


def test_rate_from_the_command_line_overrides_the_ssd(fmus, tmp_path):
    ssp = make_ssp(
        tmp_path / "hold2.ssp",
        fmus,
        [("src", "ramp", [("y", "output")]), ("zoh", "hold", [("u", "input"), ("y", "output")])],
        [("src", "y", "zoh", "u")],
        start_time=0.0,
        stop_time=0.125,
    )
    r = simulate(ssp, step=H, rates={"zoh": 4})
    k = np.arange(len(r))
    np.testing.assert_allclose(r["zoh.y"], H * (4 * (k // 4)), rtol=0, atol=ABS_TOL)


@pytest.fixture(scope="module")
def loop(fmus, tmp_path_factory):
    path = tmp_path_factory.mktemp("loop") / "loop.ssp"
    return make_ssp(
        path,
        fmus,
        [
            ("src", "ramp", [("y", "output")]),
            ("s", "sum_gain", [("u1", "input"), ("u2", "input"), ("y", "output")]),
            ("c", "gain", [("u", "input"), ("y", "output")]),
        ],
        [("src", "y", "s", "u1"), ("s", "y", "c", "u"), ("c", "y", "s", "u2")],
        start_time=0.0,
        stop_time=0.25,
        step=H,
    )


def test_algebraic_loop_is_reported_by_components_and_variables(loop):
    with pytest.raises(AlgebraicLoopError) as err:
        simulate(loop)
    msg = str(err.value)
    assert "['c', 's']" in msg
    for var in ("s.u2", "s.y", "c.u", "c.y"):
        assert var in msg
    assert "src" not in msg.split("variables")[1]


#: Fixed-point sweeps stop when an input moves by less than atol + rtol |u|; with contraction
#: k c = 0.25 the remaining error is at most a third of that step.
LOOP_TOL = 1e-11


def test_algebraic_loop_solved_by_fixed_point_iteration(loop):
    k, c = 0.5, 0.5
    r = simulate(loop, iterate=True, atol=1e-13, rtol=1e-13, parameters={"s.k": k, "c.k": c})
    assert r.completed
    np.testing.assert_allclose(r["s.y"], r["src.y"] / (1 - k * c), rtol=0, atol=LOOP_TOL)


def test_loop_that_does_not_converge_stops_cleanly(loop):
    r = simulate(loop, iterate=True, max_iterations=5, parameters={"s.k": 2.0, "c.k": 1.0})
    assert r.status == "stopped"
    assert "did not converge" in r.reason
    # at t = 0 the source is 0 and so is the loop (a fixed point); the first step diverges
    assert len(r) == 1 and r.stop_time == 0.0


@pytest.fixture(scope="module")
def failing(fmus, tmp_path_factory):
    path = tmp_path_factory.mktemp("failing") / "failing.ssp"
    return make_ssp(
        path,
        fmus,
        [
            ("src", "ramp", [("y", "output")]),
            ("guard", "guarded", [("u", "input"), ("y", "output")]),
        ],
        [("src", "y", "guard", "u")],
        start_time=0.0,
        stop_time=1.0,
        step=H,
    )


@pytest.mark.parametrize("fast", [False, True])
@pytest.mark.parametrize("retry", [0, 2])
def test_failing_fmu_stops_cleanly(failing, fast, retry, tmp_path, monkeypatch):
    # extraction folders go to a folder of this test alone (other processes share /tmp)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    r = simulate(
        failing, algorithm="jacobi", parameters={"guard.x_max": 0.3}, fast=fast, retry=retry
    )
    assert r.status == "stopped"
    assert "guard" in r.reason and "fmi2Error" in r.reason and "exceeds x_max" in r.reason
    k = np.arange(N + 1)
    x = H**2 * k * (k - 1) / 2
    last_ok = int(np.nonzero(x <= 0.3)[0][-1])
    assert len(r) == last_ok + 1  # every completed point, and no more
    assert r.stop_time == r.time[-1] == last_ok * H
    np.testing.assert_allclose(r["guard.y"], x[: last_ok + 1], rtol=REL_TOL, atol=ABS_TOL)
    # every instance was freed and its extraction removed
    assert not list(tmp_path.glob("ptczd_*"))


def test_retry_without_failures_changes_nothing(chain):
    a = simulate(chain)
    b = simulate(chain, retry=3)
    assert a.data.tobytes() == b.data.tobytes()


def test_record_every_keeps_the_grid_and_the_last_point(chain):
    r = simulate(chain, record_every=5)
    expected = np.append(H * np.arange(0, N + 1, 5), H * N)
    np.testing.assert_array_equal(r.time, expected)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"step": 0.3}, "whole number of steps"),
        ({"step": -1.0}, "expected > 0"),
        ({"algorithm": "newton"}, "algorithm"),
        ({"rates": {"nope": 2}}, "unknown components"),
        ({"record": ["src.nothing"]}, "no variable"),
        ({"record": ["src.y", "src.y"]}, "twice"),
        ({"parameters": {"src": 1.0}}, "component.variable"),
        ({"order": ["src", "i1"]}, "once"),
    ],
)
def test_bad_arguments_are_named(chain, kwargs, match):
    with pytest.raises(Exception, match=match):
        simulate(chain, **kwargs)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_cli_run_writes_the_same_result_as_simulate(chain, tmp_path, algorithm):
    from fmpy.util import read_csv

    from ptczd_cosim.cli import main

    out = tmp_path / "result.csv"
    code = main(
        [
            "run",
            str(chain),
            "--stop-time",
            "0.5",
            "--step",
            str(H),
            "--out",
            str(out),
            "--algorithm",
            algorithm,
            "--no-progress",
        ]
    )
    assert code == 0
    csv = read_csv(str(out))
    r = simulate(chain, 0.5, H, algorithm=algorithm)
    assert csv.dtype.names == ("time", *r.names)
    for n in csv.dtype.names:
        assert csv[n].tobytes() == r.data[n].tobytes()


def test_cli_run_reports_a_stop_with_exit_status_1(failing, tmp_path, capsys):
    from ptczd_cosim.cli import main

    out = tmp_path / "r.npz"
    code = main(
        ["run", str(failing), "--out", str(out), "--param", "guard.x_max=0.3", "--no-progress"]
    )
    assert code == 1
    assert "exceeds x_max" in capsys.readouterr().err
    from ptczd_cosim.results import SimulationResult

    # what the stopped run computed is kept, under a name that says it failed; --out itself
    # is left for a run that completes
    assert not out.exists()
    r = SimulationResult.from_npz(tmp_path / "r.failed.npz")
    assert r.status == "stopped" and "guard" in r.reason


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_initialisation_propagates_start_values_through_feedthrough(fmus, tmp_path, algorithm):
    """A constant source b through two gains: at t0 already g2.y = k1 k2 b, so the integrator
    behind them integrates k1 k2 b from the first step (x_k = k1 k2 b k h in both schemes)."""
    ssp = make_ssp(
        tmp_path / "init.ssp",
        fmus,
        [
            ("src", "ramp", [("y", "output")]),
            ("g1", "gain", [("u", "input"), ("y", "output")]),
            ("g2", "gain", [("u", "input"), ("y", "output")]),
            ("i", "integrator", [("u", "input"), ("y", "output")]),
        ],
        [("src", "y", "g1", "u"), ("g1", "y", "g2", "u"), ("g2", "y", "i", "u")],
        start_time=0.0,
        stop_time=0.25,
        step=H,
    )
    pars = {"src.a": 0.0, "src.b": 1.0, "g1.k": 2.0, "g2.k": 3.0}
    r = simulate(ssp, algorithm=algorithm, parameters=pars)
    assert r["g2.y"][0] == 6.0
    np.testing.assert_allclose(r["i.y"], 6.0 * H * np.arange(len(r)), rtol=REL_TOL)


@pytest.fixture(scope="module")
def fragile(fmus, tmp_path_factory):
    path = tmp_path_factory.mktemp("fragile") / "fragile.ssp"
    return make_ssp(
        path,
        fmus,
        [("src", "ramp", [("y", "output")]), ("f", "fragile", [("u", "input"), ("y", "output")])],
        [("src", "y", "f", "u")],
        start_time=0.0,
        stop_time=0.5,
        step=H,
    )


@pytest.mark.parametrize("fast", [False, True])
@pytest.mark.parametrize(
    "h_max, retry, completes",
    [
        (0.75 * H, 0, False),  # no retry: the first step fails
        (0.75 * H, 1, True),  # two sub-steps of H/2 pass
        (0.4 * H, 1, False),  # H/2 is still too long
        (0.4 * H, 2, True),  # four sub-steps of H/4 pass
    ],
)
def test_step_retry_from_saved_state(fragile, fast, h_max, retry, completes):
    r = simulate(fragile, algorithm="jacobi", parameters={"f.h_max": h_max}, retry=retry, fast=fast)
    if not completes:
        assert r.status == "stopped" and "fmi2DoStep" in r.reason and len(r) == 1
        return
    assert r.completed
    k = np.arange(len(r))
    # the ramp input is held over each step, so the sub-steps add up to h * r(t_k) exactly
    # up to rounding: the Jacobi closed form of the integrator
    np.testing.assert_allclose(
        r["f.y"], H**2 * k * (k - 1) / 2 * (k > 0), rtol=REL_TOL, atol=ABS_TOL
    )


@pytest.mark.parametrize("fast", [False, True])
def test_failing_initialisation_stops_cleanly(failing, fast):
    # x_max has min = 0 in the FMU: fmi2SetReal refuses -1 while the instance is set up
    r = simulate(failing, parameters={"guard.x_max": -1.0}, fast=fast)
    assert r.status == "stopped" and len(r) == 0
    assert "guard" in r.reason and "initialisation" in r.reason and "x_max" in r.reason


def test_unknown_or_read_only_parameters_are_rejected_before_running(failing):
    from ptczd_cosim.errors import FmuError

    with pytest.raises(FmuError, match="causality 'output'"):
        simulate(failing, parameters={"guard.y": 1.0})
    with pytest.raises(FmuError, match="no variable"):
        simulate(failing, parameters={"guard.nothing": 1.0})
    with pytest.raises(ValueError, match="finite"):
        simulate(failing, parameters={"guard.x_max": float("nan")})


# ---------------------------------------------------------------------------------- Master
def _same(a, b) -> bool:
    return (
        a.data.dtype == b.data.dtype
        and a.data.tobytes() == b.data.tobytes()
        and (a.status, a.reason, a.stop_time) == (b.status, b.reason, b.stop_time)
    )


@pytest.mark.parametrize("fast", [False, True])
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_stepping_equals_one_run(chain, fast, algorithm):
    kwargs = {"algorithm": algorithm, "record_every": 3, "rates": {"g": 2}, "fast": fast}
    whole = simulate(chain, **kwargs)
    with Master(chain, **kwargs) as m:
        assert m.initialize() is None and (m.point, m.time) == (0, 0.0)
        for _ in range(5):
            assert m.step()
        assert m.advance_to(0.5) and m.point == N // 2 and m.time == 0.5
        partial = m.result()
        assert partial.completed and partial.time[-1] <= 0.5
        while not m.done:
            assert m.step()
        stepped = m.result()
        assert m.time == 1.0
    assert _same(stepped, whole)
    assert stepped.metadata == whole.metadata


@pytest.mark.parametrize("fast", [False, True])
def test_rerun_after_reset_equals_a_fresh_load(chain, fast):
    a = {"src.a": 2.0}
    b = {"src.a": -1.0, "g.k": 3.0}
    fresh = simulate(chain, parameters=a, fast=fast)
    with Master(chain, fast=fast) as m:
        other = m.run(b)
        again = m.run(a)
        shorter = m.run(a, stop_time=0.5)
        assert m.runs == 3
    assert _same(again, fresh) and not _same(other, fresh)
    # one result constructor: the metadata does not tell how the run was made
    assert again.metadata == fresh.metadata
    assert shorter.data.tobytes() == fresh.data[: N // 2 + 1].tobytes()


@pytest.mark.parametrize("fast", [False, True])
def test_a_stopped_run_ends_where_simulate_stops(failing, fast):
    p = {"guard.x_max": 0.3}
    ref = simulate(failing, algorithm="jacobi", parameters=p, fast=fast)
    assert ref.status == "stopped"
    with Master(failing, algorithm="jacobi", fast=fast) as m:
        m.initialize(p)
        assert not m.advance_to(1.0)
        assert m.done and m.failure is not None and m.failure.component == "guard"
        assert m.failure.point == m.point
        with pytest.raises(SimulationError, match="no run is going on"):
            m.step()
        assert _same(m.result(), ref)
        # the instances are reset for the next run, which completes
        assert m.run({"guard.x_max": 10.0}).completed


def test_misuse_is_named(chain):
    m = Master(chain)
    with pytest.raises(SimulationError, match="not loaded"):
        m.initialize()
    with m:
        with pytest.raises(SimulationError, match="no run"):
            m.step()
        m.initialize(stop_time=0.5)
        with pytest.raises(ValueError, match="whole number of steps"):
            m.advance_to(0.3)
        with pytest.raises(ValueError, match=r"communication point 64; expected 1 \.\. 32"):
            m.advance_to(1.0)
        with pytest.raises(ValueError, match="expected > start_time"):
            m.initialize(stop_time=-1.0)


def test_instances_are_freed_when_the_block_raises(chain, tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # this test's extraction folders
    with pytest.raises(RuntimeError, match="inside"), Master(chain) as m:
        m.initialize()
        m.step()
        # the SSP archive extracted, and each FMU
        assert len(list(tmp_path.glob("ptczd_*"))) == 1 + len(m.instances)
        raise RuntimeError("inside")
    assert not list(tmp_path.glob("ptczd_*"))
    assert not any(inst.live for inst in m.instances)
