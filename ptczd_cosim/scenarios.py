"""The generator of ``models/``: the paper's studies as SSP systems.

A :class:`Scenario` says which FMUs make up the system, how they are wired (by the project's
shared port names, :data:`~ptczd_cosim.master.wiring.CLOSED_LOOP_WIRING`), the parameter values
of every component, the communication step, the component rates and the run's length.
:func:`write_models` turns every scenario into ``models/<name>.ssd`` with its parameter set
``models/<name>.ssv`` -- standard SSP 1.0 files whose components point at ``../fmus/<fmu>.fmu``,
so ``ptczd-cosim run models/<name>.ssd`` runs them once the FMUs are built -- and
:func:`pack_scenario` packs ``fmus/<name>.ssp`` for other tools. Each ``.ssd`` carries the
scenario annotation (:class:`~ptczd_cosim.ssp.ScenarioAnnotation`: robot, method, start of
control, t_c, actuator units, push window), so the files in ``models/`` are the only run-time
truth of a scenario: the paper, the figures and the sweeps read them through
:class:`~ptczd_cosim.ssp.ScenarioInfo` and never call this module. This module is how they
were made (a test checks that they are up to date); regenerate them with
``python -m ptczd_cosim.scenarios [--models DIR] [--fmu-dir DIR] [NAME ...]``.

Every scenario starts with the controller's J_A(0) probing phase; the task's t = 0 is the start
of control, ``t_control = t_probe + (2 n + 1) probe_settle``, and the reference's ``t_start`` is
set to it.

Paths (see :func:`check_path` for how reachability was checked): the cable-driven robot (CDR)
starts in a C-shaped bend (proximal tendon 1 pulled 2 mm, distal 12 mm), where its Jacobian's
smallest singular value is 3.7 (m/m); the concentric tube robot (CTR) starts with its tubes
rotated apart (alpha = 0, -2.0, 2.3 rad) and translated to beta = -235, -199, -100 mm, where
the smallest singular value is 0.41. Near the straight CDR and near aligned CTR tubes the
Jacobian is singular; the pseudo-inverse laws of all three methods would drive the robot there
if the path required it.
"""

from __future__ import annotations

import argparse
import functools
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ._io import atomic_write
from .controllers.interface import probing_duration
from .errors import ModelError
from .plants import registry

if TYPE_CHECKING:  # pragma: no cover
    from .ssp import ScenarioAnnotation

__all__ = [
    "Scenario",
    "SCENARIO_NAMES",
    "PAPER_SCENARIOS",
    "ROBUSTNESS_SCENARIOS",
    "scenario",
    "scenario_annotation",
    "cdr_lissajous",
    "point_scenario",
    "point_targets",
    "start_error_targets",
    "POINT_T_CONV",
    "system_structure",
    "write_models",
    "pack_scenario",
    "PackResult",
    "check_path",
    "PathCheck",
    "check_stable_path",
    "COMPLIANT_SCENARIOS",
    "CTR_COSSERAT_PHI0",
    "noise_parameters",
    "ENCODERS",
    "main",
]

H = 1e-3  #: base communication step of every scenario, s (the paper's 1 kHz)
#: CDR start: tendon displacements (m), a C-shaped bend away from the straight singularity
CDR_PHI0 = (0.002, -0.001, -0.001, 0.012, -0.006, -0.006)
#: CTR start: alpha_1..3 (rad), beta_1..3 (m), tubes rotated apart (non-singular)
CTR_PHI0 = (0.0, -2.001, 2.321, -0.235, -0.199, -0.1)
CDR_PROBE = 1e-4  #: probing increment of a tendon, m
CTR_PROBE = (1e-3, 1e-3, 1e-3, 1e-4, 1e-4, 1e-4)  #: rad for rotations, m for translations
#: CTR: the controller commands rotations in rad and translations in dm; in metres the
#: minimum-norm IK would do nearly everything by translation (1 m/m against 0.05 m/rad) and
#: push the tube bases into each other
CTR_SCALE = (1.0, 1.0, 1.0, 0.1, 0.1, 0.1)
#: point-to-point tasks: offset of the target from the start tip, m (21 mm), and t_c, s
POINT_OFFSET = (-0.01, 0.015, -0.01)
POINT_T_CONV = 5.0
#: random point targets (the generality study of the paper job): distance from the start tip, m
POINT_DISTANCE = (0.015, 0.03)
PROBE_SETTLE = 0.1  #: the 30 Hz motor loops settle a probe to 2 % in ~90 ms, s
#: fraction of each probing hold over which the controller averages the tip position (the last
#: 20 ms of a 0.1 s hold, 20 samples at 1 kHz): under the Table I noise (0.1 mm) a single sample
#: makes each column of J_A(0) wrong by 10-30 %, which later drives J_A towards singularity
#: (``ptczd_cosim.controllers.interface``); every method gets the same probe
PROBE_WINDOW = 0.2
#: the paper's PTCZD parameter (Sec. IV-A-1)
P_PAPER = 0.9


@dataclass(frozen=True)
class Scenario:
    """One system to simulate.

    Parameters
    ----------
    name : str
        Scenario name (file names ``models/<name>.ssd``, ``fmus/<name>.ssp``).
    description : str
        One paragraph: what the paper's study is and what this run does.
    fmus : mapping
        Component name -> FMU name in the catalogue (:data:`ptczd_cosim.fmu.build.CATALOGUE`).
    wiring : tuple of (start component, start port, end component, end port)
        Vector ports connected element by element.
    parameters : mapping
        ``component.variable`` -> value (parameters, or start values of unconnected inputs).
    t_control : float
        Start of control = task time 0, s.
    duration : float
        Task length after ``t_control``, s.
    t_conv : float
        Predefined convergence time t_c of the controller, s.
    rates : mapping
        Component -> stepped every ``rate`` base steps (10 Hz control: 100).
    step : float
        Base communication step, s.
    robot : str
        A robot of :data:`~ptczd_cosim.plants.registry.ROBOTS` (which Python model draws it).
    method : str
        ``"ours"``, ``"oznd"`` or ``"akf"``.
    actuator_scale : tuple of float or None
        Plant units per controller unit of each actuator, written as the linear
        transformations of the SSP connections between controller and plant (``None``: 1).
        The model-free controller's pseudo-inverse is a minimum-norm solution in *its* units,
        so this is the one place where the user says how expensive each actuator's motion is.
    """

    name: str
    description: str
    fmus: Mapping[str, str]
    wiring: tuple[tuple[str, str, str, str], ...]
    parameters: Mapping[str, float]
    t_control: float
    duration: float
    t_conv: float
    rates: Mapping[str, int] = field(default_factory=dict)
    step: float = H
    robot: str = "cdr"
    method: str = "ours"
    actuator_scale: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        for name in ("t_control", "duration", "t_conv", "step"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"scenario {self.name!r}: {name} = {v!r}; expected > 0 s")
        for key, value in self.parameters.items():
            if "." not in key or not math.isfinite(float(value)):
                raise ValueError(
                    f"scenario {self.name!r}: parameter {key!r} = {value!r}; expected "
                    "'component.variable' with a finite value"
                )

    @property
    def stop_time(self) -> float:
        """End of the run, s (a whole number of base steps)."""
        n = round((self.t_control + self.duration) / self.step)
        return n * self.step

    def updated(self, values: Mapping[str, float], name: str | None = None) -> Scenario:
        """A copy with ``values`` (``component.variable`` -> value) merged into the parameters."""
        return replace(self, name=name or self.name, parameters={**self.parameters, **values})


