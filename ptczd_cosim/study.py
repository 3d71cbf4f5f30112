"""The study layer shared by the paper (:mod:`ptczd_cosim.paper`) and the sweeps
(:mod:`ptczd_cosim.sweep`): where the scenario files are, what identifies a run, where its
results are kept, and the metrics of a finished run.

* :func:`models_dir` finds the scenario files (``models/``) of the installed package, or of the
  checkout it is imported from;
* :func:`system_inputs` and :func:`digest`: a run is identified by a hash of everything that
  determines its result (the bytes of the SSD and its SSV files, each FMU's source hash, and
  what the caller adds: parameter values, stop time, recorded variables, ...);
* :class:`RunStore`: one JSON record and an optional NPZ of recorded signals per run, written
  atomically (:func:`ptczd_cosim._io.atomic_write`), the NPZ first and the JSON last, so a run
  counts as done exactly when its JSON names the same identity (an interrupted study resumes);
* :func:`result_metrics`: tracking error, convergence time, Jacobian error and push phases of
  one :class:`~ptczd_cosim.results.SimulationResult`, with the scenario's facts from its
  :class:`~ptczd_cosim.ssp.ScenarioInfo`.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ._io import atomic_write
from .errors import ModelError

if TYPE_CHECKING:  # pragma: no cover
    from .results import SimulationResult
    from .ssp import SystemStructure

__all__ = [
    "models_dir",
    "model_path",
    "sha256",
    "digest",
    "system_inputs",
    "with_fmus_from",
    "RunStore",
    "RunMetrics",
    "result_metrics",
    "push_phases",
    "REFERENCE_SIGNALS",
    "TIP_SIGNALS",
    "METRIC_SIGNALS",
    "jacobian_signals",
    "ESTIMATOR_SIGNAL",
]

#: the desired tip position r_d (m), recorded for the metrics
REFERENCE_SIGNALS = tuple(f"reference.r_d[{i}]" for i in (1, 2, 3))
#: the actual tip position r_a (m), recorded for the metrics
TIP_SIGNALS = tuple(f"plant.r_a[{i}]" for i in (1, 2, 3))
#: recorded for the tracking metrics: reference and actual tip positions
METRIC_SIGNALS = REFERENCE_SIGNALS + TIP_SIGNALS


#: the controller's per-step record of whether its estimator applied its update (1) or a guard
#: held J_A (0)
ESTIMATOR_SIGNAL = "controller.estimator_active"


def jacobian_signals(n: int = 6) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Names of the plant's exact Jacobian J and the controller's estimate J_A (3 x ``n``,
    row by row), recorded for the Jacobian error."""
    pairs = [(i, j) for i in (1, 2, 3) for j in range(1, n + 1)]
    return (tuple(f"plant.J[{i},{j}]" for i, j in pairs),
            tuple(f"controller.J_A[{i},{j}]" for i, j in pairs))


# ---------------------------------------------------------------------------------- models
def models_dir() -> Path:
    """The folder of the scenario files (``<name>.ssd``, ``<name>.ssv``, ``sweeps/``).

    In an installed package they are the package data ``ptczd_cosim/models/``; imported from a
    checkout, the checkout's top-level ``models/`` (which the wheel ships as that package data).

    Raises
    ------
    ModelError
        If neither exists.
    """
    spec = importlib.util.find_spec("ptczd_cosim.models")
    if spec is not None and spec.submodule_search_locations:
        for loc in spec.submodule_search_locations:
            if Path(loc).is_dir():
                return Path(loc)
    checkout = Path(__file__).resolve().parents[1] / "models"
    if checkout.is_dir():
        return checkout
    raise ModelError("no scenario files: neither the package data ptczd_cosim/models nor a "
                     f"checkout's {checkout} exists")


def model_path(name: str, folder: str | Path | None = None) -> Path:
    """The ``.ssd`` of the scenario ``name`` in ``folder`` (default :func:`models_dir`)."""
    path = Path(models_dir() if folder is None else folder) / f"{name}.ssd"
    if not path.exists():
        known = sorted(p.stem for p in path.parent.glob("*.ssd"))
        raise ModelError(f"{path}: no such scenario file; scenarios there: {known}")
    return path


