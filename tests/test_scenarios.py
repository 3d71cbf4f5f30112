"""The scenarios in models/: up to date with their generator, paths inside the workspace, and a
short point-to-point run converging before its t_c."""

from pathlib import Path

import numpy as np
import pytest

from ptczd_cosim import metrics, scenarios
from ptczd_cosim.master import simulate

REPO = Path(__file__).resolve().parents[1]


def test_models_are_what_the_generator_writes(tmp_path, fmu_dir):
    """models/*.ssd and *.ssv are the source of truth; they must be the generator's output
    (regenerate with ``python -c "from ptczd_cosim.scenarios import write_models;
    write_models()"`` after changing a scenario)."""
    out = tmp_path / "models"
    written = scenarios.write_models(out, fmu_dir)
    assert {p.stem for p in written} == {p.stem for p in (REPO / "models").glob("*.ssd")}
    for p in written:
        for suffix in (".ssd", ".ssv"):
            mine = (out / p.stem).with_suffix(suffix).read_bytes()
            theirs = (REPO / "models" / p.stem).with_suffix(suffix).read_bytes()
            assert mine == theirs, f"models/{p.stem}{suffix} is out of date"


@pytest.mark.parametrize("name", ["cdr_lissajous", "ctr_circle", "ctr_point"])
def test_paths_lie_in_the_reachable_workspace(name):
    check = scenarios.check_path(scenarios.scenario(name))
    assert check.holds, check.detail
    # well clear of the singular configurations the pseudo-inverse laws would be driven into
    assert check.min_singular_value > 0.3


def test_bad_names_and_parameters():
    with pytest.raises(ValueError, match="no scenario 'nope'; known:"):
        scenarios.scenario("nope")
    sc = scenarios.scenario("cdr_lissajous")
    with pytest.raises(ValueError, match="expected 'component.variable'"):
        sc.updated({"t_conv": 1.0})


def test_ctr_point_with_a_short_t_conv_converges_before_it(project_models):
    """The 5 s task is too long for the default suite; with t_c = 1 s (nu_s = 1) the same
    system must still settle before t_c."""
    sc = scenarios.scenario("ctr_point")
    res = simulate(project_models / "ctr_point.ssd", stop_time=sc.t_control + 2.0,
                   parameters={"controller.t_conv": 1.0, "controller.nu_s": 1.0})
    assert res.completed, res.reason
    tau = res.time - sc.t_control
    rd = np.stack([res[f"reference.r_d[{i}]"] for i in (1, 2, 3)], axis=1)
    ra = np.stack([res[f"plant.r_a[{i}]"] for i in (1, 2, 3)], axis=1)
    m = metrics.tracking_metrics(tau, rd, ra, 1.0)
    assert m.e0 > 0.01
    assert m.t_conv <= 1.1, m