def _vector(component: str, base: str, values: Sequence[float]) -> dict[str, float]:
    return {f"{component}.{base}[{i + 1}]": float(v) for i, v in enumerate(values)}


def _controller_parameters(method: str, t_conv: float, phi0, probe, h_ctrl: float,
                           probe_settle: float = PROBE_SETTLE) -> dict[str, float]:
    from .controllers.gains import DEFAULT_SIGMA_R, design_gains

    gains = design_gains(t_conv, h_ctrl, DEFAULT_SIGMA_R)
    own = {"ours": {"p": P_PAPER, **gains["ptczd"]}, "oznd": gains["oznd"],
           "akf": gains["akf"]}[method]
    out = {f"controller.{k}": float(v) for k, v in own.items()}
    out.update(_vector("controller", "phi0", phi0))
    out.update(_vector("controller", "probe_delta", np.broadcast_to(probe, (6,))))
    out["controller.probe_settle"] = probe_settle
    out["controller.probe_window"] = PROBE_WINDOW
    out["controller.actuator_feedback"] = 1.0
    return out


_CONTROLLER_FMU = {"ours": "ptczd_controller", "oznd": "oznd_controller",
                   "akf": "akf_controller"}


#: the two encoder blocks (sensor FMUs without noise) that pass the six actuators' rates and
#: accelerations to the controller through the same differentiators as the tip measurement
ENCODERS = ("enc_a", "enc_b")


def _closed_loop_wiring():
    """The project's closed loop, with the actuator rates routed through :data:`ENCODERS`.

    When the tip sensor estimates r_a_dot and r_a_ddot by its low-pass differentiators, those
    signals lag; the estimator compares them with J_A phi_dot, so phi_dot must be filtered the
    same way or the lag reads as a Jacobian error (a noisy CDR run with unfiltered encoder
    rates diverges, with filtered ones it tracks to 5e-5 m RMS). With the differentiators off
    the encoder blocks pass the plant's exact rates through unchanged.
    """
    from .master.wiring import CLOSED_LOOP_WIRING

    direct = {("plant", "phi_dot", "controller", "phi_a_dot"),
              ("plant", "phi_ddot", "controller", "phi_a_ddot")}
    wiring = [w for w in CLOSED_LOOP_WIRING if w not in direct]
    for k, enc in enumerate(ENCODERS):
        for i in (1, 2, 3):
            j = 3 * k + i
            wiring += [("plant", f"phi[{j}]", enc, f"r[{i}]"),
                       ("plant", f"phi_dot[{j}]", enc, f"r_dot[{i}]"),
                       ("plant", f"phi_ddot[{j}]", enc, f"r_ddot[{i}]"),
                       (enc, f"r_m_dot[{i}]", "controller", f"phi_a_dot[{j}]"),
                       (enc, f"r_m_ddot[{i}]", "controller", f"phi_a_ddot[{j}]")]
    return tuple(wiring)


def noise_parameters(sigma_r: float = 1e-4, seed: int = 1, omega_f: float = 30.0,
                     depth: float = 0.5, omega_mod: float = 2 * math.pi / 5) -> dict[str, float]:
    """Parameters of the noise-polluted variant (Table I): white position noise of standard
    deviation ``sigma_r`` (m) whose level varies slowly in time, ``sigma (1 + depth
    sin(omega_mod t))``; rates and accelerations of tip and actuators from the same low-pass
    differentiators (triple pole at ``omega_f`` rad/s)."""
    out = {"sensor.sigma_r": sigma_r, "sensor.noise_depth": depth,
           "sensor.noise_omega": omega_mod, "sensor.differentiator": 1.0,
           "sensor.omega_f": omega_f, "sensor.seed": float(seed)}
    for enc in ENCODERS:
        out.update({f"{enc}.differentiator": 1.0, f"{enc}.omega_f": omega_f})
    return out


def _base(name, description, robot, method, t_conv, phi0, probe, reference, duration,
          rate: int = 1, extra_fmus=None, extra_wiring=(), extra_parameters=None,
          actuator_scale=None, probe_settle: float = PROBE_SETTLE, step: float = H) -> Scenario:
    t_control = probing_duration(6, probe_settle)
    scale = np.ones(6) if actuator_scale is None else np.asarray(actuator_scale, float)
    params = {
        **_controller_parameters(method, t_conv, np.asarray(phi0) / scale,
                                 np.broadcast_to(probe, (6,)) / scale, step * rate, probe_settle),
        **_vector("plant", "phi0", phi0),
        "reference.t_start": t_control,
        **{f"reference.{k}": v for k, v in reference.items()},
        "sensor.sigma_r": 0.0, "sensor.sigma_r_dot": 0.0, "sensor.sigma_r_ddot": 0.0,
        "sensor.differentiator": 0.0,
        **{f"{enc}.{k}": 0.0 for enc in ENCODERS
           for k in ("sigma_r", "sigma_r_dot", "sigma_r_ddot", "differentiator")},
        **(extra_parameters or {}),
    }
    fmus = {"reference": "reference", "controller": _CONTROLLER_FMU[method],
            "plant": registry.robot(robot).fmu, "sensor": "sensor",
            **{enc: "sensor" for enc in ENCODERS}, **(extra_fmus or {})}
    return Scenario(
        name=name, description=description, fmus=fmus,
        wiring=_closed_loop_wiring() + tuple(extra_wiring), parameters=params,
        t_control=t_control, duration=duration, t_conv=t_conv,
        rates={"controller": rate} if rate != 1 else {}, robot=robot, method=method,
        actuator_scale=None if actuator_scale is None else tuple(float(v) for v in scale),
        step=step,
    )


def _lissajous(center) -> dict[str, float]:
    w = 2 * math.pi / 10.0
    return {"path": 2.0, **{f"center[{i + 1}]": float(c) for i, c in enumerate(center)},
            "lissajous_amplitude[1]": 0.03, "lissajous_amplitude[2]": 0.02,
            "lissajous_amplitude[3]": 0.0,
            "lissajous_omega[1]": w, "lissajous_omega[2]": 2 * w, "lissajous_omega[3]": 0.0,
            "lissajous_phase[1]": math.pi / 2, "lissajous_phase[2]": 0.0,
            "lissajous_phase[3]": 0.0}


