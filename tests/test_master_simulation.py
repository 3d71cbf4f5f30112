"""The master object: one load, any number of runs, stepped or run whole, the same numbers.

Second paths to the same numbers: a run driven step by step (``step``/``advance_to``) against
one :meth:`Master.run`; a run after ``fmi2Reset`` against :func:`simulate` on fresh instances.
Equality is exact (the bytes of the recorded data): both paths perform the same FMI calls and
floating-point operations.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest
from master_blocks import fmus, make_ssp  # noqa: F401  (fmus is a session fixture)

from ptczd_cosim.errors import SimulationError
from ptczd_cosim.master import Master, simulate

H = 1 / 64  # a power of two: t_k = k h is exact
N = 64


@pytest.fixture(scope="module")
def chain(fmus, tmp_path_factory):  # noqa: F811
    path = tmp_path_factory.mktemp("sim_chain") / "chain.ssp"
    return make_ssp(
        path,
        fmus,
        [
            ("src", "ramp", [("y", "output")]),
            ("i1", "integrator", [("u", "input"), ("y", "output")]),
            ("g", "gain", [("u", "input"), ("y", "output")], 2),
            ("i2", "integrator", [("u", "input"), ("y", "output")]),
        ],
        [("src", "y", "i1", "u"), ("i1", "y", "g", "u"), ("g", "y", "i2", "u", 0.5, 0.1)],
        start_time=0.0,
        stop_time=1.0,
        step=H,
    )


@pytest.fixture(scope="module")
def failing(fmus, tmp_path_factory):  # noqa: F811
    path = tmp_path_factory.mktemp("sim_failing") / "failing.ssp"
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


def _same(a, b) -> bool:
    return (
        a.data.dtype == b.data.dtype
        and a.data.tobytes() == b.data.tobytes()
        and (a.status, a.reason, a.stop_time) == (b.status, b.reason, b.stop_time)
    )


@pytest.mark.parametrize("fast", [False, True])
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_stepping_equals_one_run(chain, fast, algorithm):
    kwargs = {"algorithm": algorithm, "record_every": 3, "fast": fast}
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


def test_instances_are_freed_when_the_block_raises(chain):
    before = set(Path(tempfile.gettempdir()).glob("ptczd_*"))
    with pytest.raises(RuntimeError, match="inside"), Master(chain) as m:
        m.initialize()
        m.step()
        assert set(Path(tempfile.gettempdir()).glob("ptczd_*")) != before
        raise RuntimeError("inside")
    assert set(Path(tempfile.gettempdir()).glob("ptczd_*")) == before
    assert all(inst.fmu is None for inst in m.instances)
