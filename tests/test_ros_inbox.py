"""The C side of the DDS loop's inbox (``ptczd_cosim/ros/loop.c``) without DDS: samples are
handed to it through a ``dds_take`` of our own, so that every byte string and every order of
stamps can be tried.

Two independent references:

* :meth:`~ptczd_cosim.ros.messages.Codec.decode` (Python) for what decodes: the C decoder
  accepts exactly the samples Codec.decode accepts, with the same stamp and values bit for bit,
  over samples with any doubles (NaN and infinities among them), their truncations, byte flips
  and appended bytes;
* a model of the inbox's rules written here from its documentation (a dict of pending samples
  per topic) for the counters and what is used.
"""

from __future__ import annotations

import ctypes
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("cyclonedds")

from ptczd_cosim.ros.config import load_binding  # noqa: E402
from ptczd_cosim.ros.inbox import COUNTERS, Inbox  # noqa: E402
from ptczd_cosim.ros.messages import MalformedSample  # noqa: E402
from ptczd_cosim.ssp import read_ssd  # noqa: E402
from ptczd_cosim.study import model_path  # noqa: E402

_libc = ctypes.CDLL(None)
_libc.malloc.restype, _libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
_FREE = ctypes.cast(_libc.free, ctypes.c_void_p).value


class _Container(ctypes.Structure):
    _fields_ = [("usample", ctypes.c_void_p), ("usample_size", ctypes.c_size_t)]


class _Info(ctypes.Structure):  # dds_sample_info_t
    _fields_ = [("sample_state", ctypes.c_int32), ("view_state", ctypes.c_int32),
                ("instance_state", ctypes.c_int32), ("valid_data", ctypes.c_bool),
                ("source_timestamp", ctypes.c_int64), ("instance_handle", ctypes.c_uint64),
                ("publication_handle", ctypes.c_uint64)] + [
        (f"u{i}", ctypes.c_uint32) for i in range(5)]


_TAKE = ctypes.CFUNCTYPE(ctypes.c_int32, ctypes.c_int32, ctypes.POINTER(ctypes.c_void_p),
                         ctypes.POINTER(_Info), ctypes.c_size_t, ctypes.c_uint32)
_WRITE = ctypes.CFUNCTYPE(ctypes.c_int32, ctypes.c_int32, ctypes.c_void_p)
_WAIT = ctypes.CFUNCTYPE(ctypes.c_int32, ctypes.c_int32, ctypes.c_void_p, ctypes.c_size_t,
                         ctypes.c_int64)


class FakeNode:
    """A DdsNode's face to the inbox, without DDS: ``queue(topic, data)`` puts a sample where
    ``dds_take`` finds it (in the C layout the Python binding's sertype gives, the bytes in
    memory the inbox frees with ``dds_free``)."""

    def __init__(self, binding, side: str) -> None:
        self.side = side
        self.subscribed, self.published = binding.subscribed(side), binding.published(side)
        self.reader_refs = list(range(1, len(self.subscribed) + 1))
        self.writer_refs = list(range(101, 101 + len(self.published)))
        self.waitset_ref = 0
        self.queues = {r: [] for r in self.reader_refs}
        self.written: list[tuple[int, bytes]] = []
        self.wait_calls, self.wait_limit = 0, None
        self.on_wait = None  # called on each dds_waitset_wait, e.g. to queue a sample

        def take(reader, buf, info, bufsz, maxs):
            q = self.queues[reader]
            n = min(len(q), maxs, bufsz)
            for i in range(n):
                data, valid = q.pop(0)
                c = ctypes.cast(buf[i], ctypes.POINTER(_Container)).contents
                p = _libc.malloc(max(1, len(data)))
                ctypes.memmove(p, data, len(data))
                c.usample, c.usample_size = p, len(data)
                info[i].valid_data = valid
                info[i].source_timestamp = 0
            return n

        def write(writer, sample):
            c = ctypes.cast(sample, ctypes.POINTER(_Container)).contents
            self.written.append((writer, ctypes.string_at(c.usample, c.usample_size)))
            return 0

        def wait(waitset, xs, nxs, timeout):
            """``wait_limit`` unset: nothing comes (0). Set: something came (1) up to that
            many calls, then 0."""
            self.wait_calls += 1
            if self.on_wait is not None:
                self.on_wait()
            if self.wait_limit is None or self.wait_calls >= self.wait_limit:
                return 0
            return 1

        self._callbacks = (_WRITE(write), _TAKE(take), _WAIT(wait))

    def c_functions(self):
        return (*(ctypes.cast(f, ctypes.c_void_p).value for f in self._callbacks), _FREE)

    def queue(self, topic: int, data: bytes, valid: bool = True) -> None:
        self.queues[self.reader_refs[topic]].append((data, valid))


