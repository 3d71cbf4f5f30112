"""DDS entities of one side of a binding: a participant, a writer per published topic, a
reader per subscribed one, a wait set (Eclipse Cyclone DDS through its Python binding).

Samples are written and taken as the bytes of :class:`~.messages.Codec` through the binding's
C layer (``cyclonedds._clayer.ddspy_write`` / ``ddspy_take``): the binding's own per-sample
Python (de)serialisation costs tens of microseconds a message, which a 1 kHz loop cannot
spend; the DDS types are still the binding's IDL classes (:func:`~.messages.dds_type`), so the
topics, their type names and type information are those a ROS 2 node on ``rmw_cyclonedds_cpp``
expects. cyclonedds is imported when a :class:`DdsNode` is entered, never before.

Without ``CYCLONEDDS_URI`` in the environment the node uses the project's loopback
configuration (:data:`LOOPBACK_CONFIG`: loopback interface, no multicast, the peer
127.0.0.1); a lab sets ``CYCLONEDDS_URI`` to its own (docs/guide/robot.rst).
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path

from .._checks import require_extra
from .config import DdsBinding, TopicSpec
from .messages import dds_type

__all__ = ["DdsNode", "LOOPBACK_CONFIG", "use_loopback", "loaded_ddsc"]

#: Cyclone DDS configuration for the loopback interface only
LOOPBACK_CONFIG = Path(__file__).with_name("cyclonedds_loopback.xml")


def loaded_ddsc() -> Path:
    """The Cyclone DDS C library (``libddsc``) that the Python binding's C layer loaded into
    this process (the one whose entities :class:`DdsNode` creates), from the process's
    memory map.

    Raises
    ------
    RuntimeError
        When the binding is not loaded or the map shows no libddsc.
    """
    import cyclonedds._clayer  # noqa: F401 - loads libddsc

    maps = Path("/proc/self/maps")
    found = sorted({line.split()[-1] for line in maps.read_text().splitlines()
                    if "libddsc" in line.rsplit("/", 1)[-1] and line.split()[-1].startswith("/")})
    if len(found) != 1:
        raise RuntimeError(f"libddsc mapped {len(found)} times ({found}); expected once, "
                           "loaded by cyclonedds._clayer")
    return Path(found[0])


def use_loopback(env: dict[str, str] | None = None) -> dict[str, str]:
    """``env`` (default: ``os.environ``) with ``CYCLONEDDS_URI`` set to
    :data:`LOOPBACK_CONFIG` unless it is set already."""
    env = os.environ if env is None else env
    env.setdefault("CYCLONEDDS_URI", LOOPBACK_CONFIG.as_uri())
    return env


class DdsNode:
    """The DDS side ``side`` of ``binding`` (a context manager).

    Parameters
    ----------
    binding : DdsBinding
    side : {"robot", "controller"}
    domain : int, optional
        Overrides the binding's domain.

    Attributes
    ----------
    published, subscribed : tuple of TopicSpec
        The side's topics, in the order of :meth:`write` and :meth:`take`.
    """

    def __init__(self, binding: DdsBinding, side: str, domain: int | None = None) -> None:
        self.binding = binding
        self.side = side
        self.domain = binding.domain if domain is None else int(domain)
        if not 0 <= self.domain <= 232:
            raise ValueError(f"domain = {self.domain}; expected 0 .. 232")
        self.published = binding.published(side)
        self.subscribed = binding.subscribed(side)
        self._entities: list[object] = []

    def __enter__(self) -> DdsNode:
        use_loopback()
        require_extra("ros", "a DDS endpoint", "cyclonedds")
        from cyclonedds import _clayer
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet
        from cyclonedds.domain import DomainParticipant
        from cyclonedds.pub import DataWriter
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic

        self._write, self._take = _clayer.ddspy_write, _clayer.ddspy_take
        self._mask = int(SampleState.Any | ViewState.Any | InstanceState.Any)
        try:
            self.participant = DomainParticipant(self.domain)
            self._entities.append(self.participant)
            topics = {}
            for spec in (*self.published, *self.subscribed):
                qos = self.qos(spec)
                topics[spec.name] = Topic(self.participant, spec.dds_name, dds_type(spec.msg),
                                          qos=qos)
                self._entities.append(topics[spec.name])
            self.writers = [DataWriter(self.participant, topics[s.name], qos=self.qos(s))
                            for s in self.published]
            self.readers = [DataReader(self.participant, topics[s.name], qos=self.qos(s))
                            for s in self.subscribed]
            self._entities += self.writers + self.readers
            self._wrefs = [w._ref for w in self.writers]
            self._rrefs = [r._ref for r in self.readers]
            self.waitset = WaitSet(self.participant)
            self._conditions = []
            for r in self.readers:
                cond = ReadCondition(r, SampleState.Any | ViewState.Any | InstanceState.Any)
                self.waitset.attach(cond)
                self._conditions.append(cond)
            self._entities += self._conditions + [self.waitset]
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Delete every entity, children first (the other side sees the writers leave)."""
        while self._entities:
            entity = self._entities.pop()
            try:
                entity.__del__()
            except Exception:  # noqa: BLE001 - deleting what DDS may have deleted already
                pass

    @staticmethod
    def qos(spec: TopicSpec):
        """The DDS QoS of a topic: reliability, KeepLast depth, deadline; volatile (ROS 2's
        defaults otherwise)."""
        from cyclonedds.core import Policy, Qos
        from cyclonedds.util import duration

        policies = [
            Policy.Reliability.Reliable(duration(milliseconds=1)) if spec.reliability ==
            "reliable" else Policy.Reliability.BestEffort,
            Policy.History.KeepLast(spec.depth),
            Policy.Durability.Volatile,
        ]
        if spec.deadline > 0:
            policies.append(Policy.Deadline(int(spec.deadline * 1e9)))
        return Qos(*policies)

    # ------------------------------------------------------------------ for C
    @property
    def reader_refs(self) -> list[int]:
        """The readers' DDS entity handles, in the order of :attr:`subscribed`."""
        return list(self._rrefs)

    @property
    def writer_refs(self) -> list[int]:
        """The writers' DDS entity handles, in the order of :attr:`published`."""
        return list(self._wrefs)

    @property
    def waitset_ref(self) -> int:
        """The wait set's entity handle (the readers' conditions attached)."""
        return int(self.waitset._ref)

    @staticmethod
    def c_functions() -> tuple[int, int, int, int]:
        """Addresses of ``dds_write``, ``dds_take``, ``dds_waitset_wait`` and ``dds_free`` in
        the Cyclone DDS library the Python binding loaded (:func:`loaded_ddsc`)."""
        lib = ctypes.CDLL(str(loaded_ddsc()))
        return tuple(ctypes.cast(getattr(lib, f), ctypes.c_void_p).value
                     for f in ("dds_write", "dds_take", "dds_waitset_wait", "dds_free"))

    # ------------------------------------------------------------------ samples
    def write(self, index: int, data: bytes) -> None:
        """Write the CDR bytes of a sample of ``published[index]``."""
        rc = self._write(self._wrefs[index], data)
        if rc is not None and isinstance(rc, int) and rc < 0:
            from cyclonedds.core import DDSException

            raise DDSException(rc, f"writing {self.published[index].dds_name}")

    def take(self, index: int, n: int = 16) -> list:
        """Up to ``n`` samples of ``subscribed[index]``: ``(bytes, SampleInfo)`` pairs."""
        got = self._take(self._rrefs[index], self._mask, n)
        return [] if isinstance(got, int) else got

    def wait(self, timeout_ns: int) -> bool:
        """Wait up to ``timeout_ns`` for a sample on any subscribed topic."""
        return self.waitset.wait(max(0, int(timeout_ns))) > 0

    def writers_matched(self) -> int:
        """The fewest writers matched by a subscribed topic's reader (0: a topic has none)."""
        return min((r.get_subscription_matched_status().current_count for r in self.readers),
                   default=0)

    def peer_left(self) -> bool:
        """The other side's readers or writers are gone. Its readers go first when it closes
        (:meth:`close` deletes them before the writers, which linger until their last samples
        are acknowledged, up to Cyclone DDS's ``WriterLingerDuration``), so this is seen
        within the discovery's round trip."""
        return self.readers_matched() == 0 or self.writers_matched() == 0

    def readers_matched(self) -> int:
        """The fewest readers matched by a published topic's writer."""
        return min((w.get_publication_matched_status().current_count for w in self.writers),
                   default=0)
