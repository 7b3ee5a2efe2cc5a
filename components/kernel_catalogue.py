"""The kernel catalogue: for each kernel, its scalar code, phases, op mix and dataflow graph.

Nothing here is typed in by hand: each kernel's op counts and graph come from running its
scalar implementation (`workloads.scalar_kernels`) on traced inputs (`workloads.op_counting`),
and its cycles from list scheduling that graph (`components.kernel_schedule`).

The example inputs are a small random scene and stream (seeded) built so that every outcome of
every kernel occurs. A kernel's ops depend only on the path an element takes (its *outcome*),
never on the values, and :func:`outcome_traces` checks that: all elements with one outcome must
record the same trace structure.

Per-element figures exclude the ``setup`` phase, which runs once per stream step (scene data
broadcast into the lanes); :func:`setup_ops` gives it, and :func:`op_mix` can spread it over a
step's elements. ``python -m components.kernel_catalogue`` prints the table.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np

from components.kernel_schedule import (
    PHASE_APPLIES_TO,
    PHASE_ORDER,
    DagNode,
    ExecutionUnitsConfig,
    IntegerUnits,
    KernelSchedule,
    schedule_kernel,
)
from workloads import scalar_kernels as sk
from workloads.op_counting import (
    CATEGORIES,
    KernelMemory,
    Trace,
    table6,
)

# Material slots of the example scene.
LAMBERT, DIELECTRIC, COUPLED = 0, 1, 2


@dataclass(frozen=True)
class KernelSpec:
    """One kernel: its name, stage, phases and how to run it on element ``i`` of a memory."""

    name: str
    stage: str
    phases: tuple[str, ...]
    run: Callable[[KernelMemory, int], str]
    description: str


def _shading(
    kernel: Callable[..., str], material: int | None
) -> Callable[[KernelMemory, int], str]:
    if material is None:
        return lambda mem, i: kernel(mem, i, i)
    return lambda mem, i: kernel(mem, i, i, material, i)


KERNELS: dict[str, KernelSpec] = {
    spec.name: spec
    for spec in (
        KernelSpec(
            "box_test",
            "traversal",
            ("setup", "test", "partition"),
            lambda mem, i: sk.box_test(mem, i, 0),
            "ray/AABB slab test (1/d from the ray record)",
        ),
        KernelSpec(
            "triangle_test",
            "intersection",
            ("setup", "test", "partition"),
            lambda mem, i: sk.triangle_test(mem, i, 0, 5),
            "Woop–Benthin–Wald watertight test, conditional scatter of t, prim, u, v",
        ),
        KernelSpec(
            "shadow",
            "shading",
            ("test", "partition", "shade"),
            _shading(sk.shadow, None),
            "extract shadow rays; add contribution if unoccluded",
        ),
        KernelSpec(
            "miss",
            "shading",
            ("setup", "test", "partition", "shade"),
            _shading(sk.miss, None),
            "extract misses; add throughput × background",
        ),
        KernelSpec(
            "light_hit",
            "shading",
            ("test", "partition", "shade"),
            _shading(sk.light_hit, None),
            "extract light hits; add emission when seen and counted",
        ),
        KernelSpec(
            "lambert_direct",
            "shading",
            ("setup", "test", "partition", "shade"),
            _shading(sk.lambert_direct, LAMBERT),
            "Lambertian: shadow ray to a light sample",
        ),
        KernelSpec(
            "lambert_indirect",
            "shading",
            ("setup", "test", "partition", "shade"),
            _shading(sk.lambert_indirect, LAMBERT),
            "Lambertian: cosine-sampled continuation",
        ),
        KernelSpec(
            "dielectric",
            "shading",
            ("setup", "test", "partition", "shade"),
            _shading(sk.dielectric, DIELECTRIC),
            "clear dielectric: Fresnel-chosen reflect or refract",
        ),
        KernelSpec(
            "coupled",
            "shading",
            ("setup", "test", "partition", "shade"),
            _shading(sk.coupled, COUPLED),
            "Ashikhmin–Shirley: lobe choice, sample, weight",
        ),
    )
}


def kernel_spec(name: str) -> KernelSpec:
    """The catalogue entry of kernel ``name`` (KeyError naming the known kernels otherwise)."""
    if name not in KERNELS:
        raise KeyError(f"unknown kernel {name!r}; known: {', '.join(KERNELS)}")
    return KERNELS[name]


# -- example inputs -------------------------------------------------------------------------


def _unit(rng: np.random.Generator, count: int) -> np.ndarray:
    v = rng.normal(size=(count, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _alias_table(weights: np.ndarray) -> np.ndarray:
    """Walker/Vose alias table (probability, alias) per column for ``weights``."""
    count = len(weights)
    scaled = weights / weights.sum() * count
    probability = np.ones(count)
    alias = np.arange(count, dtype=np.float64)
    small = [i for i in range(count) if scaled[i] < 1.0]
    large = [i for i in range(count) if scaled[i] >= 1.0]
    while small and large:
        s, g = small.pop(), large.pop()
        probability[s], alias[s] = scaled[s], g
        scaled[g] -= 1.0 - scaled[s]
        (small if scaled[g] < 1.0 else large).append(g)
    return np.stack([probability, alias], axis=1)


def example_arrays(count: int = 256, seed: int = 0) -> dict[str, np.ndarray]:
    """A small random scene and a stream of ``count`` rays exercising every kernel outcome."""
    rng = np.random.default_rng(seed)
    rays = count
    origin = rng.uniform(-1.0, 1.0, size=(rays, 3))
    # Aim half the rays at the example triangle so the triangle test hits often.
    triangle = np.array([[-0.5, -0.5, 2.0], [0.6, -0.4, 2.2], [0.0, 0.7, 1.9]])
    target = triangle.mean(axis=0) + rng.uniform(-0.6, 0.6, size=(rays, 3))
    direction = target - origin
    random_dirs = _unit(rng, rays)
    direction = np.where(rng.random((rays, 1)) < 0.5, direction, random_dirs)
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    with np.errstate(divide="ignore"):
        inv_direction = 1.0 / direction
    prims = 8
    prim = rng.integers(-1, prims, size=rays).astype(np.float64)
    hit_t = np.where(rng.random(rays) < 0.8, rng.uniform(1.0, 6.0, rays), np.inf)
    hit = np.stack([hit_t, prim, rng.random(rays), rng.random(rays)], axis=1)
    flags = (
        (rng.random(rays) < 0.5).astype(np.int64) * sk.FLAG_SHADOW
        + (rng.random(rays) < 0.5).astype(np.int64) * sk.FLAG_COUNT_EMISSION
        + rng.integers(0, 5, rays) * sk.DEPTH_ONE
    )
    prim_material = np.array([LAMBERT, DIELECTRIC, COUPLED, LAMBERT, DIELECTRIC, COUPLED, 0, 2])
    prim_light = np.array([-1, 0, -1, 1, -1, -1, 0, 1], dtype=np.float64)
    light_tris = 4
    light_v0 = rng.uniform(-1.0, 1.0, size=(light_tris, 3)) + np.array([0.0, 0.0, 3.0])
    edge1 = rng.uniform(-0.5, 0.5, size=(light_tris, 3))
    edge2 = rng.uniform(-0.5, 0.5, size=(light_tris, 3))
    light_normal_raw = np.cross(edge1, edge2)
    light_normal = light_normal_raw / np.linalg.norm(light_normal_raw, axis=1, keepdims=True)
    area = 0.5 * np.linalg.norm(light_normal_raw, axis=1)
    emission = rng.uniform(0.5, 5.0, size=(light_tris, 3))
    power = emission.mean(axis=1) * area
    pick = power / power.sum()
    albedo = np.array([0.7, 0.5, 0.3])
    coupled = sk.coupled_constants([0.4, 0.3, 0.2], [0.3, 0.3, 0.35], 40.0)
    ior = 1.5
    stream = rng.permutation(rays).astype(np.int64)
    return {
        "stream.ray_id": stream,
        "stream.active_ray_id": stream.copy(),
        "ray.origin": origin,
        "ray.direction": direction,
        "ray.inv_direction": inv_direction,
        "ray.t_min": np.full(rays, 1e-4),
        "ray.hit": hit,
        "ray.throughput": rng.uniform(0.1, 1.0, size=(rays, 3)),
        "ray.contribution": rng.uniform(0.0, 2.0, size=(rays, 3)),
        "ray.pixel": rng.integers(0, 16, rays).astype(np.int64),
        "ray.flags": flags,
        "sample.strategy": rng.random(rays),
        "sample.light": rng.random((rays, 4)),
        "sample.lobe": rng.random(rays),
        "sample.direction": rng.random((rays, 2)),
        "node.box": np.array([[-0.4, -0.3, 0.5, 0.6, 0.5, 1.8]]),
        "tri.vertices": triangle.reshape(1, 9),
        "prim.normal": _unit(rng, prims),
        "prim.material": prim_material.astype(np.float64),
        "prim.light": prim_light,
        "light.emission": emission[:2],
        "light_tri.count": np.array([float(light_tris)]),
        "light_tri.alias": _alias_table(pick),
        "light_tri.v0": light_v0,
        "light_tri.edge1": edge1,
        "light_tri.edge2": edge2,
        "light_tri.normal": -np.abs(light_normal),  # facing down towards the shading points
        "light_tri.emission": emission,
        "light_tri.pdf_area": pick / area,
        "material.lambert": np.array([[*albedo, *(albedo / math.pi)]] * 3),
        "material.dielectric": np.array([[ior, 1.0 / ior]] * 3),
        "material.coupled": np.array([coupled] * 3),
        "scene.background": np.array([[0.2, 0.3, 0.5]]),
        "frame.radiance": np.zeros((16, 3)),
        "out.origin": np.zeros((rays, 3)),
        "out.direction": np.zeros((rays, 3)),
        "out.inv_direction": np.zeros((rays, 3)),
        "out.t_min": np.zeros(rays),
        "out.hit": np.zeros((rays, 4)),
        "out.throughput": np.zeros((rays, 3)),
        "out.contribution": np.zeros((rays, 3)),
        "out.pixel": np.zeros(rays, dtype=np.int64),
        "out.flags": np.zeros(rays, dtype=np.int64),
    }


# -- traces, op mix, graphs -----------------------------------------------------------------


@cache
def outcome_traces(name: str, count: int = 256, seed: int = 0) -> dict[str, Trace]:
    """One representative trace per outcome of kernel ``name`` on the example inputs.

    Raises ``RuntimeError`` if two elements with the same outcome recorded different traces
    (a kernel whose ops depend on values, not only on its path).
    """
    spec = kernel_spec(name)
    arrays = example_arrays(count, seed)
    traces: dict[str, Trace] = {}
    for i in range(count):
        trace = Trace()
        outcome = spec.run(KernelMemory(arrays, trace), i)
        if outcome not in traces:
            traces[outcome] = trace
        elif traces[outcome].signature() != trace.signature():
            raise RuntimeError(f"{name}: outcome {outcome!r} has value-dependent ops")
    return dict(sorted(traces.items()))


def outcomes(name: str) -> tuple[str, ...]:
    """Outcome names of kernel ``name`` (``"inactive"`` for elements its filter rejects)."""
    return tuple(outcome_traces(name))


def _per_element_counts(trace: Trace) -> dict[str, int]:
    counts = dict.fromkeys(CATEGORIES, 0)
    for op in trace.ops:
        if PHASE_APPLIES_TO.get(op.phase) != "step":
            counts[op.kind] += 1
    return counts


def op_mix_by_outcome(name: str) -> dict[str, dict[str, int]]:
    """Per-element op counts by category for each outcome (setup phase excluded)."""
    return {o: _per_element_counts(t) for o, t in outcome_traces(name).items()}


def setup_ops(name: str) -> dict[str, int]:
    """Ops of the kernel's ``setup`` phase: once per stream step (scene-data broadcasts)."""
    trace = next(iter(outcome_traces(name).values()))
    return trace.counts("setup")


