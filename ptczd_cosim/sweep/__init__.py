"""Parameter sweeps and Monte Carlo studies of a scenario, in-process or on a Dask cluster.

A :class:`SweepSpec` names a scenario (``models/<scenario>.ssd`` with its parameter set, the
source of truth) and the parameters to vary:

* ``grid``: axes of values; every combination is run (a Cartesian product, in axis order);
* ``cases``: explicit points whose values vary together (a target's three coordinates), each
  combined with every grid point;
* ``random``: parameters drawn from a :class:`Sample` distribution (uniform, normal, or integers
  such as noise seeds), ``samples`` draws from ``numpy.random.default_rng(seed)``. The draws are
  made once and combined with every grid point, so draw ``k`` is the same at every grid point
  (common random numbers: differences between grid points are not masked by sampling noise);
* ``fixed``: values set in every run;
* ``derived``: values computed from the others by an arithmetic expression, such as
  ``"controller.nu_s" = "1 / controller.t_conv"`` (Tan, Yu and Huang, Sec. III-D, set the
  estimator's speed of eq. 15 to ``nu_s >= 1/t_c``).

Each run is identified by a hash of everything that determines its result: the bytes of the
SSD and its SSV files, each FMU's source hash from the build manifest (its file's SHA-256 when
the manifest has no entry), the parameter values, the stop time, the recorded variables and the
metric settings (:func:`ptczd_cosim.study.system_inputs`). The metrics' task time 0 is the
scenario's start of control, read from its SSD (:class:`~ptczd_cosim.ssp.ScenarioInfo`). Its
results go to ``<out>/runs/<run_id>.json`` (status, error, metrics, parameters) and, with
``output = "npz"``, ``<out>/runs/<run_id>.npz`` (the recorded signals); every file is written
to a temporary name and moved into place with :func:`os.replace`, the JSON last, so a run
counts as done exactly when its JSON exists. Running the same sweep into the same folder again
skips the runs that are done (an interrupted sweep resumes); failed runs are recorded with
their error and not repeated. ``<out>/summary.csv`` (and ``summary.parquet`` when
pyarrow is installed) lists every run with its swept values and metrics.

One module per job: :mod:`.spec` (what to run), :mod:`.expressions` (derived values),
:mod:`.runs` (the runs and their identity), :mod:`.store` (run files and summary),
:mod:`.workers` (one run, the loaded-system cache), :mod:`.cluster` (Dask), :mod:`.plot` and
:mod:`.execute` (:func:`run_sweep`); :mod:`.cli` is ``ptczd-cosim sweep``.

Execution: ``workers=0`` runs in this process; otherwise on a Dask ``LocalCluster`` of
``workers`` single-threaded processes (the default), or on the existing cluster at
``scheduler``. Each worker loads a system's FMUs once (:class:`~ptczd_cosim.master.simulation.
Master`, cached by the SSD path and FMU hashes) and resets them between runs. With an
external cluster the SSD and FMU paths must exist on the workers as on the client.
"""

from ..study import METRIC_SIGNALS
from .execute import SweepResult, run_sweep
from .expressions import evaluate_expression
from .plot import plot_summary
from .runs import RUN_FORMAT, RunSpec, plan_runs
from .spec import (
    DEFAULT_MODELS_DIR,
    DISTRIBUTIONS,
    METRICS,
    Sample,
    SweepSpec,
    load_spec,
    spec_from_mapping,
)
from .store import read_records
from .workers import CACHE_SIZE, SystemCache, execute_run

__all__ = [
    "Sample",
    "SweepSpec",
    "RunSpec",
    "SweepResult",
    "load_spec",
    "spec_from_mapping",
    "plan_runs",
    "run_sweep",
    "read_records",
    "plot_summary",
    "evaluate_expression",
    "SystemCache",
    "execute_run",
    "METRICS",
    "METRIC_SIGNALS",
    "DISTRIBUTIONS",
    "DEFAULT_MODELS_DIR",
    "RUN_FORMAT",
    "CACHE_SIZE",
]