def _circle(center, radius: float) -> dict[str, float]:
    return {"path": 1.0, **{f"center[{i + 1}]": float(c) for i, c in enumerate(center)},
            "circle_radius": radius, "circle_omega": 2 * math.pi / 10.0, "circle_tilt": 0.0,
            "circle_phase": 0.0}


def cdr_lissajous(method: str = "ours", t_conv: float = 1.0, name: str | None = None) -> Scenario:
    """The CDR Lissajous task of Sec. IV-A-2 (and Table I) for one of the three methods.

    The Lissajous curve ``x = c_x + 30 mm cos(w t)``, ``y = c_y + 20 mm sin(2 w t)``, ``z = c_z``
    (``w = 2 pi / 10 s``), centred 20 mm from the initial tip towards the robot's axis, starts
    36 mm from the initial tip; 10 s of tracking after probing.
    """
    r0 = registry.build_robot("cdr").tip(CDR_PHI0)
    center = r0 + np.array([0.0, -0.02, 0.0])
    return _base(
        name or ("cdr_lissajous" if method == "ours" else f"cdr_lissajous_{method}"),
        f"Two-segment CDR (PCC, motor PID tendons) tracks a Lissajous path for 10 s after "
        f"J_A(0) probing; t_c = {t_conv:g} s, p = {P_PAPER} ({method}); Sec. IV-A-2, Table I.",
        "cdr", method, t_conv, CDR_PHI0, CDR_PROBE, _lissajous(center), 10.0)


def _ctr_circle() -> Scenario:
    r0 = registry.build_robot("ctr").tip(CTR_PHI0)
    return _base(
        "ctr_circle",
        "Three-tube CTR (torsionally rigid constant curvature, motor PID rotations and "
        "translations) tracks a 15 mm circle for 10 s after J_A(0) probing; t_c = 1 s; "
        "Sec. IV-A-3.",
        "ctr", "ours", 1.0, CTR_PHI0, CTR_PROBE, _circle(r0 + [0.01, 0.0, 0.0], 0.015), 10.0,
        actuator_scale=CTR_SCALE)


def _point_base(robot: str) -> tuple[str, tuple[float, ...], object, tuple | None]:
    """Start, probe and actuator units of the point-to-point task on ``robot``."""
    if robot == "ctr":
        return "Three-tube CTR", CTR_PHI0, CTR_PROBE, CTR_SCALE
    return "Two-segment CDR (PCC, motor PID tendons)", CDR_PHI0, CDR_PROBE, None


def _start_tip(robot: str, model=None) -> np.ndarray:
    """Tip position at the start of the point-to-point task on ``robot``, m (``model``: the
    robot's model when built already)."""
    model = registry.build_robot(robot) if model is None else model
    return np.asarray(model.tip(_point_base(robot)[1]), float)


def point_scenario(robot: str, target: Sequence[float] | None = None,
                   name: str | None = None, method: str = "ours") -> Scenario:
    """The point-to-point task on ``robot`` (``"ctr"`` or ``"cdr"``): after J_A(0) probing the
    tip moves to ``target`` (m; default the start tip plus :data:`POINT_OFFSET`) and holds it,
    t_c = 5 s, 10 s; the controller's own defaults, estimator on (Sec. IV-A-3 shows it on the
    CTR). ``method`` (``"ours"``, ``"oznd"``, ``"akf"``) picks the controller; the baselines get
    ours' excitation at rest (``excite``, a parameter of the shared interface), so that every
    method sees the same signals."""
    if robot not in ("ctr", "cdr"):
        raise ValueError(f"robot = {robot!r}; expected 'ctr' or 'cdr'")
    if method not in _CONTROLLER_FMU:
        raise ValueError(f"method = {method!r}; expected one of {sorted(_CONTROLLER_FMU)}")
    return _point_scenario(robot, _start_tip(robot), target, name, method)


def _point_scenario(robot: str, r0: np.ndarray, target, name, method: str = "ours") -> Scenario:
    """:func:`point_scenario` from the start tip ``r0`` (m)."""
    from .controllers.ptczd import ControllerParams

    label, phi0, probe, scale = _point_base(robot)
    goal = r0 + np.asarray(POINT_OFFSET) if target is None else np.asarray(target, float)
    dist = 1e3 * float(np.linalg.norm(goal - r0))
    extra = {} if method == "ours" else {"controller.excite": ControllerParams.excite}
    return _base(
        name or (f"{robot}_point" if method == "ours" else f"{robot}_point_{method}"),
        f"{label} moves its tip to a point {dist:.0f} mm away and holds it, t_c = "
        f"{POINT_T_CONV:g} s, 10 s; estimator on throughout; Sec. IV-A-3"
        + ("." if method == "ours" else f" ({method}, with ours' excitation at rest)."),
        robot, method, POINT_T_CONV, phi0, probe,
        {"path": 0.0, **{f"center[{i + 1}]": float(c) for i, c in enumerate(goal)}}, 10.0,
        actuator_scale=scale, extra_parameters=extra)


@functools.cache
def point_targets(robot: str, count: int = 20, seed: int = 0,
                  distance: tuple[float, float] = POINT_DISTANCE,
                  max_draws: int = 2000) -> tuple[tuple[float, float, float], ...]:
    """``count`` seeded random point targets in the reachable workspace of ``robot``.

    Each draw is the start tip plus a direction uniform on the sphere times a distance uniform
    in ``distance`` (m); a draw is kept when :func:`check_path` holds for the point-to-point
    task to it (the IK solution reached from the start, inside the limits, away from
    singularity), else the next is drawn.

    Raises
    ------
    ModelError
        If fewer than ``count`` of ``max_draws`` draws are reachable.
    """
    if not (isinstance(count, int) and count >= 0):
        raise ValueError(f"count = {count!r}; expected an integer >= 0")
    if count == 0:
        return ()
    model = registry.build_robot(robot)
    r0 = _start_tip(robot, model)
    rng = np.random.default_rng(seed)
    out: list[tuple[float, float, float]] = []
    draws = _reachable_draws(robot, r0, rng, lambda: rng.uniform(*distance), model)
    for _ in range(max_draws):
        goal = next(draws)
        if goal is not None:
            out.append(goal)
            if len(out) == count:
                return tuple(out)
    raise ModelError(f"{robot}: only {len(out)} of {max_draws} random targets are reachable")


def _reachable_draws(robot: str, r0: np.ndarray, rng: np.random.Generator, distance, model):
    """Endless draws of a point target: the start tip ``r0`` plus a direction uniform on the
    sphere times ``distance()`` (m); yields the target when :func:`check_path` holds for the
    point-to-point task to it (on ``model``, the robot's built model), else None."""
    while True:
        u = rng.normal(size=3)
        goal = r0 + distance() * u / np.linalg.norm(u)
        ok = check_path(_point_scenario(robot, r0, goal, None), samples=2, model=model).holds
        yield tuple(float(c) for c in goal) if ok else None


