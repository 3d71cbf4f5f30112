"""Tendon routing of a multi-segment tendon-driven robot: the geometry both CDR models share.

The backbone is a chain of segments, base to tip. Every tendon runs parallel to the backbone at
a fixed offset in the body frame and ends at the distal end of its segment; a tendon of segment
``j`` passes straight through the segments proximal of it. Segment ``j``'s tendons lie at the
pitch radius ``d_j`` and angles ``sigma_{j,k}`` about the backbone axis (from the body x axis
towards y), so tendon ``i`` has the body-frame offset ``r_i = d_j (cos sigma_i, sin sigma_i, 0)``.
The piecewise-constant-curvature model (:mod:`~ptczd_cosim.plants.cdr`) reads the routing
matrices ``A_j = [cos sigma, sin sigma]`` of each segment's tendons; the Cosserat rod
(:mod:`~ptczd_cosim.plants.cdr_cosserat`) the offsets ``r_i`` and which tendons run through
which segment. Tendons are numbered segment by segment, in the order of ``tendon_angles``.

Default: the two-segment benchmark robot of Rao, Peyron, Fichera and Burgner-Kahrs, "How to
model tendon-driven continuum robots and benchmark modelling performance", Frontiers in
Robotics and AI 7:630245, 2021 (their published code's parameter file): two 0.2 m segments,
routing radius 10 mm, each segment's three tendons at 90, -30 and 210 deg.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .model import as_tuple, check_finite, check_positive

__all__ = ["TendonRouting", "RAO_TENDON_ANGLES", "routing_matrix"]

#: The benchmark robot's tendon angles within each segment, rad (90, -30 and 210 deg).
RAO_TENDON_ANGLES = tuple(math.radians(a) for a in (90.0, -30.0, 210.0))


def routing_matrix(angles: Sequence[float]) -> np.ndarray:
    """``A = [cos sigma_k, sin sigma_k]`` (one row per tendon) of tendon angles ``sigma`` (rad)."""
    return np.array([[math.cos(a), math.sin(a)] for a in angles], dtype=float)


@dataclass(frozen=True)
class TendonRouting:
    """Segments and tendon routing of a tendon-driven continuum robot.

    Parameters
    ----------
    segment_lengths : tuple of float
        Backbone length of each segment, base to tip, m (stress-free length for the rod).
    pitch_radii : tuple of float
        Routing radius ``d_j`` of each segment's tendons, m.
    tendon_angles : tuple of tuple of float
        Angles of each segment's tendons about the backbone axis, rad (at least two tendons per
        segment, not all on one line through the backbone).
    """

    segment_lengths: tuple[float, ...] = (0.2, 0.2)
    pitch_radii: tuple[float, ...] = (0.01, 0.01)
    tendon_angles: tuple[tuple[float, ...], ...] = (RAO_TENDON_ANGLES, RAO_TENDON_ANGLES)

    def __post_init__(self) -> None:
        n_seg = len(self.segment_lengths)
        if n_seg < 1:
            raise ValueError("segment_lengths is empty; expected at least one segment")
        for i, v in enumerate(self.segment_lengths):
            check_positive(f"segment_lengths[{i}]", v, "m")
        as_tuple("pitch_radii", self.pitch_radii, n_seg)
        for i, v in enumerate(self.pitch_radii):
            check_positive(f"pitch_radii[{i}]", v, "m")
        if len(self.tendon_angles) != n_seg:
            raise ValueError(
                f"tendon_angles has {len(self.tendon_angles)} segments; expected {n_seg}"
            )
        for j, angles in enumerate(self.tendon_angles):
            for k, a in enumerate(angles):
                check_finite(f"tendon_angles[{j}][{k}]", a, "rad")
            a_mat = routing_matrix(angles)
            if len(angles) < 2 or np.linalg.matrix_rank(a_mat, tol=1e-9) < 2:
                raise ValueError(
                    f"tendon_angles[{j}] = {tuple(angles)} rad cannot bend the segment in every "
                    "direction; expected at least two tendons not on one line through the "
                    "backbone"
                )

    @property
    def n_segments(self) -> int:
        return len(self.segment_lengths)

    @property
    def n_tendons(self) -> int:
        return sum(len(a) for a in self.tendon_angles)

    @property
    def length(self) -> float:
        """Total length of the backbone, m."""
        return float(sum(self.segment_lengths))

    @property
    def tendon_segments(self) -> tuple[int, ...]:
        """One-based index of the segment at whose distal end each tendon ends."""
        return tuple(j + 1 for j, angles in enumerate(self.tendon_angles) for _ in angles)

    def offsets(self) -> np.ndarray:
        """Body-frame tendon offsets ``r_i`` as columns, m (3 x n_tendons)."""
        a = np.asarray([v for angles in self.tendon_angles for v in angles], dtype=float)
        d = np.asarray([self.pitch_radii[j - 1] for j in self.tendon_segments], dtype=float)
        return np.vstack([d * np.cos(a), d * np.sin(a), np.zeros_like(a)])

    def straight_tendon_lengths(self) -> np.ndarray:
        """Path length of each tendon along the straight robot, m."""
        ends = np.cumsum(self.segment_lengths)
        return np.array([ends[j - 1] for j in self.tendon_segments])

    def active(self, segment: int) -> np.ndarray:
        """0/1 mask of the tendons that run through ``segment`` (zero-based)."""
        return np.array([1.0 if j - 1 >= segment else 0.0 for j in self.tendon_segments])
