"""The rigid-vs-compliant CTR table of the report: tip distances from recorded signals."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np

from ptczd_cosim.plants.ctr import build_ctr
from ptczd_cosim.report_compliant import compliant_ctr_lines, rigid_tip_distance

REPO = Path(__file__).resolve().parents[1]
PHIS = np.array([(0.0, -2.0, 2.3, -0.18, -0.17, -0.06), (0.1, -1.9, 2.2, -0.17, -0.16, -0.05),
                 (0.2, -1.8, 2.1, -0.16, -0.15, -0.04)])
OFFSET = np.array([0.0, 1e-3, 0.0])  #: a known tip offset from the rigid model, m


def _signals():
    tips = np.array([np.asarray(build_ctr().tip(p), float) for p in PHIS]) + OFFSET
    sig = {"time": np.array([0.0, 1.0, 2.0])}
    sig.update({f"plant.phi[{i + 1}]": PHIS[:, i] for i in range(6)})
    sig.update({f"plant.r_a[{i + 1}]": tips[:, i] for i in range(3)})
    return sig


def test_rigid_tip_distance_is_the_offset_from_the_rigid_tip_over_the_task():
    d = rigid_tip_distance(_signals(), t_control=0.5)  # the first sample is before the task
    assert d.shape == (2,)
    assert np.allclose(d, 1e-3, rtol=0, atol=1e-12)  # the same arcs, round-off only


def test_table_has_a_row_per_ctr_run_with_the_compliant_tip_distance(tmp_path):
    np.savez(tmp_path / "c.npz", **_signals())
    common = dict(group="scenario", t_conv_design=5.0, t_conv=3.5, e_rmse=3e-6, e_max=7e-6,
                  jacobian_error_median=0.3, jacobian_rel_err_end=0.25)
    outcomes = [SimpleNamespace(scenario="ctr_cosserat_point", signals="c.npz", **common),
                SimpleNamespace(scenario="ctr_point", signals=None, **common),
                SimpleNamespace(scenario="cdr_point", signals=None, **common)]
    lines = compliant_ctr_lines(outcomes, REPO / "models", tmp_path)
    rows = [line for line in lines if line.startswith("| ctr")]
    assert [r.split(" | ")[1] for r in rows] == ["ctr_point", "ctr_cosserat_point"]
    assert rows[0].endswith("| - |") and rows[1].endswith("| 1.0 / 1.0 |")
    assert "| 0.700 |" in rows[1]
    assert compliant_ctr_lines(outcomes[2:], REPO / "models", tmp_path) == []