@functools.cache
def start_error_targets(robot: str, distances: tuple[float, ...], seed: int = 0,
                        max_draws: int = 200) -> tuple[tuple[float, float, float], ...]:
    """One seeded random point target at each distance of ``distances`` (m) from the start tip
    of ``robot``: the draws of :func:`point_targets` (direction uniform on the sphere, kept
    when :func:`check_path` holds) with the distance given instead of drawn, so that the
    initial error e(0) of the point-to-point task takes exactly these values.

    Raises
    ------
    ModelError
        If no direction of ``max_draws`` draws is reachable at one of the distances.
    """
    bad = [d for d in distances if not (math.isfinite(d) and d > 0)]
    if bad:
        raise ValueError(f"distances {bad}; expected finite distances > 0 m")
    model = registry.build_robot(robot)
    r0 = _start_tip(robot, model)
    rng = np.random.default_rng(seed)
    out = []
    for d in distances:
        draws = _reachable_draws(robot, r0, rng, lambda d=d: d, model)
        goal = next((g for g, _ in zip(draws, range(max_draws), strict=False)
                     if g is not None), None)
        if goal is None:
            raise ModelError(f"{robot}: no reachable target {d:g} m from the start tip in "
                             f"{max_draws} draws")
        out.append(goal)
    return tuple(out)


#: robustness tests (Sec. IV-B-4): control at 10 Hz, t_c = 5 s. One solve of the rod costs
#: ~11 ms, so the Cosserat systems run on a 4 ms base step (the motor loops' RK4 with 10
#: sub-steps is stable up to 5 ms) and the controller every 25 steps.
ROBUST_STEP = 4e-3
ROBUST_RATE = 25
ROBUST_PROBE_SETTLE = 0.2  # two control periods per probing segment
#: the hanging load: a 20 g mass at the tip plus the robot's own weight (gravity on), N and kg
LOAD_MASS = 0.02
#: the push on the robot's body: 0.2 N along +x at the end of the first segment, task time
#: 25 s to 30 s, with 0.5 s raised-cosine ramps
PUSH_FORCE = (0.2, 0.0, 0.0)
PUSH_AT = 0.2
PUSH_WINDOW = (25.0, 30.0)


#: Cosserat CDR start: the PCC start plus 0.4 mm common-mode pull on each segment's tendons,
#: which tensions every tendon (2.7 .. 8 N; unloaded). A slack tendon has no effect until it
#: is pulled taut, and the jump in the Jacobian when it does upsets every estimator.
COSSERAT_PHI0 = tuple(v + 4e-4 for v in CDR_PHI0)


#: at 10 Hz the actuators move in steps between control instants; as in the paper's
#: experiments, tip and actuator rates come from low-pass differentiators (triple pole at
#: 10 rad/s, tip and encoders alike). With the plant's exact instantaneous rates the estimator
#: of eq. (15) diverges within 2 s (the sampled accelerations of the step responses).
ROBUST_OMEGA_F = 10.0


def _filtered(omega_f: float) -> dict[str, float]:
    out = {"sensor.differentiator": 1.0, "sensor.omega_f": omega_f}
    for enc in ENCODERS:
        out.update({f"{enc}.differentiator": 1.0, f"{enc}.omega_f": omega_f})
    return out


def _cosserat_circle(name: str, description: str, extra_parameters, extra_fmus=None,
                     extra_wiring=(), duration: float = 20.0) -> Scenario:
    r0 = registry.build_robot("cdr_cosserat").tip(COSSERAT_PHI0)
    # the sensors differentiate the measured tip, so the plant's r_a_ddot goes unused and its
    # second-derivative term need not be evaluated in every step (see build_cdr_cosserat)
    extra_parameters = {**_filtered(ROBUST_OMEGA_F), "plant.rate_curvature": 0.0,
                        **extra_parameters}
    return _base(name, description, "cdr_cosserat", "ours", 5.0, COSSERAT_PHI0, CDR_PROBE,
                 _circle(r0 + [0.0, -0.01, 0.0], 0.015), duration, rate=ROBUST_RATE,
                 extra_fmus=extra_fmus, extra_wiring=extra_wiring,
                 extra_parameters=extra_parameters, probe_settle=ROBUST_PROBE_SETTLE,
                 step=ROBUST_STEP)


def _cdr_load() -> Scenario:
    return _cosserat_circle(
        "cdr_load",
        "Cosserat-rod CDR (Rucker and Webster 2011) carries its own weight and a 20 g mass "
        "hung from the tip while tracking a 15 mm circle for 20 s; control at 10 Hz, t_c = 5 s; "
        "Sec. IV-B-4, Fig. 16.",
        {"plant.gravity": 1.0, "plant.m_load": LOAD_MASS})


def _cdr_push() -> Scenario:
    t_control = probing_duration(6, ROBUST_PROBE_SETTLE)
    return _cosserat_circle(
        "cdr_push",
        "Cosserat-rod CDR tracks a 15 mm circle for 40 s and is pushed on its body (0.2 N at "
        "s = 0.2 m) for 25 s < t < 30 s of task time; control at 10 Hz, t_c = 5 s; "
        "Sec. IV-B-4, Fig. 17.",
        {"disturbance.t_on": t_control + PUSH_WINDOW[0],
         "disturbance.t_off": t_control + PUSH_WINDOW[1], "disturbance.t_ramp": 0.5,
         **{f"disturbance.force[{i + 1}]": f for i, f in enumerate(PUSH_FORCE)},
         "plant.s_push": PUSH_AT},
        extra_fmus={"disturbance": "disturbance"},
        extra_wiring=(("disturbance", "f", "plant", "f_push"),), duration=40.0)


