"""ROS 2 messages: their definitions, their DDS types and the CDR codec of the samples.

Each message is defined once, as the text of its ROS 2 ``.msg`` file
(:data:`MSG_DEFINITIONS`: ``builtin_interfaces/msg/Time``, ``std_msgs/msg/Header``,
``geometry_msgs/msg/Point``, ``Vector3``, ``PointStamped``, ``Vector3Stamped``,
``sensor_msgs/msg/JointState``, as the ROS 2 packages define them). From that text come

* the DDS types (:func:`dds_type`): ``cyclonedds.idl`` dataclasses named as ROS 2's
  ``rmw_cyclonedds_cpp`` names them (``sensor_msgs::msg::dds_::JointState_``), so that a ROS 2
  node finds the topics without a bridge;
* the MCAP schemas (:func:`schema_text`, the ``ros2msg`` encoding: the definition and those of
  its nested types);
* the codec (:class:`Codec`) that encodes and decodes a sample as ROS 2 puts it on the wire:
  XCDR1 (plain CDR), little endian, with the 4-byte encapsulation header ``00 01 00 00``. The
  codec is specialised to the flat shape of a message (a header, then numbers and sequences of
  numbers or strings) so that one sample costs microseconds in Python; the tests check its
  bytes against cyclonedds's own serialiser and against the ``rosbags`` package, an
  independent implementation of ROS 2's serialisation.

A decoded sample is checked: encapsulation, lengths, the expected number of values in every
mapped field, finite values; anything else raises :class:`MalformedSample`.
"""

from __future__ import annotations

import functools
import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["MSG_DEFINITIONS", "MalformedSample", "Codec", "FieldRef", "dds_type", "dds_type_name",
           "schema_text", "message_fields", "CDR_LE"]

#: ROS 2 message definitions (the ``.msg`` files of ``rcl_interfaces`` / ``common_interfaces``,
#: comments left out)
MSG_DEFINITIONS: dict[str, str] = {
    "builtin_interfaces/msg/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/msg/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "geometry_msgs/msg/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/msg/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/msg/PointStamped": "std_msgs/Header header\ngeometry_msgs/Point point\n",
    "geometry_msgs/msg/Vector3Stamped": "std_msgs/Header header\ngeometry_msgs/Vector3 vector\n",
    "sensor_msgs/msg/JointState": (
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
        "float64[] effort\n"
    ),
}

#: the encapsulation header of XCDR1 little-endian data (what ROS 2 writes)
CDR_LE = b"\x00\x01\x00\x00"

_PRIMITIVES = {"int32", "uint32", "float64", "string"}


class MalformedSample(ValueError):
    """A sample that does not decode as its message, or whose values are not what the
    mapping expects (lengths, finiteness)."""


def _full_name(ref: str) -> str:
    """``pkg/Name`` (as a .msg file writes a nested type) -> ``pkg/msg/Name``."""
    pkg, _, name = ref.partition("/")
    return ref if name.startswith("msg/") else f"{pkg}/msg/{name}"


@functools.cache
def _fields(msg: str) -> tuple[tuple[str, str, bool], ...]:
    """``(type, name, is_sequence)`` of each field of ``msg`` (nested types by full name)."""
    try:
        text = MSG_DEFINITIONS[msg]
    except KeyError:
        raise ValueError(f"message type {msg!r}; expected one of {sorted(MSG_DEFINITIONS)}"
                         ) from None
    out = []
    for line in text.splitlines():
        typ, name = line.split()
        seq = typ.endswith("[]")
        typ = typ[:-2] if seq else typ
        out.append((typ if typ in _PRIMITIVES else _full_name(typ), name, seq))
    return tuple(out)


def dds_type_name(msg: str) -> str:
    """The DDS type name ROS 2 gives ``msg``: ``sensor_msgs/msg/JointState`` ->
    ``sensor_msgs::msg::dds_::JointState_``."""
    pkg, sub, name = msg.split("/")
    return f"{pkg}::{sub}::dds_::{name}_"


