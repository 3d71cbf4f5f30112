"""Regenerate the compliant CTR's stability map of ``ctr_torsion.rst``.

Writes ``ctr_stability_map.csv`` (overlap m, beta_3 m, snap-free 0/1, smallest rcond, most
equilibria found), ``ctr_stability_configurations.csv`` (the same for the named starts) and
``ctr_stability_map.png`` next to this file.

Run: ``python docs/guide/ctr_stability_map.py`` (about ten minutes: each grid point follows
the equilibrium over 37 rotations of tube 1 and counts the equilibria at four of them by 24
Newton starts each).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ptczd_cosim.plants.ctr_cosserat import FOLD_RCOND, build_ctr_cosserat_model
from ptczd_cosim.plants.ctr_stability import (
    equilibria,
    follow_branch,
    rotation_sweep,
    stability_map,
)
from ptczd_cosim.scenarios import CTR_COSSERAT_PHI0, CTR_PHI0

HERE = Path(__file__).resolve().parent
OVERLAPS = np.arange(0.0, 0.0361, 0.004)
BETA_3 = np.array([-0.10, -0.06, -0.02])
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
        w.writerow(["overlap_m", "beta_3_m", "snap_free", "min_rcond", "n_equilibria"])
        for i, ov in enumerate(smap.overlap):
            for j, b3 in enumerate(smap.beta_3):
                w.writerow([f"{ov:.4f}", f"{b3:.3f}", int(smap.stable[i, j]),
                            f"{smap.min_rcond[i, j]:.4g}", int(smap.n_equilibria[i, j])])
    named = {"compliant scenarios' start": CTR_COSSERAT_PHI0, "rigid CTR's start": CTR_PHI0,
             "default home": model.params.tubes.default_home()}
    rows = []
    for label, phi in named.items():
        phi = np.asarray(phi, float)
        scan = follow_branch(model, rotation_sweep(phi, 3, 37))
        count = max(len(equilibria(model, phi + [a, 0, 0, 0, 0, 0]))
                    for a in (0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi))
        rows.append((label, overlap_of(model, phi), scan.holds, float(np.nanmin(scan.rcond)),
                     count))
    with open(HERE / "ctr_stability_configurations.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["configuration", "overlap_m", "snap_free", "min_rcond", "n_equilibria"])
        for label, ov, holds, rc, count in rows:
            w.writerow([label, f"{ov:.4f}", int(holds), f"{rc:.4g}", count])

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9.0, 3.6), sharey=True)
    extent = (1e3 * OVERLAPS[0] - 2, 1e3 * OVERLAPS[-1] + 2, 1e3 * BETA_3[0] - 20,
              1e3 * BETA_3[-1] + 20)
    start = overlap_of(model, CTR_COSSERAT_PHI0)
    panels = ((smap.min_rcond, "viridis", "min rcond over a turn of tube 1", None),
              (np.where(smap.n_equilibria > 0, smap.n_equilibria, np.nan).astype(float),
               "magma_r", "most equilibria found (4 rotations)", (0.5, 4.5)))
    for ax, (data, cmap, label, lim) in zip(axes, panels, strict=True):
        im = ax.imshow(data.T, origin="lower", extent=extent, aspect="auto", cmap=cmap,
                       vmin=None if lim is None else lim[0], vmax=None if lim is None else lim[1])
        for i, ov in enumerate(OVERLAPS):
            for j, b3 in enumerate(BETA_3):
                if smap.n_equilibria[i, j] > 0 and not smap.stable[i, j]:
                    ax.plot(1e3 * ov, 1e3 * b3, "rx")
        ax.plot(1e3 * start, 1e3 * CTR_COSSERAT_PHI0[5], "w*", ms=12, mec="k",
                label="start of ctr_cosserat_*")
        ax.set_xlabel("overlap of the precurved parts of tubes 1 and 2 (mm)")
        fig.colorbar(im, ax=ax, label=label)
    axes[0].set_ylabel("beta_3 (mm)")
    axes[0].legend(loc="upper right", fontsize=7)
    fig.suptitle(f"x: the branch folds over a turn of tube 1 (jump, sign change or rcond < "
                 f"{FOLD_RCOND:g})", fontsize=9)
    fig.tight_layout()
    fig.savefig(HERE / "ctr_stability_map.png", dpi=110)


if __name__ == "__main__":
    main()