# ------------------------------------------------------------- the compliant CTR (issue 27)
# The torsionally compliant CTR (``ctr_cosserat_plant``, :mod:`ptczd_cosim.plants.ctr_cosserat`)
# runs the rigid CTR's model-free controller unchanged (eq. 15 / eq. 20, the probe of J_A(0),
# the same actuator units) on a 10 ms step with control at 100 Hz: one solve of the rod costs
# about a millisecond of generated C. Its start has one equilibrium (docs/guide/ctr_torsion.rst);
# the rigid CTR's start (precurved overlap of tubes 1 and 2: 40 mm) has three. Paths are
# checked by check_stable_path: check_path on the compliant model, with the equilibrium branch
# followed along the way (no fold, no jump, rcond >= 0.01).
#: start of the compliant CTR tasks: alpha (rad), beta (m); the rigid CTR's rotations with the
#: tubes translated so that the precurved parts of tubes 1 and 2 overlap by 14 mm (against
#: 40 mm at the rigid start): one equilibrium at four rotations of tube 1 (24 Newton starts
#: each), rcond 0.1; a turn of tube 1 by more than about 60 degrees would fold the branch (the
#: stability map), so the paths are checked along their way (check_stable_path)
CTR_COSSERAT_PHI0 = (0.0, -2.0, 2.3, -0.18, -0.17, -0.06)
#: communication step of the compliant tasks, s; the controller steps every step (100 Hz)
COMPLIANT_STEP = 0.01
#: low-pass differentiators of tip and encoder rates, rad/s (triple pole): the plant's
#: ``r_a_ddot`` leaves out the second-derivative term, so the loop reads the measured tip's.
#: Measured on the circle (band 1e-3 e(0) = 20 um): exact plant rates diverge (e_max 30 mm);
#: 15 rad/s never settles (e_max 65 um after t_c), 50 rad/s settles at 0.68 s (e_max 15 um),
#: 80 rad/s at 0.70 s (e_max 7.9 um); the point tasks settle at 3.5 s with any of them
COMPLIANT_OMEGA_F = 80.0
#: tip force of the load case, N (base frame): 2 g hung from the tip with gravity along -x
TIP_LOAD = (-0.0196, 0.0, 0.0)
#: the compliant scenarios (``models/<name>.ssd``)
COMPLIANT_SCENARIOS = ("ctr_cosserat_circle", "ctr_cosserat_point", "ctr_cosserat_load")


def _compliant_start_tip(tip_force=None) -> np.ndarray:
    """The compliant CTR's tip at :data:`CTR_COSSERAT_PHI0` under ``tip_force`` (N), m."""
    if tip_force is None:
        return np.asarray(registry.build_robot("ctr_cosserat").tip(CTR_COSSERAT_PHI0), float)
    from .plants.ctr_cosserat import build_ctr_cosserat_model

    return build_ctr_cosserat_model().solution(CTR_COSSERAT_PHI0, tip_force).r_tip


def _compliant_task(name, description, t_conv, reference, duration, tip_force=None):
    extra = {"sensor.differentiator": 1.0, "sensor.omega_f": COMPLIANT_OMEGA_F}
    for enc in ENCODERS:
        extra.update({f"{enc}.differentiator": 1.0, f"{enc}.omega_f": COMPLIANT_OMEGA_F})
    extra.update(_vector("plant", "f_tip", tip_force or (0.0, 0.0, 0.0)))
    return _base(name, description, "ctr_cosserat", "ours", t_conv, CTR_COSSERAT_PHI0,
                 CTR_PROBE, reference, duration, extra_parameters=extra,
                 actuator_scale=CTR_SCALE, step=COMPLIANT_STEP)


def ctr_cosserat_circle():
    """The rigid CTR's circle task (10 s, t_c = 1 s) on the compliant robot, radius 10 mm
    (with 15 mm the IK of the path passes the Jacobian's smallest singular value 0.04)."""
    r0 = _compliant_start_tip()
    return _compliant_task(
        "ctr_cosserat_circle",
        "Three-tube CTR, bending-torsion Cosserat model (Rucker, Jones and Webster 2010; the "
        "tubes twist, snapping reported), motor PID rotations and translations, tracks a 10 mm "
        "circle for 10 s after J_A(0) probing; control at 100 Hz, t_c = 1 s; the model-free "
        "controller of the rigid CTR's ctr_circle, unchanged.",
        1.0, _circle(r0 + [0.01, 0.0, 0.0], 0.01), 10.0)


def _compliant_point(name, description, tip_force):
    goal = _compliant_start_tip(tip_force) + np.asarray(POINT_OFFSET)
    reference = {"path": 0.0, **{f"center[{i + 1}]": float(c) for i, c in enumerate(goal)}}
    return _compliant_task(name, description, POINT_T_CONV, reference, 10.0, tip_force)


def ctr_cosserat_point():
    """The rigid CTR's point task (21 mm, t_c = 5 s, 10 s) on the compliant robot."""
    return _compliant_point(
        "ctr_cosserat_point",
        "Three-tube CTR, bending-torsion Cosserat model, moves its tip to a point 21 mm away "
        "and holds it, t_c = 5 s, 10 s; control at 100 Hz; estimator on throughout.", None)


def ctr_cosserat_load():
    """:func:`ctr_cosserat_point` with :data:`TIP_LOAD` on the tip throughout (probing too);
    the target is 21 mm from the loaded start tip."""
    return _compliant_point(
        "ctr_cosserat_load",
        "Three-tube CTR, bending-torsion Cosserat model, carries 2 g hung from its tip "
        f"({TIP_LOAD[0]:g} N along x, probing too) while it moves its tip to a point 21 mm "
        "away and holds it, t_c = 5 s, 10 s; control at 100 Hz; estimator on throughout.",
        TIP_LOAD)


def _tip_force_of(sc) -> np.ndarray:
    """The constant tip force of a compliant scenario, N (zeros when none is set)."""
    return np.array([float(sc.parameters.get(f"plant.f_tip[{i + 1}]", 0.0)) for i in range(3)])


def check_stable_path(sc, samples: int = 100, min_sigma: float = 0.1):
    """:func:`~ptczd_cosim.scenarios.check_path` on the compliant CTR under the scenario's tip
    force, with the equilibrium branch followed along the solutions.

    The inverse kinematics is solved at ``samples`` points of the path (and at the start) by
    the same full minimum-norm Newton steps as ``check_path``, each rod solve warm-started
    from the last; the branch is then followed along the actuations found
    (:func:`~ptczd_cosim.plants.ctr_stability.follow_branch`). It holds when every point is
    solved to 1e-9 m inside the limits and constraints, with the Jacobian's smallest singular
    value at least ``min_sigma`` (plant units, as ``check_path``) and the branch
    free of folds and jumps.
    """
    from .plants.ctr_cosserat import build_ctr_cosserat_model
    from .plants.ctr_stability import follow_branch

    plant = registry.build_robot(sc.robot)
    model = build_ctr_cosserat_model(plant.params)
    force = _tip_force_of(sc)
    targets, phi = _path_targets(sc, samples)
    lo, hi = np.array(plant.actuator_lower), np.array(plant.actuator_upper)
    sol = model.solution(phi, force)
    worst, smin, margin, phis = 0.0, math.inf, math.inf, [phi.copy()]
    for target in targets:
        for _ in range(50):
            res = target - sol.r_tip
            if np.linalg.norm(res) <= 1e-12:
                break
            phi = phi + np.linalg.pinv(sol.jacobian) @ res
            sol = model.solution(phi, force, sol.z)
        worst = max(worst, float(np.linalg.norm(target - sol.r_tip)))
        smin = min(smin, float(np.linalg.svd(sol.jacobian, compute_uv=False)[-1]))
        m = float(min(np.min(phi - lo), np.min(hi - phi)))
        m = min(m, float(np.min(np.asarray(plant.constraint(phi)))))
        margin = min(margin, m)
        phis.append(phi.copy())
    # the branch is followed in steps of at most 0.02 rad or 2 mm between the solutions
    scale = np.ones(6) if sc.actuator_scale is None else np.asarray(sc.actuator_scale)
    path = [phis[0]]
    for a, b in zip(phis[:-1], phis[1:], strict=True):
        parts = max(1, int(np.ceil(np.max(np.abs(b - a) / scale) / 0.02)))
        path += [a + (b - a) * (k + 1) / parts for k in range(parts)]
    branch = follow_branch(model, np.asarray(path), force)
    holds = worst <= 1e-9 and smin >= min_sigma and margin >= 0 and branch.holds
    detail = (f"{samples} points: worst IK residual {worst:.2e} m, smallest singular value "
              f"{smin:.3f}, smallest limit/constraint margin {margin:.4g}; branch: "
              f"{branch.detail}")
    return PathCheck(holds, worst, smin, margin, detail)