def op_mix(
    name: str,
    outcome_fractions: Mapping[str, float] | None = None,
    elements_per_step: float | None = None,
) -> dict[str, float]:
    """Expected ops per element by category, for the given fraction of each outcome.

    ``outcome_fractions`` maps outcome names to weights (normalised here; default: the
    kernel's single outcome, or an error if it has several). With ``elements_per_step``, the
    setup phase's ops are spread over that many elements.
    """
    by_outcome = op_mix_by_outcome(name)
    if outcome_fractions is None:
        if len(by_outcome) != 1:
            raise ValueError(f"{name} has outcomes {sorted(by_outcome)}: give their fractions")
        outcome_fractions = dict.fromkeys(by_outcome, 1.0)
    unknown = set(outcome_fractions) - set(by_outcome)
    if unknown:
        raise KeyError(f"{name}: unknown outcomes {sorted(unknown)}; known {sorted(by_outcome)}")
    total = float(sum(outcome_fractions.values()))
    if total <= 0.0 or any(v < 0 for v in outcome_fractions.values()):
        raise ValueError("outcome fractions must be ≥ 0 with a positive sum")
    mix = dict.fromkeys(CATEGORIES, 0.0)
    for outcome, weight in outcome_fractions.items():
        for category, count in by_outcome[outcome].items():
            mix[category] += count * weight / total
    if elements_per_step:
        for category, count in setup_ops(name).items():
            mix[category] += count / elements_per_step
    return mix


