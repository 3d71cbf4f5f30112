"""The compiled fast path executes the Python engine's plan: the same numbers, bit for bit."""

from __future__ import annotations

import pytest
from support.blocks import make_ssp

from ptczd_cosim.master import simulate
from ptczd_cosim.master.fastpath import build_runner


@pytest.fixture(scope="module")
def systems(fmus, tmp_path_factory):
    d = tmp_path_factory.mktemp("fast")
    chain = make_ssp(
        d / "chain.ssp",
        fmus,
        [
            ("src", "sine", [("y", "output")]),
            ("i1", "integrator", [("u", "input"), ("y", "output")]),
            ("g", "gain", [("u", "input"), ("y", "output")]),
            ("zoh", "hold", [("u", "input"), ("y", "output")], 7),
            ("i2", "integrator", [("u", "input"), ("y", "output")]),
        ],
        [
            ("src", "y", "i1", "u"),
            ("i1", "y", "g", "u", -0.3, 0.1),
            ("g", "y", "zoh", "u"),
            ("zoh", "y", "i2", "u"),
        ],
        start_time=0.1,
        stop_time=2.1,
        step=1e-2,
    )
    loop = make_ssp(
        d / "loop.ssp",
        fmus,
        [
            ("src", "sine", [("y", "output")]),
            ("s", "sum_gain", [("u1", "input"), ("u2", "input"), ("y", "output")]),
            ("c", "gain", [("u", "input"), ("y", "output")]),
        ],
        [("src", "y", "s", "u1"), ("s", "y", "c", "u"), ("c", "y", "s", "u2")],
        start_time=0.0,
        stop_time=1.0,
        step=1e-2,
    )
    failing = make_ssp(
        d / "failing.ssp",
        fmus,
        [
            ("src", "sine", [("y", "output")]),
            ("guard", "guarded", [("u", "input"), ("y", "output")]),
        ],
        [("src", "y", "guard", "u")],
        start_time=0.0,
        stop_time=3.0,
        step=1e-2,
    )
    fragile = make_ssp(
        d / "fragile.ssp",
        fmus,
        [("src", "sine", [("y", "output")]), ("f", "fragile", [("u", "input"), ("y", "output")])],
        [("src", "y", "f", "u")],
        start_time=0.0,
        stop_time=1.0,
        step=1e-2,
    )
    return {"chain": chain, "loop": loop, "failing": failing, "fragile": fragile}


CASES = [
    ("chain", {"algorithm": "jacobi"}),
    ("chain", {"algorithm": "gauss-seidel"}),
    ("chain", {"algorithm": "gauss-seidel", "record_every": 3, "retry": 1}),
    ("chain", {"algorithm": "jacobi", "rates": {"g": 2, "zoh": 3}}),
    ("loop", {"iterate": True, "atol": 1e-12, "rtol": 0.0}),
    ("failing", {"parameters": {"guard.x_max": 0.5}, "record_every": 4}),
    ("fragile", {"parameters": {"f.h_max": 3e-3}, "retry": 2, "algorithm": "jacobi"}),
    ("fragile", {"parameters": {"f.h_max": 3e-3}, "retry": 1, "algorithm": "gauss-seidel"}),
]


@pytest.mark.parametrize("name, kwargs", CASES)
def test_fast_path_equals_python_engine_bit_for_bit(systems, name, kwargs):
    py = simulate(systems[name], fast=False, **kwargs)
    c = simulate(systems[name], fast=True, **kwargs)
    assert c.metadata["engine"] == "fast" and py.metadata["engine"] == "python"
    assert py.data.dtype == c.data.dtype
    assert py.data.tobytes() == c.data.tobytes()
    assert (py.status, py.reason, py.stop_time) == (c.status, c.reason, c.stop_time)
    if name == "failing":
        assert not c.completed and "guard" in c.reason


def test_runner_is_cached():
    a = build_runner()
    build_runner.cache_clear()
    mtime = a.stat().st_mtime_ns
    b = build_runner()
    assert a == b and b.stat().st_mtime_ns == mtime  # found in the cache, not rebuilt
    assert b.with_suffix(".json").exists()