#: PCR start: chamber gauge pressures (Pa), segment by segment: every chamber near half range
#: (so each can rise and fall), the first segment bent towards -x, the second back (an S);
#: the pneumatic robot is not singular when straight (its segments extend), the bend only
#: makes the start general
PCR_PHI0 = (60e3, 45e3, 45e3, 40e3, 55e3, 55e3)
#: the controller commands the pressures in bar (plant Pa per controller unit): in Pa the
#: Jacobian's singular values are ~1e-6 m/Pa, its manipulability ~1e-19, far below the IK
#: guard's threshold (``manip_min = 1e-9``), which would then damp the pseudo-inverse of eq. (20)
#: (seen: the tip stalls 1 mm from a target along the elongation direction); in bar they are
#: 0.11, 0.11 and 0.015 m/bar
PCR_SCALE = (1e5,) * 6
PCR_PROBE = 500.0  #: probing increment of a chamber, Pa (0.5 mm of tip motion)
#: a probe settles through the pressure loop (2 % in 0.1 s) and the 4.1 Hz, 0.3-damped shape
#: mode (envelope exp(-zeta omega t), 2 % after 4 / (zeta omega) = 0.52 s), s
PCR_PROBE_SETTLE = 0.6
#: t_c of the PCR tasks: the plant answers a command through the pressure loop and the shape
#: mode, together about 0.2 s of lag and 0.5 s of ringing; t_c = 2 s is four times the ringing
PCR_T_CONV = 2.0
#: the shape lags the pressures (r_a_dot = J G(s) phi_dot with the 4.1 Hz shape mode G), which
#: eq. (15) reads as a Jacobian error; tip and encoder rates from the same low-pass
#: differentiators (triple pole at 7 rad/s, well below the 26 rad/s mode, where G ~ 1) keep
#: that error small. With the plant's exact rates the estimator diverges in both tasks (seen:
#: J_A error 1e4 before the state went non-finite); with 10 rad/s the point task settles by
#: 3.8 s, not by t_c = 2 s
PCR_OMEGA_F = 7.0
#: Lissajous period of the PCR path, s: four times the CDR's. The plant's lag (pressure loop
#: ~10 ms, shape mode 2 zeta / omega = 23 ms) leaves a tracking error of about a tau / nu at
#: path acceleration a: with a period of 10 s it stayed at 0.1-0.4 mm, with 20 s at 10-50 um,
#: with 30 s below 19 um (e_RMSE 8.7e-6 m), above 1e-3 of e(0) = 12 mm at times; 40 s halves it
PCR_PERIOD = 40.0


def _pcr_lissajous() -> Scenario:
    r0 = registry.build_robot("pcr").tip(PCR_PHI0)
    center = r0 + np.array([0.0, -0.007, 0.0])
    w = 2 * math.pi / PCR_PERIOD
    reference = {**_lissajous(center), "lissajous_amplitude[1]": 0.01,
                 "lissajous_amplitude[2]": 0.007, "lissajous_omega[1]": w,
                 "lissajous_omega[2]": 2 * w}
    return _base(
        "pcr_lissajous",
        f"Two-segment pneumatic continuum robot (constant curvature, second-order shape "
        f"dynamics, valve-and-chamber pressure PID loops) tracks a 10 x 7 mm Lissajous path "
        f"of period {PCR_PERIOD:g} s for {PCR_PERIOD:g} s after J_A(0) probing; t_c = "
        f"{PCR_T_CONV:g} s, p = {P_PAPER}; the paper's named future work.",
        "pcr", "ours", PCR_T_CONV, PCR_PHI0, PCR_PROBE, reference, PCR_PERIOD,
        actuator_scale=PCR_SCALE, probe_settle=PCR_PROBE_SETTLE,
        extra_parameters=_filtered(PCR_OMEGA_F))


def _pcr_point() -> Scenario:
    r0 = registry.build_robot("pcr").tip(PCR_PHI0)
    target = r0 + np.array([-0.006, 0.008, -0.004])
    return _base(
        "pcr_point",
        f"Two-segment pneumatic continuum robot moves its tip to a point 11 mm away and holds "
        f"it, t_c = {PCR_T_CONV:g} s, 10 s; the paper's named future work.",
        "pcr", "ours", PCR_T_CONV, PCR_PHI0, PCR_PROBE,
        {"path": 0.0, **{f"center[{i + 1}]": float(c) for i, c in enumerate(target)}}, 10.0,
        actuator_scale=PCR_SCALE, probe_settle=PCR_PROBE_SETTLE,
        extra_parameters=_filtered(PCR_OMEGA_F))


#: name -> builder of each system in ``models/``; a builder evaluates only its own robot model
_BUILDERS: dict[str, Callable[[], Scenario]] = {
    "cdr_lissajous": lambda: cdr_lissajous("ours"),
    "cdr_lissajous_oznd": lambda: cdr_lissajous("oznd"),
    "cdr_lissajous_akf": lambda: cdr_lissajous("akf"),
    "ctr_circle": _ctr_circle,
    "ctr_point": lambda: point_scenario("ctr"),
    "cdr_point": lambda: point_scenario("cdr"),
    "ctr_point_oznd": lambda: point_scenario("ctr", method="oznd"),
    "ctr_point_akf": lambda: point_scenario("ctr", method="akf"),
    "cdr_point_oznd": lambda: point_scenario("cdr", method="oznd"),
    "cdr_point_akf": lambda: point_scenario("cdr", method="akf"),
    "cdr_load": _cdr_load,
    "cdr_push": _cdr_push,
    "pcr_lissajous": _pcr_lissajous,
    "pcr_point": _pcr_point,
    "ctr_cosserat_circle": ctr_cosserat_circle,
    "ctr_cosserat_point": ctr_cosserat_point,
    "ctr_cosserat_load": ctr_cosserat_load,
}
#: the name of every system in ``models/``
SCENARIO_NAMES: tuple[str, ...] = tuple(sorted(_BUILDERS))
#: the scenarios of the paper's Section IV that ``ptczd-cosim paper`` runs one by one
PAPER_SCENARIOS = ("cdr_lissajous", "ctr_circle", "ctr_point", "cdr_point", "pcr_lissajous",
                   "pcr_point")