class FakePart:
    def __init__(self, binding, side: str) -> None:
        self.input_names, self.output_names = binding.inputs(side), binding.outputs(side)


@pytest.fixture(scope="module")
def binding():
    ssd = model_path("cdr_lissajous")
    return load_binding(ssd.parent / "dds" / "cdr_lissajous.toml", read_ssd(ssd))


def _inbox(binding, side: str, keep: int = 64) -> tuple[Inbox, FakeNode]:
    node = FakeNode(binding, side)
    return Inbox(node, binding.frame_id, FakePart(binding, side), keep=keep), node


def _mutations(data: st.DataObject, raw: bytes) -> bytes:
    kind = data.draw(st.sampled_from(["truncate", "flip", "append"]))
    if kind == "truncate":
        return raw[:data.draw(st.integers(0, len(raw) - 1))]
    if kind == "flip":
        i = data.draw(st.integers(0, len(raw) - 1))
        return raw[:i] + bytes([raw[i] ^ data.draw(st.integers(1, 255))]) + raw[i + 1:]
    return raw + data.draw(st.binary(min_size=1, max_size=24))


@pytest.mark.parametrize("side", ["controller", "robot"])
@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_c_decoder_accepts_what_codec_decode_accepts(binding, side, data):
    """Every subscribed topic of either side: a sample and its mutations decode in C exactly
    when Codec.decode decodes them, to the same stamp and the same values (seen through the
    route into the inputs, bit for bit); a rejected one is counted malformed and explained."""
    inbox, node = _inbox(binding, side)
    t = data.draw(st.integers(0, len(inbox.topics) - 1))
    codec = inbox.codecs[t]
    values = np.array(data.draw(st.lists(st.floats(width=64), min_size=len(codec.fields),
                                         max_size=len(codec.fields))))
    stamp = data.draw(st.integers(0, 2**31 * 10**9 - 1))
    raw = codec.encode(stamp, values)
    if data.draw(st.booleans()):
        raw = _mutations(data, raw)
    try:
        want_stamp, want = codec.decode(raw)
    except MalformedSample as exc:
        want_stamp, reason = None, str(exc)
    node.queue(t, raw)
    assert inbox.poll() == (want_stamp is not None)
    counts = {c: int(v[t]) for c, v in inbox.counts.items()}
    if want_stamp is None:
        assert counts["malformed"] == 1 and inbox.newest() is None
        assert inbox.errors == [f"{inbox.topics[t].dds_name}: {reason}"]
        return
    assert counts["malformed"] == 0 and inbox.newest() == want_stamp
    inbox.use(want_stamp)
    expected = np.zeros(len(inbox.inputs))
    inbox.routes[t].apply(want, expected)
    touched = inbox.routes[t].dst
    np.testing.assert_array_equal(inbox.inputs[touched].view(np.int64),
                                  expected[touched].view(np.int64))


class Model:
    """The inbox's rules (inbox.py's docstring), one topic."""

    def __init__(self, keep: int) -> None:
        self.keep, self.pending, self.last_used = keep, {}, None
        self.counts = dict.fromkeys(COUNTERS, 0)

    def sample(self, stamp: int) -> None:
        self.counts["received"] += 1
        if stamp in self.pending or stamp == self.last_used:
            self.counts["duplicate"] += 1
        elif self.last_used is not None and stamp < self.last_used:
            self.counts["late"] += 1
        else:
            self.pending[stamp] = True
            self.pending = dict(sorted(self.pending.items()))
            while len(self.pending) > self.keep:
                del self.pending[next(iter(self.pending))]
                self.counts["skipped"] += 1

    def use(self, stamp: int) -> None:
        if stamp not in self.pending:
            return
        older = [s for s in self.pending if s < stamp]
        self.counts["skipped"] += len(older)
        for s in [*older, stamp]:
            del self.pending[s]
        self.last_used = stamp
        self.counts["used"] += 1