def kernel_dag(name: str, outcome: str) -> list[DagNode]:
    """The dataflow graph of one element of kernel ``name`` taking path ``outcome``."""
    trace = outcome_traces(name)[outcome]
    return [
        DagNode(
            id=op.id,
            kind=op.kind,
            preds=op.operands,
            phase=op.phase,
            access=op.access if op.kind == "scatter_gather" else -1,
            address_preds=op.address_operands,
        )
        for op in trace.ops
    ]


def kernel_schedule(
    name: str,
    outcome: str,
    units: ExecutionUnitsConfig | None = None,
    integer_units: IntegerUnits | str = "ray_engine",
) -> KernelSchedule:
    """List schedule of kernel ``name`` on path ``outcome`` (phases in `PHASE_ORDER`)."""
    nodes = kernel_dag(name, outcome)
    present = {n.phase for n in nodes}
    phases = [p for p in PHASE_ORDER if p in present]
    return schedule_kernel(nodes, units, integer_units, phases)


def union_dag(name: str, paths: Sequence[str] | None = None) -> list[DagNode]:
    """The ops of several paths of kernel ``name`` executed by one masked SIMD group.

    A group whose lanes take different paths (some reflect, some refract) steps through every
    path present, with the other lanes masked off. The paths' common prefix (the ops before
    they diverge) is kept once; each further path's remaining ops are appended with fresh ids
    (code after a join is not merged, so this bounds masked execution from above).
    ``paths`` defaults to every outcome of the kernel.
    """
    names = list(outcome_traces(name)) if paths is None else list(paths)
    if not names:
        raise ValueError("union_dag needs at least one path")
    merged: list[DagNode] = []
    # Each merged path: its structural keys and where its ops went in ``merged``.
    done: list[tuple[list[tuple[object, ...]], dict[int, int]]] = []
    for outcome in names:
        path = kernel_dag(name, outcome)
        keys: list[tuple[object, ...]] = [(n.kind, n.phase, n.preds, n.address_preds) for n in path]
        common, remap = 0, {}
        for other_keys, other_map in done:
            length = 0
            while length < min(len(keys), len(other_keys)) and keys[length] == other_keys[length]:
                length += 1
            if length > common:
                common, remap = length, {i: other_map[i] for i in range(length)}
        access_offset = 1 + max((n.access for n in merged), default=-1)
        for n in path[common:]:
            remap[n.id] = len(merged)
            merged.append(
                DagNode(
                    id=len(merged),
                    kind=n.kind,
                    preds=tuple(remap[p] for p in n.preds),
                    phase=n.phase,
                    access=n.access + access_offset if n.access >= 0 else -1,
                    address_preds=tuple(remap[p] for p in n.address_preds),
                )
            )
        done.append((keys, remap))
    return merged


