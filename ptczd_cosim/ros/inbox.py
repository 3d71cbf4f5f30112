"""What one side receives: the newest valid sample of each subscribed topic, and counts of the
samples it did not use.

Each sample is decoded by its topic's :class:`~.messages.Codec`; a sample that does not decode
(wrong length, non-finite values, a malformed or foreign payload) is rejected and counted as
``malformed``. A valid sample is *pending* (kept by its stamp) until the side uses it; one
whose stamp is not newer than the last used sample of its topic, or is pending already, is
counted as
``duplicate`` (the same stamp) or ``late`` (an older one) and dropped, so no sample is used
twice and time never runs backwards; pending samples older than the one used are dropped as
``skipped``.
"""

from __future__ import annotations

import time

import numpy as np

from ..realtime.part import Route
from .config import TopicSpec
from .dds import DdsNode
from .messages import MalformedSample

__all__ = ["Inbox", "COUNTERS"]

#: the counters of each subscribed topic
COUNTERS = ("received", "used", "duplicate", "late", "skipped", "malformed")


class Inbox:
    """The subscribed topics of a :class:`~.dds.DdsNode`, decoded into the side's inputs.

    Parameters
    ----------
    node : DdsNode
    frame_id : str
        Expected ``header.frame_id``.
    input_names : sequence of str
        The side's input vector (:meth:`~.config.DdsBinding.inputs`).
    keep : int
        Pending samples kept per topic (the oldest beyond are dropped as ``skipped``).
    """

    def __init__(self, node: DdsNode, frame_id: str, input_names, keep: int = 64) -> None:
        self.node = node
        self.topics: tuple[TopicSpec, ...] = node.subscribed
        self.codecs = [t.codec(frame_id) for t in self.topics]
        self.routes = [Route([(i, name, f, o) for i, targets in enumerate(t.targets)
                              for name, f, o in targets], input_names) for t in self.topics]
        n = len(self.topics)
        self.keep = int(keep)
        self.counts = {c: np.zeros(n, dtype=np.int64) for c in COUNTERS}
        self.last_used = np.full(n, -(1 << 62), dtype=np.int64)
        #: per topic: stamp -> (values, arrival ns, transport ns), oldest first
        self.pending: list[dict[int, tuple[np.ndarray, int, int]]] = [{} for _ in range(n)]
        self.last_arrival_ns = 0
        self.errors: list[str] = []  # the first few rejections, for the report

    def poll(self) -> int:
        """Take every sample waiting; the number of valid new ones."""
        new = 0
        for i, codec in enumerate(self.codecs):
            queue = self.pending[i]
            for data, info in self.node.take(i):
                if not info.valid_data:  # a writer left or disposed: no data
                    continue
                now = time.monotonic_ns()
                self.counts["received"][i] += 1
                try:
                    stamp, values = codec.decode(data)
                except MalformedSample as exc:
                    self.counts["malformed"][i] += 1
                    if len(self.errors) < 5:
                        self.errors.append(f"{self.topics[i].dds_name}: {exc}")
                    continue
                if stamp <= self.last_used[i] or stamp in queue:
                    same = stamp == self.last_used[i] or stamp in queue
                    self.counts["duplicate" if same else "late"][i] += 1
                    continue
                if queue and stamp < next(reversed(queue)):  # out of order: keep them sorted
                    queue[stamp] = (values, now, time.time_ns() - int(info.source_timestamp))
                    self.pending[i] = queue = dict(sorted(queue.items()))
                else:
                    queue[stamp] = (values, now, time.time_ns() - int(info.source_timestamp))
                while len(queue) > self.keep:
                    del queue[next(iter(queue))]
                    self.counts["skipped"][i] += 1
                self.last_arrival_ns = now
                new += 1
        return new

    def complete(self) -> int | None:
        """The oldest stamp every topic has a pending sample of, or None."""
        first = self.pending[0]
        for stamp in first:
            if all(stamp in q for q in self.pending[1:]):
                return stamp
        return None

    def newest(self) -> int | None:
        """The newest pending stamp of any topic (None: nothing pending)."""
        stamps = [next(reversed(q)) for q in self.pending if q]
        return max(stamps) if stamps else None

    def arrival(self, stamp: int) -> tuple[int, int]:
        """``(arrival, transport)`` in ns of the first topic's pending sample of ``stamp``:
        monotonic time it was taken, and its source timestamp to then."""
        _, arrival, transport = self.pending[0][stamp]
        return arrival, transport

    def use(self, inputs: np.ndarray, stamp: int) -> None:
        """Write the pending samples of ``stamp`` into ``inputs``, mark them used and drop the
        older ones (``skipped``)."""
        for i, route in enumerate(self.routes):
            queue = self.pending[i]
            item = queue.pop(stamp, None)
            if item is None:
                continue
            for old in [s for s in queue if s < stamp]:
                del queue[old]
                self.counts["skipped"][i] += 1
            route.apply(item[0], inputs)
            self.last_used[i] = stamp
            self.counts["used"][i] += 1

    def discard(self, stamp: int) -> None:
        """Drop the pending samples of ``stamp`` unused (counted as ``late``)."""
        for i, queue in enumerate(self.pending):
            if queue.pop(stamp, None) is not None:
                self.counts["late"][i] += 1

    def newest_complete_not_after(self, stamp: int) -> int | None:
        """The newest stamp ``<= stamp`` every topic has pending (None: none)."""
        best = None
        for s in self.pending[0]:
            if s <= stamp and all(s in q for q in self.pending[1:]):
                best = s
        return best

    def report(self) -> dict[str, dict[str, int]]:
        """Topic -> counter -> value (JSON-serialisable)."""
        return {t.dds_name: {c: int(self.counts[c][i]) for c in COUNTERS}
                for i, t in enumerate(self.topics)}
