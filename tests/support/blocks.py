"""Small blocks (CasADi) the master's tests export as FMUs and whose behaviour has a closed form.

Each builder returns a :class:`~ptczd_cosim.blocks.base.Block`; the session fixture ``fmus``
(``tests/conftest.py``) exports every one of :data:`BUILDERS` with
:func:`ptczd_cosim.fmu.export_fmu` (the project's own FMU path).
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca

from ptczd_cosim.blocks.base import Block, Variable

__all__ = [
    "ramp",
    "integrator",
    "gain",
    "hold",
    "guarded_integrator",
    "sine",
    "sum_gain",
    "fragile_integrator",
    "BUILDERS",
    "make_ssp",
]


def _fns(name, nx, nu, np_, init, output, update):
    t, h = ca.SX.sym("t"), ca.SX.sym("h")
    x, u, p = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("p", np_)
    return (
        ca.Function(f"{name}_init", [p], [init(p)]),
        ca.Function(f"{name}_output", [t, x, u, p], [output(t, x, u, p)]),
        ca.Function(f"{name}_update", [t, h, x, u, p], [update(t, h, x, u, p)]),
    )


def ramp(name: str = "ramp") -> Block:
    """``y(t) = a t + b`` (no inputs; a stateless source with one unused state)."""
    init, out, upd = _fns(
        name,
        1,
        0,
        2,
        lambda p: ca.SX(1, 1),
        lambda t, x, u, p: p[0] * t + p[1],
        lambda t, h, x, u, p: x,
    )
    return Block(
        name=name,
        description="ramp source y = a t + b",
        inputs=(),
        outputs=(Variable("y", "1", "a t + b", 0.0),),
        parameters=(Variable("a", "1", "slope", 1.0), Variable("b", "1", "offset", 0.0)),
        state_names=("unused",),
        init=init,
        output=out,
        update=upd,
    )


def sine(name: str = "sine") -> Block:
    """``y(t) = sin(w t)`` (no inputs)."""
    init, out, upd = _fns(
        name,
        1,
        0,
        1,
        lambda p: ca.SX(1, 1),
        lambda t, x, u, p: ca.sin(p[0] * t),
        lambda t, h, x, u, p: x,
    )
    return Block(
        name=name,
        description="sine source",
        inputs=(),
        outputs=(Variable("y", "1", "sin(w t)", 0.0),),
        parameters=(Variable("w", "rad/s", "angular frequency", 1.0),),
        state_names=("unused",),
        init=init,
        output=out,
        update=upd,
    )


def integrator(name: str = "integrator") -> Block:
    """Forward-Euler integrator over the communication step: ``x+ = x + h u``, ``y = x``
    (no direct feedthrough); ``x(0) = x0``."""
    init, out, upd = _fns(
        name, 1, 1, 1, lambda p: p[0], lambda t, x, u, p: x[0], lambda t, h, x, u, p: x + h * u
    )
    return Block(
        name=name,
        description="integrator x+ = x + h u",
        inputs=(Variable("u", "1", "input", 0.0),),
        outputs=(Variable("y", "1", "state x", 0.0),),
        parameters=(Variable("x0", "1", "initial state", 0.0),),
        state_names=("x",),
        init=init,
        output=out,
        update=upd,
    )


def gain(name: str = "gain") -> Block:
    """Direct feedthrough ``y = k u`` (stateless, one unused state)."""
    init, out, upd = _fns(
        name,
        1,
        1,
        1,
        lambda p: ca.SX(1, 1),
        lambda t, x, u, p: p[0] * u[0],
        lambda t, h, x, u, p: x,
    )
    return Block(
        name=name,
        description="gain y = k u",
        inputs=(Variable("u", "1", "input", 0.0),),
        outputs=(Variable("y", "1", "k u", 0.0),),
        parameters=(Variable("k", "1", "gain", 2.0),),
        state_names=("unused",),
        init=init,
        output=out,
        update=upd,
    )


def hold(name: str = "hold") -> Block:
    """Sample and hold through the master: ``y = u`` (direct feedthrough); with rate ``r`` the
    master sets ``u`` only at the component's own steps, so ``y`` holds between them."""
    init, out, upd = _fns(
        name, 1, 1, 0, lambda p: ca.SX(1, 1), lambda t, x, u, p: u[0], lambda t, h, x, u, p: x
    )
    return Block(
        name=name,
        description="sample and hold y = u",
        inputs=(Variable("u", "1", "input", 0.0),),
        outputs=(Variable("y", "1", "held input", 0.0),),
        parameters=(),
        state_names=("unused",),
        init=init,
        output=out,
        update=upd,
    )


