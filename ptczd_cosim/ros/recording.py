"""A result written as an MCAP file with ROS 2 message encodings (Foxglove and PlotJuggler open
it as it is).

:func:`write_mcap` writes, for every recorded point, one message per topic of a binding
(:mod:`.config`), at log time ``t`` (ns of simulation time), on the ROS 2 topic name
(``/tip``), with the ``ros2msg`` schema of :func:`~.messages.schema_text` and ``cdr`` message
encoding, serialised by ``mcap-ros2-support`` (a serialiser independent of this package's
codec). Each field takes the column of its source connector when the result has it, else that
of the first input it feeds (a controller-side result records the inputs it was given); a
topic with no column at all is left out and named in the returned list. A paced run also gets
``/ptczd/timing`` (a Vector3Stamped: wake-up latency, compute time in s, missed 0/1).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._checks import require_extra
from .._io import atomic_write, failed_name
from ..results import SimulationResult
from .config import DdsBinding
from .messages import schema_text

__all__ = ["write_mcap", "write_run", "TIMING_TOPIC"]

#: the topic of a paced run's per-period timing
TIMING_TOPIC = "/ptczd/timing"


def _columns(result: SimulationResult, source: str, targets) -> str | None:
    names = set(result.names)
    if source in names:
        return source
    return next((t for t, _, _ in targets if t in names), None)


def write_mcap(result: SimulationResult, binding: DdsBinding, path: str | Path) -> list[str]:
    """Write ``result`` as an MCAP file of ``binding``'s topics; the topics left out (no column
    in the result)."""
    require_extra("ros", "an MCAP recording", "mcap", "mcap_ros2")
    from mcap_ros2.writer import Writer

    path = Path(path)
    t = result.time
    stamps = np.round(t * 1e9).astype(np.int64)
    plans, left_out = [], []
    for spec in binding.topics:
        cols = [_columns(result, s, tg) for s, tg in zip(spec.sources, spec.targets,
                                                          strict=True)]
        if not any(cols):
            left_out.append(spec.name)
            continue
        plans.append((spec, cols))
    timing = all(c in result.names for c in ("rt.latency", "rt.compute", "rt.missed"))

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            writer = Writer(f)
            schemas = {}
            for spec, _ in plans:
                if spec.msg not in schemas:
                    schemas[spec.msg] = writer.register_msgdef(spec.msg, schema_text(spec.msg))
            vec = "geometry_msgs/msg/Vector3Stamped"
            if timing and vec not in schemas:
                schemas[vec] = writer.register_msgdef(vec, schema_text(vec))
            arrays = [(spec, [None if c is None else result[c] for c in cols])
                      for spec, cols in plans]
            for i, stamp in enumerate(stamps):
                sec, nsec = divmod(int(stamp), 1_000_000_000)
                header = {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": binding.frame_id}
                for spec, cols in arrays:
                    writer.write_message(f"/{spec.name}", schemas[spec.msg],
                                         _message(spec, cols, i, header), log_time=int(stamp),
                                         publish_time=int(stamp), sequence=i)
                if timing:
                    writer.write_message(TIMING_TOPIC, schemas[vec], {
                        "header": header, "vector": {
                            "x": float(result["rt.latency"][i]),
                            "y": float(result["rt.compute"][i]),
                            "z": float(result["rt.missed"][i])}},
                        log_time=int(stamp), publish_time=int(stamp), sequence=i)
            writer.finish()

    atomic_write(path, write)
    return left_out


def write_run(result: SimulationResult, out: Path, mcap: Path | None, system: str | Path,
              binding: str | Path | None) -> Path:
    """Write a command's result to ``out`` (``.csv`` or ``.npz``) and, with ``mcap``, as an
    MCAP file of the topics of ``binding`` (resolved against ``system``); a result that did
    not complete goes under the ``.failed`` names. The path of the result written."""
    target = out if result.completed else failed_name(out)
    target.parent.mkdir(parents=True, exist_ok=True)
    if target.suffix == ".csv":
        result.to_csv(target)
    else:
        result.to_npz(target)
    if mcap is not None:
        from ..ssp import open_system
        from .config import load_binding

        with open_system(system) as (structure, _):
            loaded = load_binding(binding, structure)
        write_mcap(result, loaded, mcap if result.completed else failed_name(mcap))
    return target


def _message(spec, cols, i: int, header: dict) -> dict:
    values = [0.0 if c is None else float(c[i]) for c in cols]
    if spec.msg == "sensor_msgs/msg/JointState":
        seqs = {"position": [], "velocity": [], "effort": []}
        n = 1 + max(f.index for f in spec.fields)
        for s in seqs:
            if any(f.field == s for f in spec.fields):
                seqs[s] = [0.0] * n
        for f, v in zip(spec.fields, values, strict=True):
            seqs[f.field][f.index] = v
        names = list(spec.names) if spec.names else [f"joint_{k + 1}" for k in range(n)]
        return {"header": header, "name": names, **seqs}
    body: dict[str, dict[str, float]] = {}
    sub = "point" if spec.msg.endswith("PointStamped") else "vector"
    body[sub] = {"x": 0.0, "y": 0.0, "z": 0.0}
    for f, v in zip(spec.fields, values, strict=True):
        body[sub][f.field.split(".")[1]] = v
    return {"header": header, **body}
