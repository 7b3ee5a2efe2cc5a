"""The step-recording hook: what the stream tracer emits, per filter step, for the hardware model.

Every filter step of the stream tracer (one box test of a BVH node against a sub-stream, one
triangle test against a leaf's surviving rays, one shading sub-stage of the filter stack)
can append one *step record* here. A step record says:

============  ======  =====================================================================
column        dtype   meaning
============  ======  =====================================================================
generation    int64   breadth-first generation of the stream (0 = camera rays)
stage         int64   `Stage`: traversal (box tests), intersection (triangle tests), shading
kernel        int64   `Kernel` (names match `components.kernel_catalogue.KERNELS`)
object        int64   box_test: BVH node index; triangle_test: the triangle's BVH *slot*
                      (scene triangle = ``bvh.prim_order[slot]``, vertices at
                      ``bvh.triangles[slot]``); Lambertian, dielectric and coupled shaders:
                      the material index into ``scene.materials``; shadow, miss, light_hit: -1
offset        int64   first entry of this step's ray ids in the concatenated id array
count         int64   rays that went in (n_in >= 1)
active        int64   rays that came out active
============  ======  =====================================================================

and, in two arrays parallel to each other (``offset .. offset + count``): the ids of the rays
that went in, **in stream order** (the order of the sub-stream the test ran over), and a mask
of which came out active. A ray id is the ray's slot in its generation's input buffer (0 ..
n - 1), so (generation, id) names one ray of one stream pass.

What "active" means per kernel: box_test, the ray's interval meets the node's box (and a
shadow ray is not already occluded), the stable partition moves these to the front;
triangle_test, the ray hit the triangle closer than its closest hit so far and the hit was
written by conditional scatter (no partition follows); shading kernels, the filter's test
passed (the ray is in the extracted sub-stream), which is then partitioned to the front and
shaded. Conservation: in every step, active + inactive = the rays that went in, with no id
duplicated; `StepRecords.conservation_errors` checks it.

Cost with recording off: the compiled kernels take a runtime flag and test it once per filter
step (never per ray), so the overhead is one predictable branch per step.

The record buffer is a set of growable arrays (`RecordBuffer`): compiled code appends with
`record_step` (numba), which grows the arrays by doubling and returns them; the caller keeps
the returned arrays. Hot loops check room (`has_room`, or once per node) and write with
`write_step`, growing (`reserve_records`) outside the loop, because reassigning an array
variable costs numba reference-count updates every time round. `RecordBuffer.records()` returns
the filled part as `StepRecords`; `RecordBuffer.compact()` ends a pass: `PassRecords`, the
narrow columns of `workloads.workload_format.StreamSteps`, without copying the ids.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numba import njit


class Stage(IntEnum):
    """Stage of a filter step (the paper's T / I / S columns of Table 4)."""

    TRAVERSAL = 0
    INTERSECTION = 1
    SHADING = 2


class Kernel(IntEnum):
    """Kernel of a filter step; `KERNEL_NAMES[k]` is the `components.kernel_catalogue` name."""

    BOX_TEST = 0
    TRIANGLE_TEST = 1
    SHADOW = 2
    MISS = 3
    LIGHT_HIT = 4
    LAMBERT_DIRECT = 5
    LAMBERT_INDIRECT = 6
    DIELECTRIC = 7
    COUPLED = 8


#: Catalogue name of each kernel, indexed by `Kernel` value.
KERNEL_NAMES: tuple[str, ...] = (
    "box_test",
    "triangle_test",
    "shadow",
    "miss",
    "light_hit",
    "lambert_direct",
    "lambert_indirect",
    "dielectric",
    "coupled",
)
#: Stage of each kernel, indexed by `Kernel` value.
KERNEL_STAGES: tuple[Stage, ...] = (
    Stage.TRAVERSAL,
    Stage.INTERSECTION,
    *([Stage.SHADING] * 7),
)
STAGE_NAMES: tuple[str, ...] = ("traversal", "intersection", "shading")

# Columns of the step table.
COL_GENERATION = 0
COL_STAGE = 1
COL_KERNEL = 2
COL_OBJECT = 3
COL_OFFSET = 4
COL_COUNT = 5
COL_ACTIVE = 6
STEP_COLUMNS = 7
STEP_COLUMN_NAMES: tuple[str, ...] = (
    "generation",
    "stage",
    "kernel",
    "object",
    "offset",
    "count",
    "active",
)

_INITIAL_STEPS = 1 << 14
_INITIAL_IDS = 1 << 18


@njit(cache=True, nogil=True)
def reserve_records(
    steps: np.ndarray,
    step_total: int,
    ids: np.ndarray,
    active: np.ndarray,
    id_total: int,
    more_steps: int,
    more_ids: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(steps, ids, active) with room for ``more_steps`` more steps of ``more_ids`` ids in
    all: the same arrays when they have it, else copies grown by doubling (filled part kept)."""
    if step_total + more_steps > steps.shape[0]:
        bigger = np.empty((max(2 * steps.shape[0], step_total + more_steps), STEP_COLUMNS),
                          np.int64)  # fmt: skip
        bigger[:step_total] = steps[:step_total]
        steps = bigger
    if id_total + more_ids > ids.shape[0]:
        capacity = max(2 * ids.shape[0], id_total + more_ids)
        bigger_ids = np.empty(capacity, np.int32)
        bigger_ids[:id_total] = ids[:id_total]
        ids = bigger_ids
        bigger_active = np.empty(capacity, np.bool_)
        bigger_active[:id_total] = active[:id_total]
        active = bigger_active
    return steps, ids, active


@njit(cache=True, nogil=True)
def grow_records(
    steps: np.ndarray,
    step_total: int,
    ids: np.ndarray,
    active: np.ndarray,
    id_total: int,
    count: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(steps, ids, active) with room for one more step of ``count`` rays (`reserve_records`)."""
    return reserve_records(steps, step_total, ids, active, id_total, 1, count)


@njit(cache=True, nogil=True)
def has_room(steps: np.ndarray, step_total: int, ids: np.ndarray, id_total: int,
             count: int) -> bool:  # fmt: skip
    """True when the record arrays hold one more step of ``count`` rays (see `grow_records`)."""
    return step_total < steps.shape[0] and id_total + count <= ids.shape[0]


@njit(cache=True, nogil=True)
def write_step(
    steps: np.ndarray,
    step_total: int,
    ids: np.ndarray,
    active: np.ndarray,
    id_total: int,
    generation: int,
    stage: int,
    kernel: int,
    obj: int,
    order: np.ndarray,
    mask: np.ndarray,
    begin: int,
    end: int,
) -> None:
    """Write one step into arrays with room for it (`has_room`): rays ``order[begin:end]``
    went in, ``mask[begin:end]`` came out active. The caller adds 1 to its step total and
    ``end - begin`` to its id total."""
    count = end - begin
    active_count = 0
    for k in range(count):
        ids[id_total + k] = order[begin + k]
        flag = mask[begin + k]
        active[id_total + k] = flag
        active_count += flag
    write_row(steps, step_total, id_total, generation, stage, kernel, obj, count, active_count)


@njit(cache=True, nogil=True, inline="always")
def write_row(
    steps: np.ndarray,
    step_total: int,
    id_total: int,
    generation: int,
    stage: int,
    kernel: int,
    obj: int,
    count: int,
    active_count: int,
) -> None:
    """Write one step's row (its ids and mask already written at ``id_total`` onwards)."""
    steps[step_total, COL_GENERATION] = generation
    steps[step_total, COL_STAGE] = stage
    steps[step_total, COL_KERNEL] = kernel
    steps[step_total, COL_OBJECT] = obj
    steps[step_total, COL_OFFSET] = id_total
    steps[step_total, COL_COUNT] = count
    steps[step_total, COL_ACTIVE] = active_count


@njit(cache=True, nogil=True, inline="always")
def record_step(
    steps: np.ndarray,
    step_total: int,
    ids: np.ndarray,
    active: np.ndarray,
    id_total: int,
    generation: int,
    stage: int,
    kernel: int,
    obj: int,
    order: np.ndarray,
    mask: np.ndarray,
    begin: int,
    end: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Append one step: rays ``order[begin:end]`` went in, ``mask[begin:end]`` came out active.

    Grows (by doubling) and returns (steps, ids, active); the caller adds 1 to its step total
    and ``end - begin`` to its id total. (Hot loops call `has_room` / `grow_records` /
    `write_step` instead, so that the arrays are reassigned only when they grow: every
    reassignment of an array variable costs numba reference-count updates.)
    """
    if not has_room(steps, step_total, ids, id_total, end - begin):
        steps, ids, active = grow_records(steps, step_total, ids, active, id_total, end - begin)
    write_step(steps, step_total, ids, active, id_total, generation, stage, kernel, obj,
               order, mask, begin, end)  # fmt: skip
    return steps, ids, active


@dataclass(frozen=True)
class StepRecords:
    """The filter steps of one stream pass (or several concatenated): see the module docstring.

    ``steps`` (S, 7) int64 with the columns `STEP_COLUMN_NAMES`; ``ray_ids`` (R,) int32 and
    ``active`` (R,) bool, the concatenated per-step ids and masks.
    """

    steps: np.ndarray
    ray_ids: np.ndarray
    active: np.ndarray

    def __len__(self) -> int:
        return int(self.steps.shape[0])

    def column(self, name: str) -> np.ndarray:
        """One column of the step table by name (e.g. ``"kernel"``)."""
        return self.steps[:, STEP_COLUMN_NAMES.index(name)]

    def step_ids(self, step: int | np.integer) -> tuple[np.ndarray, np.ndarray]:
        """(ray ids that went in, in stream order; mask of which came out active) of a step."""
        offset = int(self.steps[step, COL_OFFSET])
        count = int(self.steps[step, COL_COUNT])
        return self.ray_ids[offset : offset + count], self.active[offset : offset + count]

    def conservation_errors(self) -> list[str]:
        """Steps breaking conservation: empty input, ids duplicated, a miscounted active set,
        or ids not tiling the id array. Empty when every step conserves its rays."""
        errors: list[str] = []
        expected_offset = 0
        for step in range(len(self)):
            offset = int(self.steps[step, COL_OFFSET])
            count = int(self.steps[step, COL_COUNT])
            ids, mask = self.step_ids(step)
            if offset != expected_offset:
                errors.append(f"step {step}: offset {offset}, expected {expected_offset}")
            expected_offset = offset + count
            if count < 1 or ids.shape[0] != count:
                errors.append(f"step {step}: {count} rays went in")
            if np.unique(ids).shape[0] != ids.shape[0]:
                errors.append(f"step {step}: a ray id appears twice")
            if int(mask.sum()) != int(self.steps[step, COL_ACTIVE]):
                errors.append(f"step {step}: active count differs from the mask")
        if expected_offset != self.ray_ids.shape[0]:
            errors.append("ray-id array longer than the steps cover")
        return errors

    def lane_totals(self, simd_width: int) -> dict[str, tuple[int, int]]:
        """Per stage: (lanes used = sum of n_in, lanes offered = sum of N ceil(n_in / N))."""
        stage = self.steps[:, COL_STAGE]
        count = self.steps[:, COL_COUNT]
        offered = simd_width * ((count + simd_width - 1) // simd_width)
        return {
            name: (int(count[stage == s].sum()), int(offered[stage == s].sum()))
            for s, name in enumerate(STAGE_NAMES)
        }


@njit(cache=True, nogil=True)
def _compact_steps(
    steps: np.ndarray, step_total: int, id_total: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The filled step table as exact-size narrow columns and CSR offsets (see
    `PassRecords`); the offsets are empty (length 0) when the steps do not tile the ids in
    order."""
    generation = np.empty(step_total, np.int16)
    stage = np.empty(step_total, np.int8)
    kernel = np.empty(step_total, np.int8)
    object_id = np.empty(step_total, np.int32)
    offsets = np.empty(step_total + 1, np.int64)
    position = 0
    for s in range(step_total):
        generation[s] = steps[s, COL_GENERATION]
        stage[s] = steps[s, COL_STAGE]
        kernel[s] = steps[s, COL_KERNEL]
        object_id[s] = steps[s, COL_OBJECT]
        if steps[s, COL_OFFSET] != position:
            return generation, stage, kernel, object_id, offsets[:0]
        offsets[s] = position
        position += steps[s, COL_COUNT]
    offsets[step_total] = position
    if position != id_total:
        return generation, stage, kernel, object_id, offsets[:0]
    return generation, stage, kernel, object_id, offsets


@dataclass(frozen=True, eq=False)
class PassRecords:
    """The filter steps of one traced pass, compacted: exact-size narrow columns (the
    `workloads.workload_format.StreamSteps` layout), made once when the pass ends.

    ``generation`` int16, ``stage`` int8, ``kernel`` int8, ``object_id`` int32 (S,);
    ``ray_offsets`` int64 (S + 1,) CSR offsets into ``ray_ids`` int32 (R,) and ``active``
    bool (R,). ~16 B per step + 5 B per id, a third of the growable table's bytes, so a pass
    in flight costs little memory and few fresh pages.
    """

    generation: np.ndarray
    stage: np.ndarray
    kernel: np.ndarray
    object_id: np.ndarray
    ray_offsets: np.ndarray
    ray_ids: np.ndarray
    active: np.ndarray

    @property
    def step_total(self) -> int:
        return int(self.generation.shape[0])

    @property
    def id_total(self) -> int:
        return int(self.ray_ids.shape[0])

    def __len__(self) -> int:
        return self.step_total

    def records(self) -> StepRecords:
        """The steps as the tracer's step table (`StepRecords`: a new (S, 7) int64 table; the
        ids and mask are these records' arrays, not copies)."""
        count = np.diff(self.ray_offsets)
        cumulative = np.concatenate(([0], np.cumsum(self.active, dtype=np.int64)))
        table = np.empty((self.step_total, STEP_COLUMNS), np.int64)
        table[:, COL_GENERATION] = self.generation
        table[:, COL_STAGE] = self.stage
        table[:, COL_KERNEL] = self.kernel
        table[:, COL_OBJECT] = self.object_id
        table[:, COL_OFFSET] = self.ray_offsets[:-1]
        table[:, COL_COUNT] = count
        table[:, COL_ACTIVE] = cumulative[self.ray_offsets[1:]] - cumulative[self.ray_offsets[:-1]]
        return StepRecords(table, self.ray_ids, self.active)


class RecordBuffer:
    """Growable storage the compiled kernels append step records to (see `record_step`)."""

    def __init__(self) -> None:
        self.steps = np.empty((_INITIAL_STEPS, STEP_COLUMNS), np.int64)
        self.ids = np.empty(_INITIAL_IDS, np.int32)
        self.active = np.empty(_INITIAL_IDS, np.bool_)
        self.step_total = 0
        self.id_total = 0

    def update(
        self,
        steps: np.ndarray,
        step_total: int,
        ids: np.ndarray,
        active: np.ndarray,
        id_total: int,
    ) -> None:
        """Take back the (possibly regrown) arrays and totals a compiled kernel returned."""
        self.steps, self.ids, self.active = steps, ids, active
        self.step_total, self.id_total = int(step_total), int(id_total)

    def reset(self) -> None:
        """Empty the buffer, keeping its arrays (and their grown capacity) for reuse."""
        self.step_total = 0
        self.id_total = 0

    def compact(self) -> PassRecords:
        """The filled part as `PassRecords`, and an empty buffer of the same capacity.

        The step table is copied into narrow columns; the id and mask arrays are handed over
        (the records view their filled part; the buffer takes new arrays, so no id is
        copied), unless less than a quarter of them is filled, when the filled part is copied.
        """
        columns = _compact_steps(self.steps, self.step_total, self.id_total)
        if columns[4].shape[0] != self.step_total + 1:
            raise ValueError("recorded steps do not tile the ray-id array in order")
        ids, active = self.ids[: self.id_total], self.active[: self.id_total]
        if 4 * self.id_total < self.ids.shape[0]:
            ids, active = ids.copy(), active.copy()
        else:
            self.ids = np.empty_like(self.ids)
            self.active = np.empty_like(self.active)
        self.reset()
        return PassRecords(*columns, ids, active)

    def records(self) -> StepRecords:
        """A copy of the filled part."""
        return StepRecords(
            self.steps[: self.step_total].copy(),
            self.ids[: self.id_total].copy(),
            self.active[: self.id_total].copy(),
        )


__all__ = [
    "KERNEL_NAMES",
    "KERNEL_STAGES",
    "STAGE_NAMES",
    "STEP_COLUMN_NAMES",
    "Kernel",
    "PassRecords",
    "RecordBuffer",
    "Stage",
    "StepRecords",
    "grow_records",
    "has_room",
    "record_step",
    "reserve_records",
    "write_row",
    "write_step",
]