def guarded_integrator(name: str = "guarded") -> Block:
    """Integrator that reports an error (fmi2Error) once its state exceeds ``x_max``."""
    t, x, u, p = ca.SX.sym("t"), ca.SX.sym("x", 1), ca.SX.sym("u", 1), ca.SX.sym("p", 1)
    init, out, upd = _fns(
        name,
        1,
        1,
        1,
        lambda p: ca.SX(1, 1),
        lambda t, x, u, p: x[0],
        lambda t, h, x, u, p: x + h * u,
    )
    status = ca.Function(f"{name}_status", [t, x, u, p], [ca.if_else(x[0] > p[0], 1, 0)])
    return Block(
        name=name,
        description="integrator with a guard x <= x_max",
        inputs=(Variable("u", "1", "input", 0.0),),
        outputs=(Variable("y", "1", "state", 0.0),),
        parameters=(Variable("x_max", "1", "largest admissible state", 1.0, min=0.0),),
        state_names=("x",),
        init=init,
        output=out,
        update=upd,
        status=status,
        status_messages=("the state exceeds x_max",),
    )


def sum_gain(name: str = "sum_gain") -> Block:
    """Direct feedthrough ``y = u1 + k u2`` (stateless, one unused state)."""
    init, out, upd = _fns(
        name,
        1,
        2,
        1,
        lambda p: ca.SX(1, 1),
        lambda t, x, u, p: u[0] + p[0] * u[1],
        lambda t, h, x, u, p: x,
    )
    return Block(
        name=name,
        description="y = u1 + k u2",
        inputs=(Variable("u1", "1", "first input", 0.0), Variable("u2", "1", "second input", 0.0)),
        outputs=(Variable("y", "1", "u1 + k u2", 0.0),),
        parameters=(Variable("k", "1", "gain of u2", 0.5),),
        state_names=("unused",),
        init=init,
        output=out,
        update=upd,
    )


def fragile_integrator(name: str = "fragile") -> Block:
    """Integrator ``x+ = x + h u`` whose step is not finite (so the FMU returns fmi2Error) when
    ``h > h_max``: ``x+ = x + h u + (inf if h > h_max else 0)``. Sub-steps of at most ``h_max`` give
    the same ``x`` at the end of the step as one step of ``h`` (the input is held)."""
    init, out, upd = _fns(
        name,
        1,
        1,
        1,
        lambda p: ca.SX(1, 1),
        lambda t, x, u, p: x[0],
        lambda t, h, x, u, p: x + h * u + ca.if_else(h > p[0], ca.inf, 0),
    )
    return Block(
        name=name,
        description="integrator that fails on steps longer than h_max",
        inputs=(Variable("u", "1", "input", 0.0),),
        outputs=(Variable("y", "1", "state", 0.0),),
        parameters=(Variable("h_max", "s", "longest step it accepts", 1.0),),
        state_names=("x",),
        init=init,
        output=out,
        update=upd,
    )


BUILDERS = {
    "ramp": ramp,
    "sine": sine,
    "integrator": integrator,
    "gain": gain,
    "hold": hold,
    "guarded": guarded_integrator,
    "sum_gain": sum_gain,
    "fragile": fragile_integrator,
}


def make_ssp(path: Path, fmus: dict[str, Path], components, connections, **experiment) -> Path:
    """Write an SSP of ``components`` (``(name, block_name, connectors[, rate])`` tuples)."""
    from ptczd_cosim.ssp import (
        Component,
        Connection,
        Connector,
        DefaultExperiment,
        SystemStructure,
        write_ssp,
    )

    comps, used = [], {}
    for spec in components:
        name, block, connectors = spec[:3]
        rate = spec[3] if len(spec) > 3 else 1
        source = f"resources/{block}.fmu"
        used[source] = fmus[block]
        comps.append(
            Component(name, source, tuple(Connector(n, k) for n, k in connectors), rate=rate)
        )
    cons = tuple(Connection(*c) for c in connections)
    s = SystemStructure(
        path.stem, tuple(comps), cons, default_experiment=DefaultExperiment(**experiment)
    )
    return write_ssp(s, path, used)