def union_schedule(
    name: str,
    paths: Sequence[str] | None = None,
    units: ExecutionUnitsConfig | None = None,
    integer_units: IntegerUnits | str = "ray_engine",
) -> KernelSchedule:
    """List schedule of :func:`union_dag` (a group executing every path in ``paths``)."""
    nodes = union_dag(name, paths)
    present = {n.phase for n in nodes}
    phases = [p for p in PHASE_ORDER if p in present]
    return schedule_kernel(nodes, units, integer_units, phases)


def step_cycles(
    name: str,
    elements: int,
    active: int,
    simd_width: int,
    units: ExecutionUnitsConfig | None = None,
    integer_units: IntegerUnits | str = "ray_engine",
    shade_paths: Sequence[str] | None = None,
) -> int:
    """Cycles of one stream step of kernel ``name``, ignoring memory contention.

    Setup once; test and partition over ``ceil(elements / simd_width)`` back-to-back groups;
    the shade phase over ``ceil(active / simd_width)`` groups executing ``shade_paths``
    (default: every path, i.e. fully divergent groups), with a barrier between phases.
    """
    if elements < 0 or active < 0 or active > elements or simd_width < 1:
        raise ValueError("need 0 <= active <= elements and simd_width >= 1")
    schedule = union_schedule(name, shade_paths, units, integer_units)
    groups = {
        "setup": 1 if elements else 0,
        "test": math.ceil(elements / simd_width),
        "partition": math.ceil(elements / simd_width),
        "shade": math.ceil(active / simd_width),
    }
    return schedule.cycles(groups)


