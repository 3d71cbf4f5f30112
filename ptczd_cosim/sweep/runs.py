"""The runs of a sweep and their identity (:func:`plan_runs`, :class:`RunSpec`).

Each run is identified by a hash of everything that determines its result
(:func:`ptczd_cosim.study.system_inputs`: the bytes of the SSD and its SSV files, each FMU's
source hash; plus the parameter values, the stop time, the recorded variables and the metric
settings).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from ..ssp import ScenarioInfo
from ..study import digest, sha256, system_inputs
from .expressions import evaluate_expression
from .spec import SweepSpec

__all__ = ["RunSpec", "plan_runs", "RUN_FORMAT"]

#: version of the run-identity recipe and of the run files (changing either changes every id);
#: 3: records carry ``t_conv_abs``
RUN_FORMAT = 3


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep, everything a worker needs.

    ``parameters`` are the values applied on top of the SSD's bindings (fixed, swept, derived);
    ``swept`` the subset listed in the summary; ``t_control`` the scenario's start of control
    (task time 0 of the metrics, s) and ``t_conv`` the parameter holding the design t_c, or
    the design t_c itself (s) when the spec takes it from the scenario.
    """

    index: int
    run_id: str
    system: str
    fmu_key: str
    parameters: Mapping[str, float]
    swept: Mapping[str, float]
    stop_time: float | None
    record: tuple[str, ...]
    output: str
    t_control: float
    t_conv: str | float
    fmu_dir: str | None = None


def plan_runs(spec: SweepSpec) -> list[RunSpec]:
    """Every run of ``spec`` with its parameters, derived values and identity.

    Raises
    ------
    ValueError
        A parameter the system does not have (or cannot be set), a bad derived expression.
    """
    from ..master.description import read_fmu_info

    ssd = spec.system_path
    structure, files, fmus = system_inputs(ssd, spec.fmu_dir)
    info = ScenarioInfo.from_structure(structure)
    t_control = info.t_control
    t_conv = info.t_conv if spec.t_conv is None else spec.t_conv
    base = structure.parameter_values()
    infos = {c.name: read_fmu_info(ssd.parent / c.source) for c in structure.components}
    for n in (*spec.fixed, *spec.swept):
        comp, _, var = n.partition(".")
        if comp not in infos:
            raise ValueError(
                f"parameter {n!r}: no component {comp!r}; components are {sorted(infos)}"
            )
        infos[comp].settable(var)
    for n in (*spec.recorded, *((spec.t_conv,) if isinstance(spec.t_conv, str) else ())):
        comp, _, var = n.partition(".")
        if comp not in infos:
            raise ValueError(
                f"variable {n!r}: no component {comp!r}; components are {sorted(infos)}"
            )
        infos[comp].variable(var)
    flat = {f"{c}.{v}": x for c, vs in base.items() for v, x in vs.items()}
    fmu_key = sha256(json.dumps(fmus, sort_keys=True).encode())[:16]
    common = {
        "format": RUN_FORMAT,
        "files": files,
        "fmus": fmus,
        "stop_time": None if spec.stop_time is None else repr(float(spec.stop_time)),
        "record": list(spec.recorded),
        "output": spec.output,
        "metrics": {"t_control": repr(t_control),
                    "t_conv": t_conv if isinstance(t_conv, str) else repr(t_conv)},
    }
    runs = []
    for index, point in enumerate(spec.points()):
        params = {**spec.fixed, **point}
        for n, expr in spec.derived.items():
            params[n] = evaluate_expression(expr, {**flat, **params})
        ident = {**common, "parameters": {k: repr(float(v)) for k, v in sorted(params.items())}}
        run_id = digest(ident)[:20]
        runs.append(
            RunSpec(
                index=index,
                run_id=run_id,
                system=str(ssd),
                fmu_key=fmu_key,
                parameters=params,
                swept={n: params[n] for n in spec.swept},
                stop_time=spec.stop_time,
                record=spec.recorded,
                output=spec.output,
                t_control=t_control,
                t_conv=t_conv,
                fmu_dir=None if spec.fmu_dir is None else str(Path(spec.fmu_dir).resolve()),
            )
        )
    ids = [r.run_id for r in runs]
    if len(set(ids)) != len(ids):
        dup = sorted({r.index for r in runs if ids.count(r.run_id) > 1})
        raise ValueError(
            f"runs {dup} have the same inputs (a grid axis repeats a value, or two "
            "draws coincide); each run must differ"
        )
    return runs
