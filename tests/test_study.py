"""The study layer shared by the paper and the sweeps: where the models are, run identity, the
run store (resume, half-written records, missing NPZ) and the metrics of a result."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from ptczd_cosim.metrics import tracking_metrics
from ptczd_cosim.study import (
    RunStore,
    digest,
    model_path,
    models_dir,
    push_phases,
    system_inputs,
)


def test_models_dir_holds_every_scenario_and_the_sweep_specs():
    folder = models_dir()
    assert (folder / "cdr_lissajous.ssd").exists() and (folder / "sweeps").is_dir()
    assert model_path("ctr_point") == folder / "ctr_point.ssd"
    with pytest.raises(Exception, match="no such scenario file"):
        model_path("nope")


def test_identity_follows_the_inputs(project_models):
    _, files, fmus = system_inputs(project_models / "cdr_lissajous.ssd")
    assert set(files) == {"cdr_lissajous.ssd", "cdr_lissajous.ssv"}
    assert set(fmus) >= {"controller", "plant", "reference", "sensor"}
    a = digest({"files": files, "fmus": fmus, "p": repr(0.9)})
    assert a == digest({"p": repr(0.9), "fmus": fmus, "files": files})  # key order is no input
    assert a != digest({"files": files, "fmus": fmus, "p": repr(0.8)})


def test_store_resumes_only_complete_records_of_the_same_inputs(tmp_path):
    store = RunStore(tmp_path / "runs")
    rec = {"run_id": "abc", "npz": "k.npz", "e_rmse": math.nan}
    store.save("k", rec, lambda p: np.savez(p, x=np.arange(3.0)))
    back = store.load("k", "abc")
    assert back["npz"] == "k.npz" and math.isnan(back["e_rmse"])
    assert store.load("k", "other") is None  # made from other inputs
    (tmp_path / "runs" / "k.npz").unlink()
    assert store.load("k", "abc") is None  # its signals are gone
    store.save("m", {"run_id": "x", "npz": None})
    path = store.path("m", "json")
    path.write_text(path.read_text()[:10])  # as if a writer had not been atomic
    assert store.load("m", "x") is None
    (tmp_path / "runs" / ".m.json.1.tmp").write_text("{")
    store.clear_stale()
    assert not list((tmp_path / "runs").glob(".*tmp*"))
    assert json.loads(store.path("k", "json").read_text())["run_id"] == "abc"


def test_push_phases_split_the_error_at_the_window():
    tau = np.linspace(0.0, 10.0, 1001)
    e = np.where((tau >= 4.0) & (tau < 6.0), 1.0, 0.1) * (1 + 0 * tau)
    e[tau >= 7.0] = 0.01
    ph = push_phases(tau, e, (4.0, 6.0), 1.0)
    assert ph == {"before_max": 0.1, "during_max": 1.0, "after_max": 0.01}
    # a window after the end: no samples after it
    assert math.isnan(push_phases(tau, e, (9.5, 9.9), 1.0)["after_max"])


def test_metrics_of_a_result_are_the_tracking_metrics():
    from ptczd_cosim.results import SimulationResult
    from ptczd_cosim.study import METRIC_SIGNALS, result_metrics

    t = np.arange(0, 3001) * 1e-3
    names = list(METRIC_SIGNALS)
    data = np.zeros(t.size, dtype=[("time", float)] + [(n, float) for n in names])
    data["time"] = t
    data["plant.r_a[1]"] = 0.01 * np.exp(-5 * np.maximum(t - 1.0, 0.0))
    res = SimulationResult(data)
    m = result_metrics(res, 1.0, 1.0)
    rd = np.zeros((t.size, 3))
    ra = np.stack([data[n] for n in names[3:]], axis=1)
    ref = tracking_metrics(t - 1.0, rd, ra, 1.0)
    assert (m.e0, m.e_rmse, m.e_max, m.t_conv, m.t_conv_design) == (
        ref.e0, ref.e_rmse, ref.e_max, ref.t_conv, ref.t_conv_design)
    assert math.isnan(m.jacobian_error_median) and m.phases == {}


def test_fmus_can_come_from_another_folder(tmp_path, project_models):
    """Installed scenario files point at ../fmus beside themselves; the studies take the FMUs
    from the folder they were built into, with the same identity when they are the same."""
    import shutil

    ssd = project_models / "ctr_point.ssd"
    structure, files, fmus = system_inputs(ssd)
    for c in structure.components:
        shutil.copy(c.source, tmp_path / Path(c.source).name)
    manifest = Path(structure.components[0].source).parent / "manifest.json"
    if manifest.exists():
        shutil.copy(manifest, tmp_path / "manifest.json")
    moved, files2, fmus2 = system_inputs(ssd, tmp_path)
    assert {Path(c.source).parent for c in moved.components} == {tmp_path.resolve()}
    assert (files2, fmus2) == (files, fmus)
    with pytest.raises(ValueError, match="no such FMU"):
        system_inputs(ssd, tmp_path / "empty")