@functools.cache
def dds_type(msg: str) -> type:
    """The ``cyclonedds.idl`` dataclass of ``msg`` (imports cyclonedds)."""
    import dataclasses
    import types

    from cyclonedds.idl import IdlStruct
    from cyclonedds.idl import types as t

    prim = {"int32": t.int32, "uint32": t.uint32, "float64": t.float64, "string": str}
    ann = {}
    for typ, name, seq in _fields(msg):
        base = prim[typ] if typ in prim else dds_type(typ)
        ann[name] = t.sequence[base] if seq else base
    cls = types.new_class(msg.split("/")[-1] + "_", (IdlStruct,),
                          {"typename": dds_type_name(msg)},
                          lambda ns: ns.update({"__annotations__": ann, "__module__": __name__}))
    return dataclasses.dataclass(cls)


def schema_text(msg: str) -> str:
    """The ``ros2msg`` schema of ``msg`` for MCAP: its definition, then each nested type's
    after a line of ``=`` and ``MSG: pkg/Name`` (as ROS 2's recorder writes it)."""
    parts = [MSG_DEFINITIONS[msg].replace("/msg/", "/")]
    seen, todo = {msg}, [msg]
    while todo:
        for typ, _, _ in _fields(todo.pop(0)):
            if typ not in _PRIMITIVES and typ not in seen:
                seen.add(typ)
                todo.append(typ)
                parts.append("=" * 80 + f"\nMSG: {typ.replace('/msg/', '/')}\n"
                             + MSG_DEFINITIONS[typ].replace("/msg/", "/"))
    return "".join(p if p.endswith("\n") else p + "\n" for p in parts)


def message_fields(msg: str) -> dict[str, str]:
    """The numeric fields a connector can be mapped to: ``{"point.x": "scalar", ...}`` for
    nested scalars, ``{"position": "sequence", ...}`` for sequences of float64."""
    out = {}
    for typ, name, seq in _fields(msg):
        if name == "header":
            continue
        if typ == "float64":
            out[name] = "sequence" if seq else "scalar"
        elif typ not in _PRIMITIVES and not seq:
            for sub, kind in message_fields(typ).items():
                out[f"{name}.{sub}"] = kind
    return out


@dataclass(frozen=True)
class FieldRef:
    """A numeric field of a message: ``point.x`` (a scalar) or ``position[2]`` (an element
    of a sequence)."""

    field: str
    index: int | None = None

    @classmethod
    def parse(cls, text: str) -> FieldRef:
        text = text.strip()
        if text.endswith("]") and "[" in text:
            name, _, idx = text[:-1].partition("[")
            if not idx.isdigit():
                raise ValueError(f"field {text!r}: expected NAME[INDEX] with INDEX >= 0")
            return cls(name, int(idx))
        return cls(text, None)

    def __str__(self) -> str:
        return self.field if self.index is None else f"{self.field}[{self.index}]"


_HEAD = struct.Struct("<4siII")  # encapsulation, stamp.sec, stamp.nanosec, len(frame_id)
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")


