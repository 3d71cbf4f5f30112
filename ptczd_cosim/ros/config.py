"""The DDS binding of a system, declared in a small TOML file: which components are the robot,
which topics carry which connectors, with what QoS.

The file names the components of the robot side (the rest of the system is the controller
side); every connection of the system that crosses between the two sides must be carried by a
field of one topic. A topic is published by one side (``from = "robot"`` or ``"controller"``)
and its fields name the *source* connectors (outputs of the publishing side)::

    [dds]
    domain = 0                  # the DDS domain (ROS_DOMAIN_ID); --domain overrides it
    frame_id = "cdr_base"
    watchdog_periods = 20       # the controller holds and ends after so many silent periods
    startup_timeout = 20.0      # s to find the other side

    [robot]
    components = ["plant", "sensor", "enc_a", "enc_b"]

    [[topics]]
    name = "tip"                                # DDS topic rt/tip
    type = "geometry_msgs/msg/PointStamped"
    from = "robot"
    reliability = "reliable"                    # or "best_effort"
    depth = 4                                   # KeepLast history depth
    deadline = 0.005                            # s; 0: none
    [topics.fields]                             # message field = source connector
    "point.x" = "sensor.r_m[1]"
    "point.y" = "sensor.r_m[2]"
    "point.z" = "sensor.r_m[3]"

:func:`load_binding` reads it and resolves it against the system's structure into a
:class:`DdsBinding`: for each topic the codec, the publishing side's outputs and, for each
value, the inputs of the receiving side it feeds (with the connection's linear transformation).
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import SystemInputError
from ..ssp import SystemStructure
from .messages import Codec, FieldRef, message_fields

__all__ = ["TopicSpec", "DdsBinding", "load_binding", "SIDES", "RELIABILITY"]

SIDES = ("robot", "controller")
RELIABILITY = ("reliable", "best_effort")


@dataclass(frozen=True)
class TopicSpec:
    """One topic of a binding.

    Attributes
    ----------
    name : str
        ROS 2 topic name without the ``rt/`` prefix (:attr:`dds_name` has it).
    msg : str
        ROS 2 message type, ``pkg/msg/Name``.
    side : str
        The publishing side, ``"robot"`` or ``"controller"``.
    reliability : str
        ``"reliable"`` or ``"best_effort"``.
    depth : int
        KeepLast history depth (>= 1).
    deadline : float
        DDS deadline QoS in s (0: none).
    fields : tuple of FieldRef
        The message field of each value.
    sources : tuple of str
        The publishing side's output (``component.variable``) of each value.
    targets : tuple of tuple
        For each value, the ``(input, factor, offset)`` it feeds on the receiving side.
    names : tuple of str or None
        Joint names of a JointState.
    """

    name: str
    msg: str
    side: str
    reliability: str
    depth: int
    deadline: float
    fields: tuple[FieldRef, ...]
    sources: tuple[str, ...]
    targets: tuple[tuple[tuple[str, float, float], ...], ...]
    names: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if self.side not in SIDES:
            raise ValueError(f"topic {self.name!r}: from = {self.side!r}; expected one of {SIDES}")
        if self.reliability not in RELIABILITY:
            raise ValueError(f"topic {self.name!r}: reliability = {self.reliability!r}; "
                             f"expected one of {RELIABILITY}")
        if not (isinstance(self.depth, int) and self.depth >= 1):
            raise ValueError(f"topic {self.name!r}: depth = {self.depth!r}; expected an integer "
                             ">= 1")
        if not (self.deadline >= 0 and np.isfinite(self.deadline)):
            raise ValueError(f"topic {self.name!r}: deadline = {self.deadline!r} s; expected "
                             ">= 0")
        if not self.name or self.name.startswith("/") or " " in self.name:
            raise ValueError(f"topic name {self.name!r}: expected a ROS 2 name without a "
                             "leading '/' (rt/ is prepended)")

    @property
    def dds_name(self) -> str:
        """The DDS topic name ROS 2 uses: ``rt/<name>``."""
        return f"rt/{self.name}"

    def codec(self, frame_id: str) -> Codec:
        return Codec(self.msg, self.fields, frame_id, self.names)


@dataclass(frozen=True)
class DdsBinding:
    """A system's DDS binding (:func:`load_binding`).

    Attributes
    ----------
    path : Path
        The TOML file.
    domain : int
        DDS domain id.
    frame_id : str
        ``header.frame_id`` of every sample.
    watchdog_periods : int
        Periods without a sample after which the controller holds and ends.
    startup_timeout : float
        Seconds to wait for the other side.
    robot : tuple of str
        Components of the robot side.
    controller : tuple of str
        The other components.
    topics : tuple of TopicSpec
    """

    path: Path
    domain: int
    frame_id: str
    watchdog_periods: int
    startup_timeout: float
    robot: tuple[str, ...]
    controller: tuple[str, ...]
    topics: tuple[TopicSpec, ...]

    def __post_init__(self) -> None:
        if not 0 <= self.domain <= 232:
            raise ValueError(f"{self.path}: domain = {self.domain}; expected 0 .. 232")
        if self.watchdog_periods < 1:
            raise ValueError(f"{self.path}: watchdog_periods = {self.watchdog_periods}; "
                             "expected >= 1")
        if not self.startup_timeout > 0:
            raise ValueError(f"{self.path}: startup_timeout = {self.startup_timeout}; "
                             "expected > 0 s")

    def side(self, side: str) -> tuple[str, ...]:
        """The components of ``side``."""
        return self.robot if side == "robot" else self.controller

    def published(self, side: str) -> tuple[TopicSpec, ...]:
        return tuple(t for t in self.topics if t.side == side)

    def subscribed(self, side: str) -> tuple[TopicSpec, ...]:
        return tuple(t for t in self.topics if t.side != side)

    def inputs(self, side: str) -> tuple[str, ...]:
        """The inputs of ``side`` fed by topics, in a fixed order (topic, value, target)."""
        return tuple(dict.fromkeys(name for t in self.subscribed(side)
                                   for targets in t.targets for name, _, _ in targets))

    def outputs(self, side: str) -> tuple[str, ...]:
        """The outputs of ``side`` that topics carry."""
        return tuple(dict.fromkeys(s for t in self.published(side) for s in t.sources))


def _get(table: Mapping, key: str, kind, where: str, default=None):
    if key not in table:
        if default is None:
            raise SystemInputError(f"{where}: no {key!r}")
        return default
    value = table[key]
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        raise SystemInputError(f"{where}: {key} = {value!r}; expected {kind.__name__}")
    return value


def load_binding(path: str | Path, structure: SystemStructure) -> DdsBinding:
    """Read a binding file and resolve it against ``structure``.

    Raises
    ------
    SystemInputError
        For a malformed file, an unknown component, connector or field, a field that is not
        the start of a crossing connection, or a crossing connection no topic carries.
    """
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise SystemInputError(f"{path}: cannot read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise SystemInputError(f"{path}: not TOML: {exc}") from None
    dds = doc.get("dds", {})
    robot_t = doc.get("robot")
    if not isinstance(robot_t, dict):
        raise SystemInputError(f"{path}: no [robot] table")
    names = [c.name for c in structure.components]
    robot = tuple(_get(robot_t, "components", list, f"{path}: [robot]"))
    unknown = sorted(set(robot) - set(names))
    if unknown or not robot or len(robot) == len(names):
        raise SystemInputError(f"{path}: [robot] components {list(robot)}; expected some, not "
                               f"all, of {names}")
    controller = tuple(n for n in names if n not in robot)
    side_of = {n: ("robot" if n in robot else "controller") for n in names}
    crossing = {}
    for con in structure.connections:
        if side_of[con.start_element] != side_of[con.end_element]:
            crossing.setdefault(con.start, []).append(con)
    carried: set[str] = set()
    topics = []
    seen = set()
    for i, t in enumerate(doc.get("topics", [])):
        where = f"{path}: topics[{i}]"
        name = _get(t, "name", str, where)
        if name in seen:
            raise SystemInputError(f"{where}: topic {name!r} declared twice")
        seen.add(name)
        where = f"{path}: topic {name!r}"
        msg = _get(t, "type", str, where)
        try:
            kinds = message_fields(msg)
        except ValueError as exc:
            raise SystemInputError(f"{where}: {exc}") from None
        side = _get(t, "from", str, where)
        fields = _get(t, "fields", dict, where)
        refs, sources, targets = [], [], []
        for fname, source in fields.items():
            try:
                ref = FieldRef.parse(fname)
            except ValueError as exc:
                raise SystemInputError(f"{where}: {exc}") from None
            if ref.field not in kinds:
                raise SystemInputError(f"{where}: {msg} has no numeric field {fname!r}; fields "
                                       f"are {sorted(kinds)}")
            if not isinstance(source, str):
                raise SystemInputError(f"{where}: field {fname} = {source!r}; expected "
                                       "'component.connector'")
            comp = source.partition(".")[0]
            if side_of.get(comp) != side:
                own = list(robot if side == "robot" else controller)
                raise SystemInputError(f"{where}: field {fname} = {source!r}: expected an "
                                       f"output of a {side} component {own}")
            cons = crossing.get(source)
            if not cons:
                raise SystemInputError(f"{where}: field {fname} = {source!r}: no connection "
                                       "from it crosses to the other side")
            carried.add(source)
            refs.append(ref)
            sources.append(source)
            targets.append(tuple((c.end, 1.0 if c.factor is None else c.factor,
                                  0.0 if c.offset is None else c.offset) for c in cons))
        joint_names = t.get("names")
        if joint_names is not None and not (isinstance(joint_names, list)
                                            and all(isinstance(x, str) for x in joint_names)):
            raise SystemInputError(f"{where}: names = {joint_names!r}; expected a list of "
                                   "strings")
        try:
            spec = TopicSpec(
                name=name, msg=msg, side=side,
                reliability=_get(t, "reliability", str, where, "reliable"),
                depth=_get(t, "depth", int, where, 1),
                deadline=_get(t, "deadline", float, where, 0.0),
                fields=tuple(refs), sources=tuple(sources), targets=tuple(targets),
                names=None if joint_names is None else tuple(joint_names))
            spec.codec("check")  # the field mapping fits the message
        except ValueError as exc:
            raise SystemInputError(f"{where}: {exc}") from None
        topics.append(spec)
    missing = sorted(set(crossing) - carried)
    if missing:
        ends = [f"{c.start} -> {c.end}" for s in missing for c in crossing[s]]
        raise SystemInputError(f"{path}: connections cross between the robot and the "
                               f"controller that no topic carries: {ends}")
    try:
        return DdsBinding(
            path=path,
            domain=_get(dds, "domain", int, f"{path}: [dds]", 0),
            frame_id=_get(dds, "frame_id", str, f"{path}: [dds]", "base"),
            watchdog_periods=_get(dds, "watchdog_periods", int, f"{path}: [dds]", 20),
            startup_timeout=_get(dds, "startup_timeout", float, f"{path}: [dds]", 20.0),
            robot=robot, controller=controller, topics=tuple(topics))
    except ValueError as exc:
        raise SystemInputError(str(exc)) from None