#: the robustness tests on the Cosserat-rod CDR (slow: ~11 ms per rod solve)
ROBUSTNESS_SCENARIOS = ("cdr_load", "cdr_push")


@functools.cache
def scenario(name: str) -> Scenario:
    """The scenario called ``name``, built on first call (ValueError listing the known ones
    otherwise)."""
    if name not in _BUILDERS:
        raise ValueError(f"no scenario {name!r}; known: {list(SCENARIO_NAMES)}")
    return _BUILDERS[name]()


def scenario_annotation(sc: Scenario) -> ScenarioAnnotation:
    """What the studies read of ``sc`` at run time, as the SSD's scenario annotation.

    The push window is in task time, s: the disturbance block's ``t_on`` and ``t_off`` (model
    time) minus ``t_control``.
    """
    from .ssp import ScenarioAnnotation

    p = sc.parameters
    window = None
    if "disturbance.t_on" in p:
        window = (p["disturbance.t_on"] - sc.t_control, p["disturbance.t_off"] - sc.t_control)
    return ScenarioAnnotation(robot=sc.robot, method=sc.method, t_control=sc.t_control,
                              duration=sc.duration, t_conv=sc.t_conv,
                              actuator_scale=sc.actuator_scale, push_window=window)


# ------------------------------------------------------------------------------ SSP files
def system_structure(sc: Scenario, fmu_dir: str | Path = "fmus", source_prefix: str = "../fmus/"):
    """The SSP system structure of ``sc`` (building missing FMUs into ``fmu_dir``).

    Returns ``(structure, fmus)`` where the components' sources are ``source_prefix +
    <fmu>.fmu`` and ``fmus`` maps each source to its file.
    """
    from .fmu.build import ensure_fmu
    from .master.wiring import compose
    from .ssp import DefaultExperiment, ParameterBinding, ParameterSet, SystemStructure

    # a co-simulation needs the Co-Simulation interface only
    paths = {comp: ensure_fmu(fmu, fmu_dir, model_exchange=False).path
             for comp, fmu in sc.fmus.items()}
    structure, _ = compose(
        sc.name, paths, sc.wiring, experiment=DefaultExperiment(
            0.0, sc.stop_time, sc.step, "gauss-seidel"),
        rates=sc.rates, require_inputs=False)
    comps = tuple(replace(c, source=f"{source_prefix}{Path(paths[c.name]).name}")
                  for c in structure.components)
    connections = structure.connections
    if sc.actuator_scale is not None:
        connections = tuple(_scaled(c, sc.actuator_scale) for c in connections)
    binding = ParameterBinding(ParameterSet(sc.name, dict(sc.parameters)),
                               source=f"{sc.name}.ssv")
    structure = SystemStructure(
        sc.name, comps, connections, parameter_bindings=(binding,),
        default_experiment=structure.default_experiment, description=sc.description,
        scenario=scenario_annotation(sc))
    return structure, {c.source: paths[c.name] for c in comps}


def _scaled(con, scale):
    """The connection with the actuator unit conversion between controller and plant."""
    import re

    m = re.match(r"^(phi_cmd|phi_a|phi_a_dot|phi_a_ddot)\[(\d+)\]$", con.end_connector)
    if m is None:
        return con
    k = scale[int(m.group(2)) - 1]
    if k == 1.0:
        return con
    if con.start_element == "controller" and con.end_element == "plant":
        return replace(con, factor=k)
    if con.end_element == "controller":  # plant or encoder -> controller
        return replace(con, factor=1.0 / k)
    return con


def write_models(models_dir: str | Path = "models", fmu_dir: str | Path = "fmus",
                 names: Sequence[str] | None = None) -> list[Path]:
    """Write ``models/<name>.ssd`` and ``models/<name>.ssv`` for every scenario (or ``names``),
    building missing FMUs into ``fmu_dir``; returns the ``.ssd`` paths."""
    from .ssp import write_ssd

    models_dir = Path(models_dir)
    models_dir.mkdir(parents=True, exist_ok=True)
    rel = Path("..") / Path(fmu_dir).name
    out = []
    for name in names or SCENARIO_NAMES:
        structure, _ = system_structure(scenario(name), fmu_dir, f"{rel.as_posix()}/")
        out.append(write_ssd(structure, models_dir / f"{name}.ssd"))
    return out


@dataclass(frozen=True)
class PackResult:
    """What :func:`pack_scenario` did.

    Attributes
    ----------
    name : str
        Scenario name.
    path : pathlib.Path
        ``<fmu_dir>/<name>.ssp``.
    packed : bool
        False when the archive on disk already held exactly this content.
    content_hash : str
        SHA-256 of the archive's system structure, parameter sets and FMUs (kept as the zip
        comment, which is how an unchanged archive is recognised).
    """

    name: str
    path: Path
    packed: bool
    content_hash: str