def step_op_counts(
    name: str,
    elements: int,
    active: int,
    shade_fractions: Mapping[str, float] | None = None,
) -> dict[str, float]:
    """Ops by category that one stream step of kernel ``name`` issues (per lane-element).

    Setup once; test and partition for each of ``elements``; the shade phase for each of
    ``active``: the expected ops over ``shade_fractions`` (outcome → weight, useful work), or by
    default every path's ops (:func:`union_dag`: what a masked SIMD group issues).
    """
    if elements < 0 or active < 0 or active > elements:
        raise ValueError("need 0 <= active <= elements")
    counts = dict.fromkeys(CATEGORIES, 0.0)
    trace = next(iter(outcome_traces(name).values()))
    for op in trace.ops:
        if op.phase == "setup" and elements:
            counts[op.kind] += 1
        elif op.phase in ("test", "partition"):
            counts[op.kind] += elements
    if shade_fractions is None:
        shade = Counter(n.kind for n in union_dag(name) if n.phase == "shade")
        for kind, count in shade.items():
            counts[kind] += count * active
    else:
        total = float(sum(shade_fractions.values()))
        if total <= 0.0 or any(v < 0 for v in shade_fractions.values()):
            raise ValueError("shade fractions must be ≥ 0 with a positive sum")
        traces = outcome_traces(name)
        for outcome, weight in shade_fractions.items():
            if outcome not in traces:
                raise KeyError(f"{name}: unknown outcome {outcome!r}; known {sorted(traces)}")
            for kind, count in traces[outcome].counts("shade").items():
                counts[kind] += count * active * weight / total
    return counts


# -- the table --------------------------------------------------------------------------------

_SHORT = {
    "load": "ld",
    "store": "st",
    "add_sub": "+-",
    "mul": "*",
    "reciprocal": "1/x",
    "sqrt": "sqrt",
    "compare": "cmp",
    "bitmask": "bit",
    "scatter_gather": "s/g",
    "partition": "part",
}


