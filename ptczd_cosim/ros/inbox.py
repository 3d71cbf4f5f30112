"""What one side of a DDS loop receives and sends, run in C (``loop.c``): the newest valid
sample of each subscribed topic, counts of the samples it did not use, the side's inputs, its
steps and its publications.

Each sample is decoded as its topic's :class:`~.messages.Codec` decodes it; a sample that does
not decode (wrong length, non-finite values, a malformed or foreign payload) is rejected and
counted as ``malformed`` (its bytes are kept, and :attr:`Inbox.errors` says what
:meth:`~.messages.Codec.decode` finds wrong with the first few). A valid sample is *pending*
(kept by its stamp) until the side uses it; one whose stamp is not newer than the last used
sample of its topic, or is pending already, is counted as ``duplicate`` (the same stamp) or
``late`` (an older one) and dropped, so no sample is used twice and time never runs backwards;
pending samples older than the one used are dropped as ``skipped``.

Why C: on a 2-core machine a period of Python between a sample's arrival and the command's
publication costs more than the FMUs' own arithmetic (docs/guide/robot.rst has the
measurements). The C side calls the Cyclone DDS library the Python binding loaded, on the
binding's entities (:class:`~.dds.DdsNode`), the master's compiled runner
(:meth:`~ptczd_cosim.master.Master.compiled_runner`) and the FMUs' ``fmi2SetReal`` through the
runner's own tables, so it adds no second way to step a system or to set an input.
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path

import numpy as np

from ..master.fastpath import build_library, runner_function
from ..realtime.part import Part, Route
from .config import TopicSpec
from .dds import DdsNode
from .messages import MalformedSample

__all__ = ["Inbox", "COUNTERS", "LOOP_SOURCE"]

#: the counters of each subscribed topic (the order of ``pt_sub.counts`` in loop.c)
COUNTERS = ("received", "used", "duplicate", "late", "skipped", "malformed")
#: the C side
LOOP_SOURCE = Path(__file__).with_name("loop.c")
#: bytes kept of a rejected sample (for its explanation in the report)
REJECTED_BYTES = 4096
_N_REJECTED = 5
_NONE = -(1 << 63)  # loop.c's NONE: no stamp

# results of pt_controller_cycle / pt_robot_finish (loop.c)
STEPPED, WAITED, SILENT, STOPPED, DONE, INPUTS, DDS_ERROR = range(7)

_p, _i32, _i64, _f64 = ctypes.c_void_p, ctypes.c_int32, ctypes.c_int64, ctypes.c_double


class _Pub(ctypes.Structure):
    _fields_ = [("writer", _i32), ("buf", _p), ("size", _i64), ("n", _i64), ("offset", _p),
                ("slot", _p)]


class _Sub(ctypes.Structure):
    _fields_ = [("reader", _i32), ("joint_state", _i32), ("frame", _p), ("frame_len", _i64),
                ("lengths", _i64 * 3), ("n", _i64), ("order", _p), ("n_links", _i64),
                ("plain", _i64), ("src", _p), ("dst", _p), ("factor", _p), ("offset", _p),
                ("keep", _i64), ("count", _i64), ("p_stamp", _p), ("p_values", _p),
                ("p_arrival", _p), ("p_transport", _p), ("p_source", _p), ("last_used", _i64),
                ("counts", _i64 * len(COUNTERS)),
                ("n_rejected", _i64), ("rej_cap", _i64), ("rejected", _p), ("rej_len", _p)]


class _Setter(ctypes.Structure):
    _fields_ = [("set_real", _p), ("comp", _p), ("vr", _p), ("n", _i64), ("pos", _p),
                ("buf", _p)]


class _Loop(ctypes.Structure):
    _fields_ = [("write", _p), ("take", _p), ("wait", _p), ("dds_free", _p), ("run", _p),
                ("runner", _p), ("v", _p), ("n_steps", _i64), ("t0", _f64), ("h", _f64),
                ("stamps", _p), ("n_pub", _i64), ("pub", _p), ("n_sub", _i64), ("sub", _p),
                ("n_set", _i64), ("set", _p), ("inputs", _p), ("waitset", _i32),
                ("last_arrival_ns", _i64), ("dds_error", _i64), ("fmi_status", _i64),
                ("fmi_setter", _i64), ("last_tip_ns", _i64), ("work_prio", _i32),
                ("wait_prio", _i32)]


@functools.lru_cache(maxsize=1)
def _library() -> ctypes.CDLL:
    lib = ctypes.CDLL(str(build_library(LOOP_SOURCE, "ddsloop")))
    P = ctypes.POINTER(_Loop)
    pi64 = ctypes.POINTER(_i64)
    sig = {
        "pt_monotonic_ns": (_i64, []),
        "pt_publish": (ctypes.c_int, [P, _i64]),
        "pt_poll": (_i64, [P]),
        "pt_complete": (_i64, [P]),
        "pt_newest_complete_not_after": (_i64, [P, _i64]),
        "pt_newest": (_i64, [P]),
        "pt_arrival": (ctypes.c_int, [P, _i64, pi64]),
        "pt_use": (None, [P, _i64]),
        "pt_discard": (None, [P, _i64]),
        "pt_set_inputs": (ctypes.c_int, [P]),
        "pt_controller_cycle": (ctypes.c_int, [P, pi64, _i64, _i64, _i64, pi64]),
        "pt_robot_begin": (ctypes.c_int, [P, _i64, _i64, _i64, ctypes.c_int, pi64]),
        "pt_robot_finish": (ctypes.c_int, [P, _i64, _i64, pi64]),
    }
    for name, (res, args) in sig.items():
        f = getattr(lib, name)
        f.restype, f.argtypes = res, args
    return lib


def _stamp_or_none(x: int) -> int | None:
    return None if x == _NONE else int(x)


class Inbox:
    """The subscribed and published topics of a :class:`~.dds.DdsNode`, with the side's
    inputs, in C.

    Parameters
    ----------
    node : DdsNode
    frame_id : str
        Expected ``header.frame_id`` (and the one written).
    part : Part
        The side's part: its ``input_names`` are the input vector, its ``output_names`` the
        values published.
    keep : int
        Pending samples kept per topic (the oldest beyond are dropped as ``skipped``).

    Attributes
    ----------
    codecs : list of Codec
        Of the subscribed topics.
    routes : list of Route
        Each subscribed topic's values into the inputs.
    out_index : list of numpy.ndarray
        Each published topic's values: their positions in the part's ``output_names``.
    inputs : numpy.ndarray
        The input vector :meth:`use` writes (and :meth:`set_inputs` gives the FMUs).
    """

    def __init__(self, node: DdsNode, frame_id: str, part: Part, keep: int = 64) -> None:
        self.node = node
        self.part = part
        self.topics: tuple[TopicSpec, ...] = node.subscribed
        self.codecs = [t.codec(frame_id) for t in self.topics]
        self.routes = [Route([(i, name, f, o) for i, targets in enumerate(t.targets)
                              for name, f, o in targets], part.input_names) for t in self.topics]
        self.keep = int(keep)
        if self.keep < 1:
            raise ValueError(f"keep = {keep}; expected at least 1")
        self.lib = _library()
        self._keep_alive: list[object] = []
        self.inputs = np.zeros(len(part.input_names))
        L = self.struct = _Loop()
        L.write, L.take, L.wait, L.dds_free = node.c_functions()
        L.inputs = self.inputs.ctypes.data
        L.waitset = node.waitset_ref
        self._subs = (_Sub * max(1, len(self.topics)))()
        if not self.topics or not node.published:
            raise ValueError(f"the {node.side} side subscribes {len(self.topics)} and "
                             f"publishes {len(node.published)} topics; a loop needs both")
        for s, codec, route, reader in zip(self._subs, self.codecs, self.routes,
                                           node.reader_refs, strict=True):
            n = len(codec.fields)
            s.reader = reader
            s.joint_state = int(codec.sequence)
            frame = self._array(np.frombuffer(codec.frame_id.encode() + b"\0", np.uint8))
            s.frame, s.frame_len = frame, len(codec.frame_id.encode())
            if codec.sequence:
                s.lengths[:] = [codec.lengths[q] for q in codec.seq_names]
            s.n = n
            s.order = self._array(codec._order, np.int64)
            s.n_links, s.plain = len(route.src), int(route.plain)
            s.src, s.dst = self._array(route.src, np.int64), self._array(route.dst, np.int64)
            s.factor = self._array(route.factor, np.float64)
            s.offset = self._array(route.offset, np.float64)
            s.keep = self.keep
            s.p_stamp = self._array(np.zeros(self.keep), np.int64)
            s.p_values = self._array(np.zeros(self.keep * max(n, 1)), np.float64)
            s.p_arrival = self._array(np.zeros(self.keep), np.int64)
            s.p_transport = self._array(np.zeros(self.keep), np.int64)
            s.p_source = self._array(np.zeros(self.keep), np.int64)
            s.last_used = _NONE + 1  # older than every stamp
            s.rej_cap = REJECTED_BYTES
            s.rejected = self._array(np.zeros(_N_REJECTED * REJECTED_BYTES), np.uint8)
            s.rej_len = self._array(np.zeros(_N_REJECTED), np.int64)
        L.n_sub, L.sub = len(self.topics), ctypes.addressof(self._subs)
        out_pos = {name: i for i, name in enumerate(part.output_names)}
        self.out_index = [np.array([out_pos[s] for s in t.sources], dtype=np.intp)
                           for t in node.published]
        self._pubs = (_Pub * max(1, len(node.published)))()
        self.pub_codecs = [t.codec(frame_id) for t in node.published]
        self._bufs = []
        for p, codec, writer in zip(self._pubs, self.pub_codecs, node.writer_refs, strict=True):
            buf = ctypes.create_string_buffer(codec.template, len(codec.template))
            self._bufs.append(buf)
            p.writer, p.buf, p.size = writer, ctypes.addressof(buf), len(codec.template)
            p.n = len(codec.fields)
            p.offset = self._array(codec.offsets, np.int64)
        L.n_pub, L.pub = len(node.published), ctypes.addressof(self._pubs)
        self._pt = ctypes.byref(L)
        self._out = np.zeros(8, dtype=np.int64)
        self._out_p = self._out.ctypes.data_as(ctypes.POINTER(_i64))

    def _array(self, values, dtype=None) -> int:
        a = np.ascontiguousarray(values, dtype=dtype)
        self._keep_alive.append(a)
        return a.ctypes.data

    # ------------------------------------------------------------------ the run
    def attach(self, h: float, t0: float, stamps: np.ndarray) -> None:
        """Point the C side at the part's running compiled engine (after its
        ``initialize``): its slots, its step function, the FMUs' setters, the stamps of the
        points ``0 .. n``."""
        m = self.part.master
        runner = m.compiled_runner()
        L = self.struct
        L.run, L.runner = runner_function(), ctypes.addressof(runner.struct)
        L.v = runner.v.ctypes.data
        L.n_steps = len(stamps) - 1
        L.t0, L.h = t0, h
        self.stamps = np.ascontiguousarray(stamps, dtype=np.int64)
        L.stamps = self._array(self.stamps)
        slots = self.part.output_slots
        for p, index in zip(self._pubs, self.out_index, strict=True):
            p.slot = self._array(slots[index], np.int64)
        n_comp = runner.struct.n_comp
        comps = (ctypes.c_void_p * max(n_comp, 1)).from_address(runner.struct.comp)
        set_real = (ctypes.c_void_p * max(n_comp, 1)).from_address(runner.struct.set_real)
        groups = self.part.input_groups
        self._setters = (_Setter * max(1, len(groups)))()
        for st, (index, vrs, pos) in zip(self._setters, groups, strict=True):
            st.set_real, st.comp = set_real[index], comps[index]
            st.vr = self._array(vrs, np.uint32)
            st.n = len(vrs)
            st.pos = self._array(pos, np.int64)
            st.buf = self._array(np.zeros(len(vrs)), np.float64)
        L.n_set, L.set = len(groups), ctypes.addressof(self._setters)

    def publish(self, k: int) -> None:
        """Publish the outputs at the current point as the samples of point ``k`` (stamped
        ``stamps[k]``), every sample composed first, then written back to back."""
        self.publish_stamp(int(self.stamps[k]))

    def publish_stamp(self, stamp: int) -> None:
        """Publish the outputs at the current point stamped ``stamp`` (ns)."""
        if self.lib.pt_publish(self._pt, int(stamp)):
            self._dds_failed("writing")

    def _dds_failed(self, what: str):
        from cyclonedds.core import DDSException

        raise DDSException(int(self.struct.dds_error), f"{what} ({self.node.side})")

    def set_inputs(self) -> None:
        """Give :attr:`inputs` to the FMUs."""
        if self.lib.pt_set_inputs(self._pt):
            self._inputs_failed()

    def _inputs_failed(self):
        from ..errors import FmiCallError

        L = self.struct
        raise FmiCallError(f"setting the inputs of setter {L.fmi_setter} failed (status "
                           f"{L.fmi_status})")

    def set_priorities(self, work: int, wait: int) -> None:
        """Run the controller's cycles at ``SCHED_FIFO`` priority ``work`` from a complete set
        to its command's publication and at ``wait`` while waiting for the next (0: the
        thread's priority left as it is)."""
        self.struct.work_prio, self.struct.wait_prio = int(work), int(wait)

    def controller_cycle(self, j: int, watchdog_ns: int, h_ns: int,
                         set_spin_ns: int = 0) -> tuple[int, int, np.ndarray]:
        """One cycle of the controller at point ``j`` (``pt_controller_cycle``): ``(result,
        new point, out)``, ``out`` = [arrival, begin, end, transport, gap, silent, written to
        published] (ns);
        within ``set_spin_ns`` of a sample's arrival it takes again instead of waiting."""
        jj = _i64(j)
        rc = self.lib.pt_controller_cycle(self._pt, ctypes.byref(jj), watchdog_ns, h_ns,
                                          set_spin_ns, self._out_p)
        if rc == DDS_ERROR:
            self._dds_failed("taking or writing samples")
        if rc == INPUTS:
            self._inputs_failed()
        return rc, jj.value, self._out

    def robot_begin(self, k: int, deadline: int, spin_ns: int, paced: bool) -> int:
        """The first half of the robot's period ``k``: (paced: wait for ``deadline``,)
        publish, take; the time woken."""
        if self.lib.pt_robot_begin(self._pt, k, deadline, spin_ns, int(paced), self._out_p):
            self._dds_failed("taking or writing samples")
        return int(self._out[0])

    def robot_finish(self, k: int, wait_until: int = 0) -> tuple[int, bool, int]:
        """The second half: (until ``wait_until``, monotonic ns, wait for the command of
        period ``k`` if it is not in,) the newest command not for a later period used, the
        inputs set, one step; ``(result, fresh, end)``."""
        rc = self.lib.pt_robot_finish(self._pt, k, wait_until, self._out_p)
        if rc == DDS_ERROR:
            self._dds_failed("taking samples")
        if rc == INPUTS:
            self._inputs_failed()
        return rc, bool(self._out[0]), int(self._out[1])

    # ------------------------------------------------------------------ the inbox
    @property
    def last_arrival_ns(self) -> int:
        """Monotonic time (ns) a valid new sample last came."""
        return int(self.struct.last_arrival_ns)

    @last_arrival_ns.setter
    def last_arrival_ns(self, value: int) -> None:
        self.struct.last_arrival_ns = int(value)

    def poll(self) -> int:
        """Take every sample waiting; the number of valid new ones."""
        got = self.lib.pt_poll(self._pt)
        if got < 0:
            self._dds_failed("taking samples")
        return int(got)

    def complete(self) -> int | None:
        """The oldest stamp every topic has a pending sample of, or None."""
        return _stamp_or_none(self.lib.pt_complete(self._pt))

    def newest(self) -> int | None:
        """The newest pending stamp of any topic (None: nothing pending)."""
        return _stamp_or_none(self.lib.pt_newest(self._pt))

    def newest_complete_not_after(self, stamp: int) -> int | None:
        """The newest stamp ``<= stamp`` every topic has pending (None: none)."""
        return _stamp_or_none(self.lib.pt_newest_complete_not_after(self._pt, int(stamp)))

    def arrival(self, stamp: int) -> tuple[int, int]:
        """``(arrival, transport)`` in ns of the first topic's pending sample of ``stamp``:
        monotonic time it was taken, and its source timestamp to then."""
        if self.lib.pt_arrival(self._pt, int(stamp), self._out_p):
            raise KeyError(stamp)
        return int(self._out[0]), int(self._out[1])

    def use(self, stamp: int) -> None:
        """Write the pending samples of ``stamp`` into :attr:`inputs`, mark them used and drop
        the older ones (``skipped``)."""
        self.lib.pt_use(self._pt, int(stamp))

    def discard(self, stamp: int) -> None:
        """Drop the pending samples of ``stamp`` unused (counted as ``late``)."""
        self.lib.pt_discard(self._pt, int(stamp))

    @property
    def counts(self) -> dict[str, np.ndarray]:
        """Counter -> its value per subscribed topic."""
        table = np.array([list(s.counts) for s in self._subs[:len(self.topics)]],
                         dtype=np.int64).reshape(len(self.topics), len(COUNTERS))
        return {c: table[:, i] for i, c in enumerate(COUNTERS)}

    @property
    def errors(self) -> list[str]:
        """What is wrong with the first few rejected samples (in the order they came, up to
        five a topic), as :meth:`~.messages.Codec.decode` explains it."""
        out = []
        for s, topic, codec in zip(self._subs, self.topics, self.codecs, strict=True):
            kept = np.ctypeslib.as_array((ctypes.c_uint8 * (_N_REJECTED * REJECTED_BYTES))
                                         .from_address(s.rejected))
            lengths = np.ctypeslib.as_array((ctypes.c_int64 * _N_REJECTED)
                                            .from_address(s.rej_len))
            for k in range(int(s.n_rejected)):
                n = int(lengths[k])
                raw = bytes(kept[k * REJECTED_BYTES:k * REJECTED_BYTES + min(n, REJECTED_BYTES)])
                try:
                    codec.decode(raw)
                    why = ("rejected by the C decoder, accepted by Codec.decode" if n <=
                           REJECTED_BYTES else f"{n} bytes, the first {REJECTED_BYTES} kept")
                except MalformedSample as exc:
                    why = str(exc)
                out.append(f"{topic.dds_name}: {why}")
        return out[:5]

    def report(self) -> dict[str, dict[str, int]]:
        """Topic -> counter -> value (JSON-serialisable)."""
        counts = self.counts
        return {t.dds_name: {c: int(counts[c][i]) for c in COUNTERS}
                for i, t in enumerate(self.topics)}