def pack_scenario(name: str, models_dir: str | Path = "models", fmu_dir: str | Path = "fmus",
                  *, ensure: bool = True, force: bool = False) -> PackResult:
    """Pack ``models/<name>.ssd`` with its parameter values and FMUs into ``fmus/<name>.ssp``.

    The archive runs as it is in this package's master, in libcosim and in fmpy:

    * ``SystemStructure.ssd`` with sources ``resources/<fmu>.fmu`` and the parameter values
      bound on the components, ``parameters/<component>.ssv``
      (:func:`~ptczd_cosim.ssp.with_component_bindings`, the form libcosim applies), and the
      OSP fixed-step annotation that gives libcosim the base step;
    * ``<name>.ssv``, the same values under component-qualified names, bound nowhere: the
      parameter set fmpy's ``simulate_ssp(..., parameter_set=...)`` takes.

    Written to a temporary name and renamed (mode 0644), so a partial archive never stands
    under the final name; an archive whose zip comment is the content hash of what would be
    written is left alone (unless ``force``).

    Parameters
    ----------
    ensure : bool
        Build missing or stale FMUs first (:func:`~ptczd_cosim.fmu.build.ensure_fmu`); False:
        take ``<fmu_dir>/<fmu>.fmu`` as they are (just built by ``ptczd-cosim build``).
    force : bool
        Write the archive even when it is unchanged.
    """
    import hashlib
    import zipfile

    from .fmu.build import ensure_fmu
    from .ssp import (
        qualified_parameter_set,
        read_ssd,
        ssd_to_string,
        with_component_bindings,
        write_ssp,
    )

    ssd = Path(models_dir) / f"{name}.ssd"
    if not ssd.exists():
        raise ModelError(f"{ssd}: no such scenario file; scenarios are {list(SCENARIO_NAMES)}")
    structure = read_ssd(ssd)
    fmu_dir = Path(fmu_dir)
    fmus, comps = {}, []
    for c in structure.components:
        fmu_name = Path(c.source).stem
        path = (ensure_fmu(fmu_name, fmu_dir, model_exchange=False).path if ensure
                else fmu_dir / f"{fmu_name}.fmu")
        if not path.exists():
            raise ModelError(f"{path}: no such FMU; build it with `ptczd-cosim build`")
        comps.append(replace(c, source=f"resources/{path.name}"))
        fmus[f"resources/{path.name}"] = path
    packed = with_component_bindings(replace(structure, components=tuple(comps)))
    qualified = {f"{name}.ssv": qualified_parameter_set(structure)}
    digest = hashlib.sha256(ssd_to_string(packed))
    for ps in (*qualified.values(), *(b.parameters for c in packed.components
                                      for b in c.parameter_bindings)):
        digest.update(repr(sorted(ps.values.items())).encode())
    for source in sorted(fmus):
        digest.update(source.encode() + fmus[source].read_bytes())
    content = digest.hexdigest()
    target = fmu_dir / f"{name}.ssp"
    if not force and target.exists():
        try:
            with zipfile.ZipFile(target) as zf:
                if zf.comment.decode("ascii", "replace") == content:
                    return PackResult(name, target, False, content)
        except zipfile.BadZipFile:
            pass
    atomic_write(target, lambda tmp: write_ssp(packed, tmp, fmus, qualified, content),
                 suffix=".ssp")
    return PackResult(name, target, True, content)


# ------------------------------------------------------------------------------ workspace
@dataclass(frozen=True)
class PathCheck:
    """Result of :func:`check_path`: whether the path is reachable with margin.

    Attributes
    ----------
    holds : bool
        Every sample solved (residual <= 1e-9 m) inside the actuator limits and constraints
        with the Jacobian's smallest singular value >= ``min_sigma``.
    worst_residual : float
        Largest inverse-kinematics residual, m.
    min_singular_value : float
        Smallest singular value of the exact Jacobian along the path.
    min_constraint_margin : float
        Smallest margin to an actuator limit or constraint (actuator units or m).
    """

    holds: bool
    worst_residual: float
    min_singular_value: float
    min_constraint_margin: float
    detail: str


def _path_targets(sc: Scenario, samples: int) -> tuple[list[np.ndarray], np.ndarray]:
    """The reference's positions at ``samples`` times of the task (m) and the start ``phi0``."""
    from .blocks.reference import build_reference

    ref = build_reference()
    over = {k.split(".", 1)[1]: v for k, v in sc.parameters.items() if k.startswith("reference.")}
    pr = ref.parameter_vector(over)
    ts = over["t_start"] + np.linspace(0.0, sc.duration, samples)
    none = np.zeros(0)
    targets = [np.asarray(ref.output(t, none, none, pr), float).ravel()[:3] for t in ts]
    return targets, np.array([sc.parameters[f"plant.phi0[{i + 1}]"] for i in range(6)])


def check_path(sc: Scenario, samples: int = 400, min_sigma: float = 0.1,
               model=None) -> PathCheck:
    """Check that the reference path of ``sc`` lies in the robot's reachable workspace.

    Independently of the controller under test: the exact kinematics and Jacobian (CasADi AD)
    are used to solve the inverse kinematics at ``samples`` points along the path (and at the
    start point), each by Newton iterations from the previous solution with the full
    (undamped) minimum-norm step ``phi += pinv(J) (r_target - r(phi))`` -- the same redundancy
    resolution as the pseudo-inverse laws, so the configurations found are the ones the
    controllers head for. The check holds when every point is solved to
    1e-9 m inside the actuator limits (and the CTR's translation constraints) with the
    Jacobian's smallest singular value at least ``min_sigma``. On the compliant CTR (robot
    ``ctr_cosserat``) it is :func:`check_stable_path` with at most 100 samples. ``model``: the
    robot's model (:func:`~ptczd_cosim.plants.registry.build_robot` of ``sc.robot``) when the
    caller has built it already (building the CDR's motor loops takes about a second).
    """
    if sc.robot == "ctr_cosserat":  # IK on the compliant model, and its branch followed
        return check_stable_path(sc, min(samples, 100), min_sigma)
    model = registry.build_robot(sc.robot) if model is None else model
    targets, phi = _path_targets(sc, samples)
    lo, hi = np.array(model.actuator_lower), np.array(model.actuator_upper)
    worst, smin, margin = 0.0, math.inf, math.inf
    for target in targets:
        for _ in range(50):
            r = np.asarray(model.kinematics(phi), float).ravel()
            J = np.asarray(model.jacobian(phi), float)
            res = target - r
            if np.linalg.norm(res) <= 1e-12:
                break
            phi = phi + np.linalg.pinv(J) @ res
        res_norm = float(np.linalg.norm(target - np.asarray(model.kinematics(phi)).ravel()))
        worst = max(worst, res_norm)
        smin = min(smin, float(np.linalg.svd(np.asarray(model.jacobian(phi)),
                                             compute_uv=False)[-1]))
        m = float(min(np.min(phi - lo), np.min(hi - phi)))
        if model.constraint is not None:
            m = min(m, float(np.min(np.asarray(model.constraint(phi)))))
        margin = min(margin, m)
    holds = worst <= 1e-9 and smin >= min_sigma and margin >= 0
    detail = (f"{samples} points: worst IK residual {worst:.2e} m, smallest singular value "
              f"{smin:.3f}, smallest limit/constraint margin {margin:.4g}")
    return PathCheck(holds, worst, smin, margin, detail)


# ------------------------------------------------------------------------------ command line
def main(argv: Sequence[str] | None = None) -> int:
    """``python -m ptczd_cosim.scenarios``: regenerate ``models/`` (exit status 0)."""
    parser = argparse.ArgumentParser(
        prog="python -m ptczd_cosim.scenarios",
        description="Write models/<name>.ssd and .ssv of the paper's scenarios (FMUs missing "
        "from --fmu-dir are built first).")
    parser.add_argument("names", nargs="*", metavar="NAME",
                        help=f"scenarios to write (default: all of {', '.join(SCENARIO_NAMES)})")
    parser.add_argument("--models", default="models", help="output folder (default models)")
    parser.add_argument("--fmu-dir", default="fmus", help="folder of the FMUs (default fmus)")
    args = parser.parse_args(argv)
    unknown = sorted(set(args.names) - set(SCENARIO_NAMES))
    if unknown:
        parser.error(f"unknown scenarios {unknown}; known: {list(SCENARIO_NAMES)}")
    for path in write_models(args.models, args.fmu_dir, args.names or None):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