# ---------------------------------------------------------------------------------- identity
def sha256(data: bytes) -> str:
    """Hex SHA-256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def digest(identity: Mapping[str, object]) -> str:
    """Hex SHA-256 of the canonical JSON of ``identity`` (keys sorted)."""
    return sha256(json.dumps(identity, sort_keys=True).encode())


def with_fmus_from(structure: SystemStructure, base: str | Path,
                   fmu_dir: str | Path | None = None) -> SystemStructure:
    """``structure`` with every component's source an absolute path: ``fmu_dir / <file name>``
    (the FMUs built there, e.g. by ``ptczd-cosim build``), or where the source points relative
    to ``base`` (the SSD's folder) when ``fmu_dir`` is None.

    The scenario files of an installed package point at ``../fmus/`` beside themselves, where
    no FMUs are; ``fmu_dir`` says where they are instead.
    """
    folder = None if fmu_dir is None else Path(fmu_dir).resolve()
    comps = tuple(
        replace(c, source=str(folder / Path(c.source).name if folder is not None
                              else (Path(base) / c.source).resolve()))
        for c in structure.components)
    return replace(structure, components=comps)


def system_inputs(ssd: str | Path, fmu_dir: str | Path | None = None
                  ) -> tuple[SystemStructure, dict[str, str], dict[str, str]]:
    """The structure of a system, the hashes of its SSD/SSV files and of its FMUs.

    Parameters
    ----------
    ssd : path-like
        The ``.ssd`` file.
    fmu_dir : path-like, optional
        Take the FMUs from this folder (by file name) instead of where the SSD points
        (:func:`with_fmus_from`).

    Returns
    -------
    structure : SystemStructure
        With absolute component sources.
    files : dict
        File name (relative to the SSD) -> SHA-256 of its bytes.
    fmus : dict
        Component -> the FMU's source hash from its folder's build manifest (the FMU file's
        SHA-256 when the manifest has no entry).

    Raises
    ------
    ValueError
        If the SSD or an FMU does not exist.
    """
    from .master.description import file_sha256
    from .ssp import read_ssd

    ssd = Path(ssd)
    if not ssd.exists():
        raise ValueError(f"{ssd}: no such scenario file (is the scenario name right?)")
    structure = with_fmus_from(read_ssd(ssd), ssd.parent, fmu_dir)
    files = {ssd.name: sha256(ssd.read_bytes())}
    bindings = list(structure.parameter_bindings)
    for c in structure.components:
        bindings.extend(c.parameter_bindings)
    for b in bindings:
        if b.source:
            files[b.source] = sha256((ssd.parent / b.source).read_bytes())
    manifests: dict[Path, dict] = {}
    fmus = {}
    for c in structure.components:
        path = Path(c.source)
        if path.parent not in manifests:
            m = path.parent / "manifest.json"
            manifests[path.parent] = json.loads(m.read_text()) if m.exists() else {}
        entry = manifests[path.parent].get(path.stem, {})
        if not path.exists():
            raise ValueError(f"{path}: no such FMU (run `ptczd-cosim build`)")
        fmus[c.name] = str(entry.get("source_hash") or file_sha256(path))
    return structure, files, fmus


# ---------------------------------------------------------------------------------- store
class RunStore:
    """The result files of a study: ``<folder>/<key>.json`` and ``<folder>/<key>.npz``.

    Parameters
    ----------
    folder : path-like
        Created if missing.
    id_field : str
        The record's field that holds the run's identity (a hash of its inputs).
    npz_field : str
        The record's field that names its NPZ file (None or absent: no signals kept).
    """

    def __init__(self, folder: str | Path, id_field: str = "run_id",
                 npz_field: str = "npz") -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.id_field = id_field
        self.npz_field = npz_field

    def path(self, key: str, ext: str) -> Path:
        """``<folder>/<key>.<ext>``."""
        return self.folder / f"{key}.{ext}"

    def clear_stale(self) -> None:
        """Remove temporary files left by writers that were interrupted."""
        for stale in self.folder.glob(".*.tmp*"):
            stale.unlink()

    def load(self, key: str, identity: str) -> dict | None:
        """The stored record of run ``key`` if it is complete and has ``identity``, else None
        (missing, half written, made from other inputs, or its NPZ is missing)."""
        path = self.path(key, "json")
        if not path.exists():
            return None
        try:
            rec = json.loads(path.read_text())
        except (OSError, ValueError):
            return None
        if not isinstance(rec, dict) or rec.get(self.id_field) != identity:
            return None
        npz = rec.get(self.npz_field)
        if npz and not (self.folder / npz).exists():
            return None
        return rec

    def save(self, key: str, record: Mapping[str, object],
             write_npz: Callable[[Path], object] | None = None) -> dict:
        """Write a run's files: ``write_npz(path)`` (when given) into ``<key>.npz``, then the
        JSON ``record``, each atomically. ``record`` must name the NPZ in ``npz_field`` when
        ``write_npz`` is given. Returns the record."""
        if write_npz is not None:
            atomic_write(self.path(key, "npz"), write_npz, ".npz")
        text = json.dumps(dict(record), indent=1, allow_nan=True)
        atomic_write(self.path(key, "json"), lambda p: Path(p).write_text(text), ".json")
        return dict(record)


# ---------------------------------------------------------------------------------- metrics
@dataclass(frozen=True)
class RunMetrics:
    """Metrics of one finished run.

    Attributes
    ----------
    e0 : float
        Tracking error ||r_d - r_a|| at task time 0, m.
    e_rmse, e_max : float
        RMS and largest error over task time >= t_c (the steady state), m.
    t_conv : float
        Measured convergence time (:func:`~ptczd_cosim.metrics.convergence_time`), s.
    t_conv_design : float
        The design convergence time t_c of eq. (8), s.
    t_conv_abs : float
        Measured convergence time to the absolute band
        :data:`~ptczd_cosim.metrics.CONVERGED_ABS` (10 um), s.
    jacobian_error_median : float
        Median over task time >= 0 of ||J_A - J||_F / ||J||_F (NaN when J, J_A were not
        recorded).
    phases : mapping
        Largest error before, during and after a push (:func:`push_phases`), m; empty without
        a push.
    estimator_active_fraction : float
        Fraction of the control steps (task time > 0) in which the estimator applied its
        update (:data:`ESTIMATOR_SIGNAL`; NaN when not recorded).
    jacobian_rel_err_start, jacobian_rel_err_end : float
        ``||J_A - J||_F / ||J||_F`` at the first control step (task time 0) and at the end,
        with J in the controller's actuator units (its columns times ``actuator_scale``).
    """

    e0: float
    e_rmse: float
    e_max: float
    t_conv: float
    t_conv_design: float
    jacobian_error_median: float = math.nan
    phases: Mapping[str, float] = field(default_factory=dict)
    estimator_active_fraction: float = math.nan
    jacobian_rel_err_start: float = math.nan
    jacobian_rel_err_end: float = math.nan
    t_conv_abs: float = math.nan


def push_phases(tau, e, window: tuple[float, float], t_conv: float) -> dict[str, float]:
    """Largest error before, during and after a push.

    Before = [t_c, t_on), during = [t_on, t_off), after = [t_off + t_c, end] (recovered within
    the predefined time); ``tau`` task time in s, ``e`` error norm in m, ``window`` (t_on,
    t_off) in task time, s. NaN for a phase without samples.
    """
    on, off = window
    out = {}
    for name, sel in (("before_max", (tau >= t_conv) & (tau < on)),
                      ("during_max", (tau >= on) & (tau < off)),
                      ("after_max", tau >= off + t_conv)):
        out[name] = float(np.max(e[sel])) if np.any(sel) else float("nan")
    return out


def result_metrics(result: SimulationResult, t_control: float, t_conv: float,
                   actuator_scale: tuple[float, ...] | None = None,
                   push_window: tuple[float, float] | None = None) -> RunMetrics:
    """The metrics of one run from its recorded signals.

    Parameters
    ----------
    result : SimulationResult
        With :data:`METRIC_SIGNALS` recorded (and :func:`jacobian_signals` for the Jacobian
        error).
    t_control : float
        Start of control = task time 0, s (:attr:`~ptczd_cosim.ssp.ScenarioInfo.t_control`).
    t_conv : float
        Design convergence time t_c, s: the steady state starts there.
    actuator_scale : tuple of float, optional
        Plant units per controller unit of each actuator: J_A is in controller units, so its
        columns are divided by these before the comparison with J.
    push_window : (float, float), optional
        Task-time window of a push, s (:func:`push_phases`).

    Raises
    ------
    ValueError
        If the run has no sample in the steady state or its error is not finite.
    """
    from .metrics import error_norm, jacobian_error, tracking_metrics

    tau = result.time - t_control
    rd = np.stack([result.data[n] for n in REFERENCE_SIGNALS], axis=1)
    ra = np.stack([result.data[n] for n in TIP_SIGNALS], axis=1)
    m = tracking_metrics(tau, rd, ra, t_conv)
    jerr = j_start = j_end = active = math.nan
    j_names, ja_names = jacobian_signals()
    recorded = set(result.data.dtype.names)
    if recorded.issuperset(j_names) and recorded.issuperset(ja_names):
        scale = np.tile(np.asarray(actuator_scale or np.ones(6)), 3)
        J = np.stack([result.data[n] for n in j_names], 1)
        JA = np.stack([result.data[n] for n in ja_names], 1)
        task = tau >= 0
        jerr = float(np.median(jacobian_error(JA[task] / scale, J[task])))
        in_ctrl = jacobian_error(JA[task], J[task] * scale)  # controller units
        j_start, j_end = float(in_ctrl[0]), float(in_ctrl[-1])
    if ESTIMATOR_SIGNAL in recorded:
        active = float(np.mean(result.data[ESTIMATOR_SIGNAL][tau > 0]))
    phases = {}
    if push_window is not None:
        phases = push_phases(tau, error_norm(rd, ra), push_window, t_conv)
    return RunMetrics(m.e0, m.e_rmse, m.e_max, m.t_conv, m.t_conv_design, jerr, phases,
                      active, j_start, j_end, m.t_conv_abs)
