"""The project's closed loop (CDR plant, PTCZD controller, reference, sensor) in the master
against a second path: the same four blocks evaluated directly with CasADi in a plain Jacobi
loop (outputs at t_k in feedthrough order, then every state updated with the inputs at t_k).

Slow: it exports the four project FMUs (about half a minute).
"""

from __future__ import annotations

import numpy as np
import pytest

from ptczd_cosim.fmu.build import CATALOGUE, ensure_fmu
from ptczd_cosim.master import simulate
from ptczd_cosim.master.description import read_fmu_info
from ptczd_cosim.master.wiring import CLOSED_LOOP_WIRING, compose, port_elements
from ptczd_cosim.ssp import DefaultExperiment, write_ssp

pytestmark = pytest.mark.slow

FMUS = {
    "plant": "cdr_plant",
    "controller": "ptczd_controller",
    "reference": "reference",
    "sensor": "sensor",
}
H = 1e-3
STOP = 2.0
#: The FMU's C and CasADi's virtual machine evaluate the same expression graphs, but the FMU's
#: clock is t_prev + h (not k h) and the compiler may order independent sums differently: a few
#: ulps per step, amplified by the loop; 1e-9 relative is far below any modelling effect.
RTOL = 1e-9
ATOL = 1e-12


@pytest.fixture(scope="module")
def project(fmu_dir):
    paths = {c: ensure_fmu(f, fmu_dir).path for c, f in FMUS.items()}
    blocks = {c: CATALOGUE[f].block() for c, f in FMUS.items()}
    return paths, blocks


def _direct_jacobi(blocks, wiring, n_steps, parameters):
    """Jacobi loop over the blocks themselves; returns the outputs per step and the number of
    completed steps (a non-finite state or a non-zero status ends it, as in the FMUs). The
    outputs at t_0 are made consistent in the order of the feedthrough chain; after every step
    they are evaluated with the inputs of the step, then exchanged."""
    order = ["reference", "plant", "sensor", "controller"]
    p = {
        c: b.parameter_vector(
            {k.split(".", 1)[1]: v for k, v in parameters.items() if k.split(".", 1)[0] == c}
        )
        for c, b in blocks.items()
    }
    x = {c: np.asarray(b.init(p[c]), dtype=float).ravel() for c, b in blocks.items()}
    u = {c: b.default_inputs() for c, b in blocks.items()}
    idx = {}
    for a, pa, b, pb in wiring:
        outs = [blocks[a].output_names.index(n) for n in _names(blocks[a].output_names, pa)]
        ins = [blocks[b].input_names.index(n) for n in _names(blocks[b].input_names, pb)]
        idx[(a, pa, b, pb)] = (outs, ins)
    rows = []
    for k in range(n_steps + 1):
        t = k * H
        y = {}
        for c in order:
            for (a, _pa, b, _pb), (outs, ins) in idx.items():
                if b == c and a in y and k == 0:
                    u[c][ins] = y[a][outs]
            y[c] = np.asarray(blocks[c].output(t, x[c], u[c], p[c]), dtype=float).ravel()
        for (a, _pa, b, _pb), (outs, ins) in idx.items():
            u[b][ins] = y[a][outs]
        for c, blk in blocks.items():
            if blk.status is not None and float(blk.status(t, x[c], u[c], p[c])):
                return rows, k - 1
        rows.append(y)
        if k == n_steps:
            break
        nxt = {
            c: np.asarray(b.update(t, H, x[c], u[c], p[c]), dtype=float).ravel()
            for c, b in blocks.items()
        }
        if not all(np.all(np.isfinite(v)) for v in nxt.values()):
            return rows, k
        x = nxt
    return rows, n_steps


def _names(all_names, base):
    return [n for n in all_names if n == base or n.startswith(base + "[")]


@pytest.mark.parametrize("parameters", [{}, {"controller.actuator_feedback": 1.0}])
def test_closed_loop_master_matches_direct_block_evaluation(project, tmp_path, parameters):
    paths, blocks = project
    structure, files = compose(
        "cdr_loop", paths, CLOSED_LOOP_WIRING, parameters, DefaultExperiment(0.0, STOP, H)
    )
    ssp = write_ssp(structure, tmp_path / "loop.ssp", files)
    r = simulate(ssp, algorithm="jacobi")
    rows, done = _direct_jacobi(blocks, CLOSED_LOOP_WIRING, round(STOP / H), parameters)
    # both stop at the same communication point (or both complete)
    assert len(r) - 1 == done, (r.reason, done)
    assert r.completed == (done == round(STOP / H))
    info = {c: read_fmu_info(p) for c, p in paths.items()}
    for comp, port in (
        ("plant", "r_a"),
        ("plant", "phi"),
        ("controller", "phi"),
        ("controller", "e"),
        ("sensor", "r_m"),
    ):
        names = port_elements(info[comp], port)
        cols = [blocks[comp].output_names.index(n) for n in names]
        direct = np.array([row[comp][cols] for row in rows[: len(r)]])
        ours = r.signals([f"{comp}.{n}" for n in names])
        np.testing.assert_allclose(ours, direct, rtol=RTOL, atol=ATOL, err_msg=f"{comp}.{port}")