class Codec:
    """Encode and decode one message type with a fixed mapping of values to its fields.

    Parameters
    ----------
    msg : str
        ``geometry_msgs/msg/PointStamped``, ``geometry_msgs/msg/Vector3Stamped`` or
        ``sensor_msgs/msg/JointState``.
    fields : sequence of FieldRef
        The field of each value (value ``i`` of :meth:`encode` goes to ``fields[i]``).
    frame_id : str
        ``header.frame_id`` of the samples written (and expected of those read).
    names : sequence of str, optional
        ``name`` of a JointState (one per joint; default ``joint_1 ..``).
    """

    def __init__(self, msg: str, fields: Sequence[FieldRef], frame_id: str,
                 names: Sequence[str] | None = None) -> None:
        kinds = message_fields(msg)
        self.msg = msg
        self.fields = tuple(fields)
        self.frame_id = str(frame_id)
        self._frame = self.frame_id.encode("utf-8")
        if b"\x00" in self._frame:
            raise ValueError(f"frame_id {frame_id!r}: no NUL characters allowed")
        for f in self.fields:
            kind = kinds.get(f.field)
            if kind is None:
                raise ValueError(f"{msg} has no numeric field {f.field!r}; fields are "
                                 f"{sorted(kinds)}")
            if (kind == "sequence") != (f.index is not None):
                want = f"{f.field}[INDEX]" if kind == "sequence" else f.field
                raise ValueError(f"{msg}: field {str(f)!r}; expected {want!r}")
        dup = sorted({str(f) for f in self.fields if self.fields.count(f) > 1})
        if dup:
            raise ValueError(f"{msg}: fields mapped twice: {dup}")
        self.sequence = msg == "sensor_msgs/msg/JointState"
        if self.sequence:
            self.seq_names = ("position", "velocity", "effort")
            lengths = {s: 1 + max((f.index for f in self.fields if f.field == s), default=-1)
                       for s in self.seq_names}
            n = max(lengths.values())
            for s in self.seq_names:  # each used sequence holds every joint
                got = sorted(f.index for f in self.fields if f.field == s)
                if got and got != list(range(n)):
                    raise ValueError(f"{msg}: {s} maps indices {got}; expected 0 .. {n - 1}")
            self.n_joints = n
            self.lengths = {s: (n if any(f.field == s for f in self.fields) else 0)
                            for s in self.seq_names}
            self.names = tuple(names) if names is not None else tuple(
                f"joint_{i + 1}" for i in range(n))
            if len(self.names) != n:
                raise ValueError(f"{msg}: {len(self.names)} joint names for {n} joints")
            # value order -> position in the concatenated (position, velocity, effort) arrays
            offsets, off = {}, 0
            for s in self.seq_names:
                offsets[s] = off
                off += self.lengths[s]
            self._order = np.array([offsets[f.field] + f.index for f in self.fields],
                                   dtype=np.intp)
        else:
            sub = sorted({k.split(".")[0] for k in kinds})
            order = {f"{sub[0]}.{c}": i for i, c in enumerate("xyz")}
            self._order = np.array([order[f.field] for f in self.fields], dtype=np.intp)
        #: a sample stamped 0 with every value 0, and where each value goes in it
        self.template, self.offsets = self._layout()
        self._slots = (self.offsets - 4) // 8

    # ------------------------------------------------------------------ encoding
    @staticmethod
    def _string(text: bytes | str, pos: int) -> tuple[int, bytes]:
        """A CDR string at offset ``pos`` (relative to the data after the encapsulation):
        padding to 4, uint32 length with the NUL, bytes, NUL. Returns (new pos, bytes)."""
        raw = text.encode("utf-8") if isinstance(text, str) else text
        pad = -pos % 4
        blob = b"\x00" * pad + _U32.pack(len(raw) + 1) + raw + b"\x00"
        return pos + len(blob), blob

    def _layout(self) -> tuple[bytes, np.ndarray]:
        """The bytes of a sample stamped 0 with every value 0, and the byte offset of each
        value (in the order of ``fields``) in them: :meth:`encode` writes the stamp and the
        values into a copy, and so does the DDS loop's C side (:mod:`ptczd_cosim.ros.fastloop`)."""
        frame = self._frame
        head = _HEAD.pack(CDR_LE, 0, 0, len(frame) + 1) + frame + b"\x00"
        pos = len(head) - 4  # CDR alignment is relative to the data after the encapsulation
        if not self.sequence:
            pad = -pos % 8
            flat = [4 + pos + pad + 8 * c for c in range(3)]
            data = head + b"\x00" * (pad + 24)
        else:
            parts = [head]
            pad = -pos % 4
            parts.append(b"\x00" * pad + _U32.pack(len(self.names)))
            pos += pad + 4
            for name in self.names:  # each name aligned at its own position
                pos, blob = self._string(name, pos)
                parts.append(blob)
            flat = []
            for s in self.seq_names:
                n = self.lengths[s]
                pad = -pos % 4
                parts.append(b"\x00" * pad + _U32.pack(n))
                pos += pad + 4
                if n:
                    pad = -pos % 8
                    parts.append(b"\x00" * (pad + 8 * n))
                    flat += [4 + pos + pad + 8 * i for i in range(n)]
                    pos += pad + 8 * n
            data = b"".join(parts)
        return data, np.array([flat[i] for i in self._order], dtype=np.intp)

    def encode(self, stamp_ns: int, values: np.ndarray) -> bytes:
        """The CDR bytes of a sample stamped ``stamp_ns`` (ns) with ``values``."""
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        buf = bytearray(self.template)
        _STAMP.pack_into(buf, 4, sec, nsec)
        # every value sits at 4 + a multiple of 8: one float64 view from byte 4
        view = np.frombuffer(buf, dtype="<f8", count=(len(buf) - 4) // 8, offset=4)
        view[self._slots] = values
        return bytes(buf)

    # ------------------------------------------------------------------ decoding
    def decode(self, data: bytes) -> tuple[int, np.ndarray]:
        """``(stamp_ns, values)`` of a sample; :class:`MalformedSample` when it is not a
        well-formed sample of this message with the mapped values, all finite."""
        try:
            enc, sec, nsec, flen = _HEAD.unpack_from(data, 0)
        except struct.error:
            raise MalformedSample(f"{self.msg}: {len(data)} bytes, too short for a header"
                                  ) from None
        if enc != CDR_LE:
            raise MalformedSample(f"{self.msg}: encapsulation {enc.hex()}; expected "
                                  f"{CDR_LE.hex()} (XCDR1 little endian)")
        if nsec >= 1_000_000_000:
            raise MalformedSample(f"{self.msg}: header.stamp.nanosec = {nsec}; expected < 1e9")
        pos = 16 + flen
        if flen < 1 or pos > len(data) or data[pos - 1] != 0:
            raise MalformedSample(f"{self.msg}: header.frame_id of {flen} bytes does not fit")
        frame = data[16:pos - 1]
        if frame != self._frame:
            raise MalformedSample(f"{self.msg}: header.frame_id {frame!r}; expected "
                                  f"{self.frame_id!r}")
        rel = pos - 4  # CDR alignment is relative to the data after the encapsulation
        if not self.sequence:
            rel += -rel % 8
            start = rel + 4
            if start + 24 > len(data):
                raise MalformedSample(f"{self.msg}: {len(data)} bytes; expected "
                                      f"{start + 24}")
            flat = np.frombuffer(data, dtype="<f8", count=3, offset=start)
        else:
            flat = self._decode_joints(data, rel)
        values = flat[self._order]
        if not np.isfinite(values).all():
            raise MalformedSample(f"{self.msg}: non-finite values {values.tolist()}")
        return sec * 1_000_000_000 + nsec, values

    def _u32(self, data: bytes, rel: int) -> tuple[int, int]:
        rel += -rel % 4
        if rel + 8 > len(data):
            raise MalformedSample(f"{self.msg}: truncated at byte {rel + 4}")
        return rel + 4, _U32.unpack_from(data, rel + 4)[0]

    def _decode_joints(self, data: bytes, rel: int) -> np.ndarray:
        rel, n_names = self._u32(data, rel)
        if n_names > len(data):
            raise MalformedSample(f"{self.msg}: {n_names} names in {len(data)} bytes")
        for _ in range(n_names):
            rel, slen = self._u32(data, rel)
            rel += slen
            if rel + 4 > len(data):
                raise MalformedSample(f"{self.msg}: a name runs past the end")
        parts = []
        for s in self.seq_names:
            rel, n = self._u32(data, rel)
            want = self.lengths[s]
            if want and n != want:
                raise MalformedSample(f"{self.msg}: {s} has {n} values; expected {want}")
            if n:
                rel += -rel % 8
                end = rel + 8 * n
                if end + 4 > len(data):
                    raise MalformedSample(f"{self.msg}: {s} runs past the end")
                if want:
                    parts.append(np.frombuffer(data, dtype="<f8", count=n, offset=rel + 4))
                rel = end
        return np.concatenate(parts) if parts else np.zeros(0)