def table_rows(
    units: ExecutionUnitsConfig | None = None,
) -> list[dict[str, object]]:
    """One row per (kernel, outcome): per-element op counts and schedule figures."""
    rows: list[dict[str, object]] = []
    for name in KERNELS:
        for outcome, counts in op_mix_by_outcome(name).items():
            ray = kernel_schedule(name, outcome, units, "ray_engine")
            filt = kernel_schedule(name, outcome, units, "filter_engine")
            per_element = [p for p in ray.phases if PHASE_APPLIES_TO[p.phase] != "step"]
            filt_element = [p for p in filt.phases if PHASE_APPLIES_TO[p.phase] != "step"]
            rows.append(
                {
                    "kernel": name,
                    "outcome": outcome,
                    **counts,
                    **{f"t6_{k}": v for k, v in table6(counts).items()},
                    "setup_ops": sum(setup_ops(name).values()),
                    "latency": sum(p.latency_cycles for p in per_element),
                    "ii": sum(p.initiation_interval for p in per_element),
                    "setup_latency": ray.latency_cycles
                    - sum(p.latency_cycles for p in per_element),
                    "fe_latency": sum(p.latency_cycles for p in filt_element),
                    "fe_ii": sum(p.initiation_interval for p in filt_element),
                    "bottleneck": "/".join(
                        f"{p.phase[0]}:{p.bottleneck_unit}" for p in per_element
                    ),
                }
            )
    return rows


def format_table(rows: Sequence[Mapping[str, object]]) -> str:
    """The catalogue table as fixed-width text."""
    columns = [
        "kernel",
        "outcome",
        *CATEGORIES,
        "setup_ops",
        "latency",
        "ii",
        "fe_latency",
        "fe_ii",
        "bottleneck",
    ]
    headers = {c: _SHORT.get(c, c) for c in columns}
    headers.update(setup_ops="setup", latency="lat", fe_latency="lat_fe", fe_ii="ii_fe")
    widths = {c: max(len(headers[c]), *(len(str(r[c])) for r in rows)) for c in columns}
    lines = [
        " ".join(
            headers[c].rjust(widths[c])
            if c not in ("kernel", "outcome", "bottleneck")
            else headers[c].ljust(widths[c])
            for c in columns
        )
    ]
    for r in rows:
        lines.append(
            " ".join(
                str(r[c]).rjust(widths[c])
                if c not in ("kernel", "outcome", "bottleneck")
                else str(r[c]).ljust(widths[c])
                for c in columns
            )
        )
    return "\n".join(lines)


def main() -> None:
    units = ExecutionUnitsConfig()
    print("Per-element op counts (setup phase = once per stream step, shown as 'setup'),")
    print("latency and II in cycles per SIMD group at the default execution units;")
    print("lat/ii: address arithmetic on the AGUs (ray_engine); lat_fe/ii_fe: on the filter")
    print("engine's units (Table 7 baseline). Phases summed: test + partition (+ shade).")
    print()
    print(format_table(table_rows(units)))
    print()
    print("Kernel-control micro-code (all paths, masked): latency / II per phase, cycles")
    print("(ray_engine | filter_engine). Shade runs on active groups only.")
    print()
    header = f"{'kernel':<17}" + "".join(f"{p:>22}" for p in PHASE_ORDER)
    print(header)
    for name in KERNELS:
        ray = union_schedule(name, None, units, "ray_engine")
        filt = union_schedule(name, None, units, "filter_engine")
        cells = []
        for phase in PHASE_ORDER:
            try:
                r, f = ray.phase(phase), filt.phase(phase)
            except KeyError:
                cells.append(f"{'-':>22}")
                continue
            text = (
                f"{r.latency_cycles}/{r.initiation_interval} | "
                f"{f.latency_cycles}/{f.initiation_interval}"
            )
            cells.append(f"{text:>22}")
        print(f"{name:<17}" + "".join(cells))


if __name__ == "__main__":
    main()
