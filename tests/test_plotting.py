"""The paper's scenario figures (:mod:`ptczd_cosim.plotting`): drawn from a run's recorded
signals, and reused by a rerun only while the signals, the scenario and the code are those they
were drawn from."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from ptczd_cosim import plotting

N = 400  # samples: 0.4 s at 1 ms


def _run(tmp_path, scale: float = 1.0):
    t = 1e-3 * np.arange(N)
    sig = {"time": t}
    for i in range(1, 4):
        sig[f"reference.r_d[{i}]"] = 0.01 * np.sin(t + i)
        sig[f"plant.r_a[{i}]"] = 0.01 * np.sin(t + i) + scale * 1e-4 * np.exp(-t)
        for j in range(1, 7):
            sig[f"plant.J[{i},{j}]"] = np.full(N, 0.1 * i + 0.01 * j)
            sig[f"controller.J_A[{i},{j}]"] = np.full(N, 0.1 * i + 0.011 * j)
    for j in range(1, 7):
        sig[f"plant.phi[{j}]"] = 1e-3 * j * t
        sig[f"controller.phi[{j}]"] = 1e-3 * j * t
    (tmp_path / "runs").mkdir(exist_ok=True)
    np.savez(tmp_path / "runs" / "demo.npz", **sig)
    outcome = SimpleNamespace(key="demo", scenario="demo", group="scenario",
                              signals="demo.npz", t_conv_design=0.2)
    # robot "none": no robot model, so no backbone is drawn
    sc = SimpleNamespace(t_control=0.1, robot="none", t_conv=0.2, actuator_scale=None)
    return outcome, sc


def test_a_rerun_reuses_the_figures_of_the_same_signals_and_redraws_after_a_change(
        tmp_path, monkeypatch):
    outcome, sc = _run(tmp_path)
    files = plotting._scenario_figures(tmp_path, outcome, sc)
    assert files and all((tmp_path / f).stat().st_size > 0 for f in files)
    drawn = []
    real = plotting._draw_scenario_figures
    monkeypatch.setattr(plotting, "_draw_scenario_figures",
                        lambda *a: drawn.append(a) or real(*a))
    assert plotting._scenario_figures(tmp_path, outcome, sc) == files and drawn == []
    # other signals (the same run recorded again with another result): drawn anew
    outcome, sc = _run(tmp_path, scale=2.0)
    assert plotting._scenario_figures(tmp_path, outcome, sc) == files and len(drawn) == 1
    # a figure file gone: drawn anew
    (tmp_path / files[0]).unlink()
    assert plotting._scenario_figures(tmp_path, outcome, sc) == files and len(drawn) == 2
    assert (tmp_path / files[0]).is_file()
    # another scenario description (here its t_c): drawn anew
    sc.t_conv = 0.3
    plotting._scenario_figures(tmp_path, outcome, sc)
    assert len(drawn) == 3


def test_a_damaged_stamp_is_redrawn_over(tmp_path, monkeypatch):
    outcome, sc = _run(tmp_path)
    files = plotting._scenario_figures(tmp_path, outcome, sc)
    drawn = []
    real = plotting._draw_scenario_figures
    monkeypatch.setattr(plotting, "_draw_scenario_figures",
                        lambda *a: drawn.append(a) or real(*a))
    for k, damage in enumerate(["{not json", '{"stamp": 1}', '["x"]'], start=1):
        (tmp_path / "figures" / plotting.STAMPS / "demo.json").write_text(damage)
        assert plotting._scenario_figures(tmp_path, outcome, sc) == files and len(drawn) == k
