"""Where a sweep's runs execute: a process's cache of loaded systems (:class:`SystemCache`)
and one run (:func:`execute_run`)."""

from __future__ import annotations

import os
import time
import traceback
from collections import OrderedDict
from collections.abc import Mapping
from pathlib import Path

from ..errors import PtczdError
from .runs import RunSpec
from .spec import METRICS

__all__ = ["SystemCache", "execute_run", "CACHE_SIZE"]

#: loaded systems (masters) a worker keeps (least recently used ones are closed)
CACHE_SIZE = 4


class SystemCache:
    """Loaded systems of one process, keyed by SSD path, FMU hashes and recorded variables.

    At most :data:`CACHE_SIZE` are kept (the least recently used is closed).
    """

    def __init__(self, size: int = CACHE_SIZE) -> None:
        self.size = int(size)
        self._systems: OrderedDict[tuple, object] = OrderedDict()

    def get(self, system: str, fmu_key: str, record: tuple[str, ...],
            fmu_dir: str | None = None):
        """The loaded system of ``system`` (an SSD path), its FMUs from ``fmu_dir`` by file
        name when given (:func:`ptczd_cosim.study.with_fmus_from`)."""
        from ..master.simulation import Master
        from ..ssp import read_ssd
        from ..study import with_fmus_from

        key = (system, fmu_key, record)
        if key in self._systems:
            self._systems.move_to_end(key)
            return self._systems[key]
        source: object = system
        base = Path(system).parent
        if fmu_dir is not None:
            source = with_fmus_from(read_ssd(system), base, fmu_dir)
        loaded = Master(source, base=base if fmu_dir is not None else None,
                        record=record).__enter__()
        self._systems[key] = loaded
        while len(self._systems) > self.size:
            _, old = self._systems.popitem(last=False)
            old.close()
        return loaded

    def drop(self, system: str, fmu_key: str, record: tuple[str, ...]) -> None:
        loaded = self._systems.pop((system, fmu_key, record), None)
        if loaded is not None:
            loaded.close()

    def close(self) -> None:
        while self._systems:
            _, loaded = self._systems.popitem()
            loaded.close()


def execute_run(run: RunSpec, cache: SystemCache) -> dict[str, object]:
    """Run one :class:`RunSpec` with the loaded systems of ``cache`` (in a Dask worker:
    :func:`~ptczd_cosim.sweep.cluster.run_on_worker`).

    Returns a record: ``status`` ("completed", "stopped": the co-simulation stopped early,
    "failed": an exception or the metrics could not be computed), ``error``, ``metrics``,
    ``result`` (the :class:`~ptczd_cosim.results.SimulationResult`, only for ``output="npz"``),
    ``seconds``, ``pid`` and ``worker_runs`` (runs of the loaded system so far).
    """
    from ..study import result_metrics

    t_start = time.perf_counter()
    out: dict[str, object] = {
        "status": "failed",
        "error": None,
        "metrics": None,
        "result": None,
        "pid": os.getpid(),
        "worker_runs": 0,
    }
    try:
        loaded = cache.get(run.system, run.fmu_key, run.record, run.fmu_dir)
        result = loaded.run(run.parameters, run.stop_time)
        out["worker_runs"] = loaded.runs
        if run.output == "npz":
            out["result"] = result
        if not result.completed:
            out["status"], out["error"] = "stopped", result.reason
        else:
            values = result.metadata["parameters"]
            t_conv = (run.t_conv if isinstance(run.t_conv, float)
                      else _lookup(values, run.t_conv))
            try:
                m = result_metrics(result, run.t_control, t_conv)
            except ValueError as exc:
                out["error"] = f"metrics: {exc}"
            else:
                out["status"] = "completed"
                out["metrics"] = {k: getattr(m, k) for k in METRICS}
    except Exception as exc:  # recorded with its traceback, the sweep goes on
        out["error"] = f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=8)}"
        cache.drop(run.system, run.fmu_key, run.record)
    out["seconds"] = time.perf_counter() - t_start
    return out


def _lookup(values: Mapping[str, Mapping[str, float]], name: str) -> float:
    comp, _, var = name.partition(".")
    try:
        return float(values[comp][var])
    except KeyError:
        raise PtczdError(
            f"metric setting: {name} has no value in the system's parameters"
        ) from None
