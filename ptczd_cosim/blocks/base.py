"""The block description shared by every model, the FMU export and the master.

A :class:`Block` only *describes* a discrete-time system: its ports, its tunable parameters and two
CasADi functions, one for the outputs and one for the state update over a communication step.
It holds no state and owns no clock; whoever runs it (Python, the generated FMU, the master)
keeps the state vector and the step counter.

Conventions (used by :mod:`ptczd_cosim.fmu` to generate the FMI 2.0 and 3.0 wrappers):

* ``init(p) -> x0`` gives the initial state from the parameter vector (evaluated when the FMU
  leaves initialisation mode, so parameters set before that take effect).
* ``output(t, x, u, p) -> y`` gives the outputs at time ``t`` from the current state and the
  current inputs. An output that depends on ``u`` is direct feedthrough; the dependency pattern is
  read from the CasADi sparsity of ``dy/du`` (no hand-kept table).
* ``update(t, h, x, u, p) -> x_next`` advances the state from ``t`` to ``t + h`` with the inputs
  held at their values at ``t`` (zero-order hold, FMI 2.0 CS semantics). ``h`` may vary from step
  to step; a block with an internal integrator divides ``h`` into a fixed number of sub-steps.
* ``derivative(t, x, u, p) -> dx_c/dt`` (optional) is the continuous-time form of a block whose
  ``update`` integrates it (a plant's actuator ODE); the FMUs then also offer Model Exchange.
  Its continuous states ``x_c`` are the first ``n_c`` entries of the state, ``n_c`` the size of
  its result (all of them for a block whose every state is integrated); the others are held
  by the FMU between evaluations.
* ``continuous_output(t, x, u, p) -> (y, x_kept)`` (optional, with ``derivative``) gives the
  outputs of the continuous-time form where they are not ``output``: a plant whose outputs are
  solved at the present continuous state and inputs (a quasi-static rod) rather than read from
  a state the update keeps. ``x_kept`` is the state with its entries after ``x_c`` replaced
  (the solution kept as the warm start of the next evaluation); ``x_c`` is returned unchanged.
* ``status(t, x, u, p) -> code`` (optional) returns 0 when the inputs and state are admissible
  and ``k >= 1`` to report ``status_messages[k - 1]``; the FMU answers ``fmi2Error`` with that
  message, and :meth:`Block.simulate` raises :class:`~ptczd_cosim.errors.ModelError`.

All vectors are flat ``casadi`` column vectors; variable names follow the FMI structured naming
convention (``r_d[1]`` for the first element of ``r_d``, one-based, matrices row-major as
``J_A[i,j]``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import ModelError

__all__ = ["Variable", "Block", "vector_variables", "matrix_variables", "above", "below"]

def above(x: float) -> float:
    """The smallest double > ``x``: the closed bound (FMI ``min``) that declares exactly the
    values an open interval ``(x, ...)`` admits."""
    return math.nextafter(float(x), math.inf)


def below(x: float) -> float:
    """The largest double < ``x``: the closed bound (FMI ``max``) of an open ``(..., x)``."""
    return math.nextafter(float(x), -math.inf)


_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\[[0-9]+(,[0-9]+)*\])?$")
_ID_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class Variable:
    """One scalar port or parameter of a block.

    Parameters
    ----------
    name : str
        FMI variable name, e.g. ``"t_conv"`` or ``"r_d[2]"``.
    unit : str
        SI unit in FMI ``unitDefinitions`` spelling (``"m"``, ``"m/s"``, ``"m/s2"``, ``"rad"``,
        ``"s"``, ``"N"``, ``"1"`` for dimensionless), or ``""`` for a port whose unit depends on
        what it is connected to (the model-free controller's actuator commands).
    description : str
        One line saying what it is, with the paper's symbol and equation where there is one.
    start : float
        Start value (for inputs: the value used until the first ``set``; for parameters: the
        default).
    min, max : float or None
        Optional bounds, written to ``modelDescription.xml`` and checked by
        :meth:`Block.check_parameters`.
    """

    name: str
    unit: str
    description: str
    start: float
    min: float | None = None
    max: float | None = None

    def __post_init__(self) -> None:
        if not _NAME_RE.match(self.name):
            raise ValueError(
                f"variable name {self.name!r} is not an FMI structured name like 'x' or 'x[1]'"
            )
        if not math.isfinite(float(self.start)):
            raise ValueError(
                f"start value of {self.name!r} is {self.start!r}; expected a finite number"
            )
        if self.min is not None and self.max is not None and self.min > self.max:
            raise ValueError(f"{self.name!r}: min {self.min} > max {self.max}")


def vector_variables(
    base: str, n: int, unit: str, description: str, start: Sequence[float] | float = 0.0
) -> tuple[Variable, ...]:
    """``n`` scalar variables ``base[1] .. base[n]`` (one-based, FMI structured naming)."""
    starts = np.broadcast_to(np.asarray(start, dtype=float), (n,))
    return tuple(
        Variable(f"{base}[{i + 1}]", unit, f"{description}, element {i + 1}", float(starts[i]))
        for i in range(n)
    )


def matrix_variables(
    base: str, rows: int, cols: int, unit: str, description: str, start: float | np.ndarray = 0.0
) -> tuple[Variable, ...]:
    """``rows*cols`` scalar variables ``base[i,j]`` in row-major order (one-based)."""
    starts = np.broadcast_to(np.asarray(start, dtype=float), (rows, cols))
    return tuple(
        Variable(f"{base}[{i + 1},{j + 1}]", unit, f"{description}, row {i + 1}, column {j + 1}",
                 float(starts[i, j]))
        for i in range(rows)
        for j in range(cols)
    )


@dataclass(frozen=True)
class Block:
    """Description of a discrete-time block (see the module docstring for the conventions).

    Parameters
    ----------
    name : str
        Model identifier; a C identifier, used as the FMU's ``modelIdentifier`` and as the
        prefix of every generated C symbol.
    description : str
        What the block is.
    inputs, outputs, parameters : tuple of Variable
        Scalar ports in vector order; ``parameters`` are tunable reals.
    state_names : tuple of str
        Names of the state elements (for recording and debugging); its length is ``n_state``.
    init, output, update : casadi.Function
        ``init(p)``, ``output(t, x, u, p)`` and ``update(t, h, x, u, p)``.
    status : casadi.Function or None
        ``status(t, x, u, p) -> code`` (0 ok, k >= 1 means ``status_messages[k-1]``).
    status_messages : tuple of str
        Messages for the non-zero status codes.
    default_step, default_stop : float
        Default communication step and stop time in s (the FMU's ``DefaultExperiment``).
    default_tolerance : float
        Default relative tolerance of an integrator of the block's continuous-time form (the
        ``DefaultExperiment`` tolerance; an importer that integrates the Model Exchange
        interface takes it; the Co-Simulation step does not depend on it).
    metadata : Mapping
        Free-form facts for the record (build options, parameter sets, source references).
    derivative : casadi.Function or None
        ``derivative(t, x, u, p) -> dx/dt``: the continuous-time form of a block whose
        ``update`` integrates it over the step (every state is then a continuous state); the
        FMUs export it as Model Exchange. None for a discrete-time block.
    """

    name: str
    description: str
    inputs: tuple[Variable, ...]
    outputs: tuple[Variable, ...]
    parameters: tuple[Variable, ...]
    state_names: tuple[str, ...]
    init: ca.Function
    output: ca.Function
    update: ca.Function
    status: ca.Function | None = None
    status_messages: tuple[str, ...] = ()
    default_step: float = 1e-3
    default_stop: float = 10.0
    default_tolerance: float = 1e-6
    metadata: Mapping[str, object] = field(default_factory=dict)
    derivative: ca.Function | None = None
    continuous_output: ca.Function | None = None

    def __post_init__(self) -> None:
        if not _ID_RE.match(self.name):
            raise ValueError(f"block name {self.name!r} is not a C identifier")
        names = [v.name for v in (*self.inputs, *self.outputs, *self.parameters)]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"block {self.name!r}: variable names used twice: {dup}")
        nx, nu, ny, np_ = self.n_state, len(self.inputs), len(self.outputs), len(self.parameters)
        self._check_sig(self.init, [np_], [nx], "init(p)")
        self._check_sig(self.output, [1, nx, nu, np_], [ny], "output(t, x, u, p)")
        self._check_sig(self.update, [1, 1, nx, nu, np_], [nx], "update(t, h, x, u, p)")
        if self.status is not None:
            self._check_sig(self.status, [1, nx, nu, np_], [1], "status(t, x, u, p)")
        if self.derivative is not None:
            nc = self.derivative.numel_out(0) if self.derivative.n_out() == 1 else -1
            if not 0 < nc <= nx:
                raise ValueError(
                    f"block {self.name!r}: derivative(t, x, u, p) gives {nc} entries; expected "
                    f"the derivatives of the first 1 .. {nx} states"
                )
            self._check_sig(self.derivative, [1, nx, nu, np_], [nc], "derivative(t, x, u, p)")
        if self.continuous_output is not None:
            if self.derivative is None:
                raise ValueError(
                    f"block {self.name!r}: continuous_output without derivative (it belongs to "
                    "the continuous-time form)"
                )
            self._check_sig(self.continuous_output, [1, nx, nu, np_], [ny, nx],
                            "continuous_output(t, x, u, p)")
        if not 0 < self.default_tolerance < 1:
            raise ValueError(f"block {self.name!r}: default_tolerance {self.default_tolerance}; "
                             "expected in (0, 1)")
        if not (self.default_step > 0 and self.default_stop > 0):
            raise ValueError(
                f"block {self.name!r}: default_step {self.default_step} and default_stop "
                f"{self.default_stop} must be > 0"
            )

    def _check_sig(self, f: ca.Function, n_in: list[int], n_out: list[int], what: str) -> None:
        got_in = [f.numel_in(i) for i in range(f.n_in())]
        got_out = [f.numel_out(i) for i in range(f.n_out())]
        if got_in != n_in or got_out != n_out:
            raise ValueError(
                f"block {self.name!r}: {what} has input sizes {got_in} and output sizes "
                f"{got_out}; expected {n_in} and {n_out}"
            )

    # ------------------------------------------------------------------ sizes and names
    @property
    def n_state(self) -> int:
        return len(self.state_names)

    @property
    def n_continuous(self) -> int:
        """Number of continuous states (the leading entries of the state; 0 without a
        continuous-time form)."""
        return 0 if self.derivative is None else self.derivative.numel_out(0)

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.inputs)

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.outputs)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.parameters)

    def default_parameters(self) -> np.ndarray:
        """The parameter vector of start values."""
        return np.array([v.start for v in self.parameters], dtype=float)

    def default_inputs(self) -> np.ndarray:
        """The input vector of start values."""
        return np.array([v.start for v in self.inputs], dtype=float)

    def parameter_vector(self, overrides: Mapping[str, float] | None = None) -> np.ndarray:
        """Default parameters with ``overrides`` (by name) applied and range-checked."""
        p = self.default_parameters()
        index = {v.name: i for i, v in enumerate(self.parameters)}
        for key, value in (overrides or {}).items():
            if key not in index:
                raise ValueError(
                    f"block {self.name!r} has no parameter {key!r}; parameters are "
                    f"{sorted(index)}"
                )
            p[index[key]] = float(value)
        self.check_parameters(p)
        return p

    def check_parameters(self, p: np.ndarray) -> None:
        """Raise ``ValueError`` naming the first parameter that is non-finite or out of range."""
        p = np.asarray(p, dtype=float).ravel()
        if p.size != len(self.parameters):
            raise ValueError(
                f"block {self.name!r} takes {len(self.parameters)} parameters, got {p.size}"
            )
        for v, value in zip(self.parameters, p, strict=True):
            if not math.isfinite(value):
                raise ValueError(f"{self.name}.{v.name} = {value}; expected a finite number")
            if v.min is not None and value < v.min:
                raise ValueError(f"{self.name}.{v.name} = {value}; expected >= {v.min}")
            if v.max is not None and value > v.max:
                raise ValueError(f"{self.name}.{v.name} = {value}; expected <= {v.max}")

    # ------------------------------------------------------------------ derived functions
    def step(self) -> ca.Function:
        """``step(t, h, x, u, p) -> (x_next, y)``: one communication step composed of
        :attr:`update` and :attr:`output` (``y`` are the outputs at ``t``)."""
        t, h = ca.MX.sym("t"), ca.MX.sym("h")
        x = ca.MX.sym("x", self.n_state)
        u = ca.MX.sym("u", len(self.inputs))
        p = ca.MX.sym("p", len(self.parameters))
        return ca.Function(
            f"{self.name}_step",
            [t, h, x, u, p],
            [self.update(t, h, x, u, p), self.output(t, x, u, p)],
            ["t", "h", "x", "u", "p"],
            ["x_next", "y"],
        )

    def feedthrough(self) -> np.ndarray:
        """Boolean matrix ``(n_outputs, n_inputs)``: which outputs depend directly on which
        inputs, from the structural sparsity of ``d output / d u``."""
        ny, nu = len(self.outputs), len(self.inputs)
        if nu == 0:
            return np.zeros((ny, 0), dtype=bool)
        sp = self.output.sparsity_jac(2, 0)
        return np.array(sp, dtype=bool) if sp.nnz() else np.zeros((ny, nu), dtype=bool)

    def simulate(
        self,
        inputs: np.ndarray | None,
        h: float,
        n_steps: int,
        parameters: Mapping[str, float] | None = None,
        t0: float = 0.0,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step the block from Python: a reference path for tests, not a co-simulation master.

        Parameters
        ----------
        inputs : array (n_steps, n_inputs) or None
            Input held over each step (None: the start values throughout).
        h : float
            Communication step in s.
        n_steps : int
            Number of steps.

        Returns
        -------
        t : array (n_steps + 1,)
            ``t0 + k h`` for ``k = 0..n_steps``.
        y : array (n_steps + 1, n_outputs)
            Outputs at each ``t_k`` (with the inputs of step ``k``; the last row reuses the last
            input).
        x : array (n_steps + 1, n_state)
            States at each ``t_k``.
        """
        if not (h > 0 and math.isfinite(h)):
            raise ValueError(f"h = {h}; expected a finite step > 0 s")
        if n_steps < 0:
            raise ValueError(f"n_steps = {n_steps}; expected >= 0")
        p = self.parameter_vector(parameters)
        nu = len(self.inputs)
        if inputs is None:
            u_all = np.tile(self.default_inputs(), (max(n_steps, 1), 1))
        else:
            u_all = np.asarray(inputs, dtype=float).reshape(n_steps, nu)
        x = np.asarray(self.init(p), dtype=float).ravel()
        ts = t0 + h * np.arange(n_steps + 1)
        xs = np.empty((n_steps + 1, self.n_state))
        ys = np.empty((n_steps + 1, len(self.outputs)))
        for k in range(n_steps + 1):
            u = u_all[min(k, len(u_all) - 1)] if len(u_all) else np.zeros(0)
            if self.status is not None:
                code = int(float(self.status(ts[k], x, u, p)))
                if code:
                    raise ModelError(
                        f"{self.name} at t = {ts[k]:.6g} s: {self.status_messages[code - 1]}"
                    )
            xs[k] = x
            ys[k] = np.asarray(self.output(ts[k], x, u, p), dtype=float).ravel()
            if k < n_steps:
                x = np.asarray(self.update(ts[k], h, x, u, p), dtype=float).ravel()
                if not np.all(np.isfinite(x)):
                    raise ModelError(
                        f"{self.name}: non-finite state after the step at t = {ts[k]:.6g} s"
                    )
        return ts, ys, xs
