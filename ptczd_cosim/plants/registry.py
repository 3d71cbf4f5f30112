"""The robots of the project: name -> builder, plant FMU and what the tools do with each.

Every place that needs a robot by name (the scenarios, the FMU catalogue, the figures, the
verification of the actuator loops) reads :data:`ROBOTS`; adding a robot is adding one
:class:`Robot` entry here. Importing this module builds nothing: :meth:`Robot.build` imports the
builder's module on first use.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .model import PlantModel

__all__ = ["Robot", "ROBOTS", "robot", "build_robot"]


@dataclass(frozen=True)
class Robot:
    """One robot of the project.

    Parameters
    ----------
    name : str
        Short name used by scenarios and studies (``"cdr"``, ...).
    module, builder : str
        Module and function that build its :class:`~ptczd_cosim.plants.model.PlantModel`
        from default parameters.
    fmu : str
        Name of its plant FMU in the catalogue (:data:`ptczd_cosim.fmu.build.CATALOGUE`).
    description : str
        One line for listings.
    export_options : Mapping
        Keywords of :class:`~ptczd_cosim.fmu.codegen.ExportOptions` for its plant FMU (empty:
        the defaults).
    drawn : bool
        The figures draw its backbone (:attr:`PlantModel.backbone`) along the path.
    check_loops : bool
        ``ptczd-cosim verify`` checks its actuator loops (False when another entry has the
        same actuators).
    """

    name: str
    module: str
    builder: str
    fmu: str
    description: str
    export_options: Mapping[str, object] = field(default_factory=dict)
    drawn: bool = True
    check_loops: bool = True

    def build(self) -> PlantModel:
        """The robot's plant model with its default parameters."""
        return getattr(importlib.import_module(self.module), self.builder)()


#: name -> robot, in the order the tools list them.
ROBOTS: Mapping[str, Robot] = MappingProxyType({r.name: r for r in (
    Robot("cdr", "ptczd_cosim.plants.cdr", "build_cdr", "cdr_plant",
          "tendon-driven continuum robot, piecewise constant curvature"),
    Robot("ctr", "ptczd_cosim.plants.ctr", "build_ctr", "ctr_plant",
          "concentric tube robot, torsionally rigid constant-curvature sections"),
    # a root finder inside (MX, cannot be expanded to SX); -O1 for a shorter compile of 5.2 MB C;
    # its backbone needs a solve per shape and its actuators are the CDR's
    Robot("cdr_cosserat", "ptczd_cosim.plants.cdr_cosserat", "build_cdr_cosserat",
          "cdr_cosserat_plant", "tendon-driven continuum robot, quasi-static Cosserat rod",
          export_options=MappingProxyType({"expand": False, "optimisation": "-O1"}),
          drawn=False, check_loops=False),
    # a root finder inside (MX); a section is a mapaccum of one RK4 step, so the C stays small
    # (1.1 MB); -O1 halves its compile against -O2 (measured 24 s against 45 s, loaded machine);
    # its actuators are the rigid CTR's
    Robot("ctr_cosserat", "ptczd_cosim.plants.ctr_cosserat", "build_ctr_cosserat",
          "ctr_cosserat_plant", "concentric tube robot, bending-torsion Cosserat model, snapping "
          "reported", export_options=MappingProxyType({"expand": False, "optimisation": "-O1"}),
          drawn=False, check_loops=False),
    Robot("pcr", "ptczd_cosim.plants.pcr", "build_pcr", "pcr_plant",
          "pneumatic continuum robot, constant curvature with second-order shape dynamics"),
)})


def robot(name: str) -> Robot:
    """The registry entry of ``name``.

    Raises
    ------
    ValueError
        ``name`` is not in :data:`ROBOTS` (the message lists the known names).
    """
    try:
        return ROBOTS[name]
    except KeyError:
        raise ValueError(f"robot = {name!r}; expected one of {sorted(ROBOTS)}") from None


def build_robot(name: str) -> PlantModel:
    """The plant model of robot ``name`` with its default parameters (see :func:`robot`)."""
    return robot(name).build()
