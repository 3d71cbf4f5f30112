"""What is recorded must not change what is simulated."""

import numpy as np

from ptczd_cosim.master import simulate


def test_recording_a_subset_simulates_the_same_system(project_models):
    """The controller's e and epsilon outputs depend directly on its inputs; whether they are
    recorded must not change the Gauss-Seidel order (it once did, shifting the plant by a
    step)."""
    ssd = project_models / "cdr_lissajous.ssd"
    full = simulate(ssd, stop_time=2.0)
    subset = ["reference.r_d[1]", "plant.r_a[1]", "controller.phi[1]"]
    part = simulate(ssd, stop_time=2.0, record=subset)
    assert full.metadata["order"] == part.metadata["order"]
    for name in subset:
        np.testing.assert_array_equal(full[name], part[name])
