"""Regenerate the compliant CTR's stability map of ``ctr_torsion.rst``.

Writes ``ctr_stability_map.csv`` (overlap m, beta_3 m, stable 0/1, smallest rcond),
``ctr_stability_configurations.csv`` (the named starts: branch held over a full turn of
tube 1, smallest rcond) and ``ctr_stability_map.png`` next to this file.

Run: ``python docs/guide/ctr_stability_map.py`` (a few minutes: each grid point follows the
equilibrium over 37 rotations of tube 1).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ptczd_cosim.plants.ctr_cosserat import FOLD_RCOND, build_ctr_cosserat_model
from ptczd_cosim.plants.ctr_stability import follow_branch, rotation_sweep, stability_map
from ptczd_cosim.scenarios import CTR_COSSERAT_PHI0, CTR_PHI0

HERE = Path(__file__).resolve().parent
OVERLAPS = np.arange(0.0, 0.0361, 0.004)
BETA_3 = np.array([-0.12, -0.10, -0.08, -0.06, -0.04, -0.02])
BETA_1 = CTR_COSSERAT_PHI0[3]
SPREAD = tuple(CTR_COSSERAT_PHI0[1:3])


def overlap_of(model, phi) -> float:
    """Overlap of the precurved parts of tubes 1 and 2, m."""
    t = model.params.tubes
    return phi[4] + t.lengths[1] - (phi[3] + t.lengths[0] - t.curved_lengths[0])


def main() -> None:
    model = build_ctr_cosserat_model()
    smap = stability_map(model, OVERLAPS, BETA_3, beta_1=BETA_1, spread=SPREAD)
    with open(HERE / "ctr_stability_map.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["overlap_m", "beta_3_m", "stable", "min_rcond"])
        for i, ov in enumerate(smap.overlap):
            for j, b3 in enumerate(smap.beta_3):
                w.writerow([f"{ov:.4f}", f"{b3:.3f}", int(smap.stable[i, j]),
                            f"{smap.min_rcond[i, j]:.4g}"])
    named = {"compliant scenarios' start": CTR_COSSERAT_PHI0, "rigid CTR's start": CTR_PHI0,
             "default home": model.params.tubes.default_home()}
    rows = []
    for label, phi in named.items():
        scan = follow_branch(model, rotation_sweep(phi, 3, 37))
        rows.append((label, overlap_of(model, phi), scan.holds, float(np.nanmin(scan.rcond))))
    with open(HERE / "ctr_stability_configurations.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["configuration", "overlap_m", "snap_free", "min_rcond"])
        for label, ov, holds, rc in rows:
            w.writerow([label, f"{ov:.4f}", int(holds), f"{rc:.4g}"])

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    extent = (1e3 * OVERLAPS[0] - 2, 1e3 * OVERLAPS[-1] + 2, 1e3 * BETA_3[0] - 10,
              1e3 * BETA_3[-1] + 10)
    im = ax.imshow(np.where(np.isnan(smap.min_rcond), np.nan, smap.min_rcond).T,
                   origin="lower", extent=extent, aspect="auto", cmap="viridis")
    for i, ov in enumerate(OVERLAPS):
        for j, b3 in enumerate(BETA_3):
            if not np.isnan(smap.min_rcond[i, j]) and not smap.stable[i, j]:
                ax.plot(1e3 * ov, 1e3 * b3, "rx")
    start = overlap_of(model, CTR_COSSERAT_PHI0)
    ax.plot(1e3 * start, 1e3 * CTR_COSSERAT_PHI0[5], "w*", ms=12,
            label="start of ctr_cosserat_*")
    ax.set_xlabel("overlap of the precurved parts of tubes 1 and 2 (mm)")
    ax.set_ylabel("beta_3 (mm)")
    ax.set_title(f"smallest rcond over a turn of tube 1 (x: fold, rcond < {FOLD_RCOND:g} or "
                 "jump)", fontsize=9)
    fig.colorbar(im, ax=ax, label="min rcond")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(HERE / "ctr_stability_map.png", dpi=110)


if __name__ == "__main__":
    main()
