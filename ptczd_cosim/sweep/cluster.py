"""Running a sweep on a Dask cluster: the worker plugin that holds each worker's
:class:`~ptczd_cosim.sweep.workers.SystemCache`, the local or remote client, and the submission
of the pending runs."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Sequence

from .runs import RunSpec
from .workers import SystemCache, execute_run

__all__ = ["PLUGIN_NAME", "prepare_client", "cluster_client", "run_distributed", "run_on_worker"]

PLUGIN_NAME = "ptczd-cosim-loaded-systems"


def _worker_plugin():
    from distributed import WorkerPlugin

    class LoadedSystemsPlugin(WorkerPlugin):
        """Holds a worker's :class:`SystemCache`; closes it when the worker stops."""

        name = PLUGIN_NAME

        def setup(self, worker) -> None:
            self.cache = SystemCache()

        def teardown(self, worker) -> None:
            self.cache.close()

    return LoadedSystemsPlugin()


def _worker_cache() -> SystemCache:
    from distributed import get_worker

    return get_worker().plugins[PLUGIN_NAME].cache


def run_on_worker(run: RunSpec) -> dict[str, object]:
    """:func:`~ptczd_cosim.sweep.workers.execute_run` with the worker's cache (a Dask task)."""
    return execute_run(run, _worker_cache())


@contextlib.contextmanager
def cluster_client(workers: int, scheduler: str | None):
    """A client of the cluster at ``scheduler``, or of a new local cluster of ``workers``
    single-threaded processes (closed on exit)."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        with Client(scheduler) as client:
            yield client
        return
    if workers < 1:
        raise ValueError(f"workers = {workers}; a local cluster needs >= 1")
    with (
        LocalCluster(
            n_workers=int(workers), threads_per_worker=1, processes=True, dashboard_address=":0"
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


def prepare_client(client) -> None:
    """Install the loaded-system cache on every worker of ``client`` (idempotent)."""
    if not all(client.run(_has_plugin).values()):
        client.register_plugin(_worker_plugin(), name=PLUGIN_NAME)


def _has_plugin(dask_worker) -> bool:
    return PLUGIN_NAME in dask_worker.plugins


def run_distributed(client, pending: Sequence[RunSpec], finish) -> None:
    """Submit ``pending`` to ``client``; ``finish(run, record)`` as each one ends."""
    from distributed import as_completed

    prepare_client(client)
    by_key = {}
    futures = []
    for run in pending:
        fut = client.submit(
            run_on_worker, run, key=f"ptczd-run-{run.run_id}-{time.time_ns()}", pure=False
        )
        by_key[fut.key] = run
        futures.append(fut)
    try:
        for fut in as_completed(futures):
            run = by_key[fut.key]
            try:
                res = fut.result()
            except Exception as exc:  # the worker died or the task could not run
                res = {
                    "status": "failed",
                    "error": f"{type(exc).__name__}: {exc}",
                    "metrics": None,
                    "result": None,
                }
            finish(run, res)
    finally:
        for fut in futures:
            fut.cancel()