@settings(max_examples=200, deadline=None)
@given(keep=st.integers(1, 5),
       events=st.lists(st.tuples(st.booleans(), st.integers(0, 12)), max_size=60))
def test_counters_and_pending_follow_the_rules(binding, keep, events):
    """A random stream of samples (repeated, out of order, older than the one used) and uses
    on the robot's one topic: the C inbox's counters, its pending stamps and what it uses
    equal the model's after every event."""
    inbox, node = _inbox(binding, "robot", keep=keep)
    codec, model = inbox.codecs[0], Model(keep)
    for is_use, k in events:
        stamp = k * 1_000_000
        if is_use:
            model.use(stamp)
            inbox.use(stamp)
        else:
            node.queue(0, codec.encode(stamp, np.full(len(codec.fields), float(k))))
            inbox.poll()
            model.sample(stamp)
        assert {c: int(v[0]) for c, v in inbox.counts.items()} == model.counts
        assert inbox.complete() == next(iter(model.pending), None)
        assert inbox.newest() == (max(model.pending) if model.pending else None)
        if is_use and model.last_used == stamp:
            assert inbox.inputs[inbox.routes[0].dst].tolist() == [float(k)] * len(codec.fields)


def test_invalid_samples_are_not_counted_and_sets_complete_across_topics(binding):
    """A sample without data (a writer left) is freed and ignored; a set is complete when
    every topic has its stamp, and the newest complete one not after a stamp is found."""
    inbox, node = _inbox(binding, "controller")
    node.queue(0, b"", valid=False)
    assert inbox.poll() == 0 and inbox.counts["received"].sum() == 0
    for k in (1, 2, 3):
        for t, codec in enumerate(inbox.codecs):
            if k == 2 and t == 1:
                continue  # the set of 2 misses a topic
            node.queue(t, codec.encode(k, np.zeros(len(codec.fields))))
    assert inbox.poll() == 3 * len(inbox.codecs) - 1
    assert inbox.complete() == 1
    assert inbox.newest_complete_not_after(2) == 1
    assert inbox.newest_complete_not_after(3) == 3
    inbox.discard(1)
    assert inbox.complete() == 3 and inbox.counts["late"].tolist() == [1] * len(inbox.codecs)
    assert inbox.arrival(3)[0] > 0
    with pytest.raises(KeyError):
        inbox.arrival(7)


def test_keep_below_one_is_refused(binding):
    with pytest.raises(ValueError, match="keep = 0; expected at least 1"):
        _inbox(binding, "robot", keep=0)


def test_a_set_that_never_completes_returns_to_python_within_a_period(binding):
    """Tip samples keep coming, the rest of the set never does: the controller's C cycle comes
    back (nothing used) after about a period instead of waiting on forever, so that Python sees
    Ctrl-C and the robot's leaving. Without that bound it would wait until the fake wait set
    gives up after 5,000 calls."""
    from ptczd_cosim.ros.inbox import WAITED

    inbox, node = _inbox(binding, "controller")
    codec, k = inbox.codecs[0], iter(range(1, 10**6))
    node.on_wait = lambda: node.queue(0, codec.encode(next(k), np.zeros(len(codec.fields))))
    node.wait_limit = 5000
    for set_spin, due in ((0, False), (300_000, False), (300_000, True)):
        node.wait_calls = 0
        inbox.last_arrival_ns = time.monotonic_ns()
        # due: as if a set had been used most of a period ago, the next one due (spin)
        inbox.struct.last_tip_ns = time.monotonic_ns() - 900_000 if due else 0
        rc, j, out = inbox.controller_cycle(0, 10**12, 1_000_000, set_spin)
        assert (rc, j, int(out[0])) == (WAITED, 0, 0)
        assert 0 < node.wait_calls < node.wait_limit
    assert inbox.counts["received"][0] > 0 and inbox.complete() is None
