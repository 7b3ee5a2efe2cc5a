"""The ray-stream workload: per-filter-step records of one stream, and their files on disk.

This is the contract between the functional tracer (which writes it) and the timing model
(which replays it); ``workloads/README.md`` documents it for both sides.

In memory, `StreamSteps` holds the steps of one stream pass (all its generations) as flat
columns, one entry per filter step, plus CSR offsets into one concatenated ray-id array:

=============  =========  ==================================================================
column         dtype      meaning
=============  =========  ==================================================================
generation     int16      breadth-first generation (0 = camera rays; secondary rays are >= 1)
stage          int8       `workloads.recorder.Stage`: 0 traversal, 1 intersection, 2 shading
kernel         int8       `workloads.recorder.Kernel` (names in `KERNEL_NAMES`)
object_id      int32      box_test: BVH node; triangle_test: triangle BVH slot; material
                          shaders: material index; shadow / miss / light_hit: -1
ray_offsets    int64      (steps + 1,) CSR offsets: step s took ``ray_ids[o[s]:o[s+1]]``
ray_ids        int32      ids that went in, in stream order (slot in the generation's buffer)
active         bool       parallel to ``ray_ids``: which came out active
=============  =========  ==================================================================

On disk, one file per stream (``streams/stream_NNNNNN.srw``)::

    bytes 0-7    magic  b"SRWSTEP\\0"
    bytes 8-11   format version, uint32 little-endian (`FORMAT_VERSION`)
    bytes 12-15  header length H, uint32 little-endian
    bytes 16..   header: H bytes of UTF-8 JSON (stream id, counts, meta, column table)
    then         each column's payload, zlib-compressed, in the header's column order

Column encodings (``workloads/README.md`` has the table). Version 2 stores a stream that
follows the tracer's discipline by *replay* (`replay_steps`): ``replayed`` offsets and ids
(only each segment's ray count is stored), ``replayed_delta`` object ids (LEB128 zigzag
differences from a predicted object) and ``kernel`` stages (none stored); any other stream,
and every version-1 file, uses ``raw`` (little-endian bytes), ``delta`` (wrapping first
differences in an unsigned dtype: object ids), ``counts`` (the CSR offsets as per-step
counts), ``derived`` (ray ids: a per-step source code, and only the ids that no neighbouring
step determines; see `SOURCE_LITERAL`); the active mask is ``bits`` (`numpy.packbits` little
bit order) in both. Each column carries a CRC-32 (version 2: of its payload; version 1: of its
decoded canonical bytes), so corruption is detected and named. A workload directory holds
these files, a summary table ``summary.csv`` (per-stream totals) and ``manifest.json`` (scene,
settings, seed, format and code version); `WorkloadWriter` writes one stream at a time, so a
frame never sits in RAM.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np
from numba import njit

from workloads.recorder import (
    COL_COUNT,
    COL_GENERATION,
    COL_KERNEL,
    COL_OBJECT,
    COL_OFFSET,
    COL_STAGE,
    KERNEL_NAMES,
    KERNEL_STAGES,
    STAGE_NAMES,
    Stage,
    StepRecords,
)

if TYPE_CHECKING:
    from scenes.model import RenderSettings, Scene
    from workloads.bvh import BVH
    from workloads.tracer import PassResult

#: Version of the per-stream file layout and of the manifest that the writer writes.
FORMAT_VERSION = 2
#: Versions the reader reads (version 2 added the ``replayed`` and ``kernel`` encodings).
READABLE_VERSIONS = (1, 2)
#: First eight bytes of every stream file.
STREAM_MAGIC = b"SRWSTEP\0"
#: ``format`` value of a workload manifest.
MANIFEST_FORMAT = "streamray-workload"
MANIFEST_NAME = "manifest.json"
SUMMARY_NAME = "summary.csv"
STREAMS_DIR = "streams"
#: zlib level: 1 is ~4x faster than the default and loses little on delta-coded ids.
ZLIB_LEVEL = 1
#: Generation from which a ray counts as secondary (Table 4 is for secondary rays).
FIRST_SECONDARY_GENERATION = 1

_PREAMBLE = struct.Struct("<8sII")

#: In-memory dtype of each step column (the ray columns are below).
STEP_COLUMN_DTYPES: dict[str, np.dtype[Any]] = {
    "generation": np.dtype(np.int16),
    "stage": np.dtype(np.int8),
    "kernel": np.dtype(np.int8),
    "object_id": np.dtype(np.int32),
}
RAY_OFFSETS_DTYPE = np.dtype(np.int64)
RAY_IDS_DTYPE = np.dtype(np.int32)
ACTIVE_DTYPE = np.dtype(np.bool_)
#: Every column of a stream file, in file order.
COLUMN_NAMES: tuple[str, ...] = (*STEP_COLUMN_DTYPES, "ray_offsets", "ray_ids", "active")


def stream_file_name(stream_id: int) -> str:
    """File name of stream ``stream_id`` inside the workload's streams directory."""
    return f"stream_{stream_id:06d}.srw"


@dataclass(eq=False)
class StreamSteps:
    """The filter steps of one stream (every generation), as columns; see the module docstring.

    ``meta`` holds JSON-able facts about the stream that the steps do not (its tile, sample
    index, rays per generation, ...).
    """

    stream_id: int
    generation: np.ndarray
    stage: np.ndarray
    kernel: np.ndarray
    object_id: np.ndarray
    ray_offsets: np.ndarray
    ray_ids: np.ndarray
    active: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name, dtype in STEP_COLUMN_DTYPES.items():
            setattr(self, name, np.ascontiguousarray(getattr(self, name), dtype=dtype))
        self.ray_offsets = np.ascontiguousarray(self.ray_offsets, dtype=RAY_OFFSETS_DTYPE)
        self.ray_ids = np.ascontiguousarray(self.ray_ids, dtype=RAY_IDS_DTYPE)
        self.active = np.ascontiguousarray(self.active, dtype=ACTIVE_DTYPE)
        steps = self.generation.shape[0]
        for name in ("stage", "kernel", "object_id"):
            if getattr(self, name).shape != (steps,):
                raise ValueError(f"column {name} has shape {getattr(self, name).shape}, "
                                 f"expected ({steps},)")  # fmt: skip
        if self.ray_offsets.shape != (steps + 1,):
            raise ValueError(f"ray_offsets has shape {self.ray_offsets.shape}, "
                             f"expected ({steps + 1},)")  # fmt: skip
        if self.active.shape != self.ray_ids.shape:
            raise ValueError("active and ray_ids differ in length")

    @property
    def step_count(self) -> int:
        return int(self.generation.shape[0])

    @property
    def ray_id_count(self) -> int:
        return int(self.ray_ids.shape[0])

    def __len__(self) -> int:
        return self.step_count

    @property
    def n_in(self) -> np.ndarray:
        """(steps,) int64: rays that went into each step."""
        return np.diff(self.ray_offsets)

    @property
    def n_active(self) -> np.ndarray:
        """(steps,) int64: rays that came out active from each step."""
        if self.step_count == 0:
            return np.zeros(0, np.int64)
        cumulative = np.concatenate(([0], np.cumsum(self.active, dtype=np.int64)))
        return cumulative[self.ray_offsets[1:]] - cumulative[self.ray_offsets[:-1]]

    def step(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """(ids that went in, in stream order; mask of which came out active) of one step."""
        begin, end = int(self.ray_offsets[index]), int(self.ray_offsets[index + 1])
        return self.ray_ids[begin:end], self.active[begin:end]

    def kernel_name(self, index: int) -> str:
        return KERNEL_NAMES[int(self.kernel[index])]

    def columns(self) -> dict[str, np.ndarray]:
        """Every column by name, in file order."""
        return {name: getattr(self, name) for name in COLUMN_NAMES}

    def equals(self, other: StreamSteps) -> bool:
        """True when every column, the stream id and the meta are identical."""
        return (
            self.stream_id == other.stream_id
            and self.meta == other.meta
            and all(
                a.dtype == b.dtype and np.array_equal(a, b)
                for a, b in zip(self.columns().values(), other.columns().values(), strict=True)
            )
        )

    def structure_errors(self) -> list[str]:
        """What breaks the record's invariants (empty when none): CSR offsets start at 0, grow
        by >= 1 per step and end at the id count; ids are >= 0 and not repeated within a step;
        kernel and stage codes are known and agree; generations are >= 0."""
        errors: list[str] = []
        offsets = self.ray_offsets
        if offsets[0] != 0 or offsets[-1] != self.ray_id_count:
            errors.append(
                f"ray_offsets run from {offsets[0]} to {offsets[-1]}, "
                f"expected 0 to {self.ray_id_count}"
            )
        empty = np.flatnonzero(np.diff(offsets) < 1)
        if empty.size:
            errors.append(f"step {int(empty[0])}: no ray went in ({empty.size} such steps)")
        if self.ray_id_count and int(self.ray_ids.min()) < 0:
            errors.append("a ray id is negative")
        if self.step_count and int(self.generation.min()) < 0:
            errors.append("a generation is negative")
        kernels = self.kernel.astype(np.int64)
        if self.step_count and (kernels.min() < 0 or kernels.max() >= len(KERNEL_NAMES)):
            errors.append(f"a kernel code is outside 0..{len(KERNEL_NAMES) - 1}")
        else:
            expected_stage = np.asarray([int(s) for s in KERNEL_STAGES], np.int8)[kernels]
            wrong = np.flatnonzero(expected_stage != self.stage)
            if wrong.size:
                errors.append(f"step {int(wrong[0])}: stage does not match its kernel")
        if not errors and self.step_count:
            duplicated = _first_duplicate_step(self.ray_ids, offsets)
            if duplicated >= 0:
                errors.append(f"step {duplicated}: a ray id appears twice")
        return errors

    @classmethod
    def empty(cls, stream_id: int, meta: Mapping[str, Any] | None = None) -> StreamSteps:
        """A stream with no steps."""
        return cls(
            stream_id,
            np.zeros(0, np.int16),
            np.zeros(0, np.int8),
            np.zeros(0, np.int8),
            np.zeros(0, np.int32),
            np.zeros(1, np.int64),
            np.zeros(0, np.int32),
            np.zeros(0, np.bool_),
            dict(meta or {}),
        )

    @classmethod
    def concatenate(
        cls, stream_id: int, parts: list[StreamSteps], meta: Mapping[str, Any] | None = None
    ) -> StreamSteps:
        """One stream made of several parts' steps, in order (e.g. one part per generation)."""
        if not parts:
            return cls.empty(stream_id, meta)
        ids = [p.ray_ids for p in parts]
        bases = np.cumsum([0] + [p.ray_id_count for p in parts[:-1]])
        offsets = [np.zeros(1, np.int64)] + [
            p.ray_offsets[1:] + base for p, base in zip(parts, bases, strict=True)
        ]
        return cls(
            stream_id,
            np.concatenate([p.generation for p in parts]),
            np.concatenate([p.stage for p in parts]),
            np.concatenate([p.kernel for p in parts]),
            np.concatenate([p.object_id for p in parts]),
            np.concatenate(offsets),
            np.concatenate(ids),
            np.concatenate([p.active for p in parts]),
            dict(meta or {}),
        )


@njit(cache=True, nogil=True)
def _first_duplicate_step(ray_ids: np.ndarray, offsets: np.ndarray) -> int:
    """The first step in which some (non-negative) id appears twice, or -1: one pass, with
    the last step each id was seen in."""
    if ray_ids.shape[0] == 0:
        return -1
    seen = np.full(ray_ids.max() + 1, -1, np.int64)
    for s in range(offsets.shape[0] - 1):
        for k in range(offsets[s], offsets[s + 1]):
            if seen[ray_ids[k]] == s:
                return s
            seen[ray_ids[k]] = s
    return -1


def steps_from_records(
    stream_id: int, records: StepRecords, meta: Mapping[str, Any] | None = None
) -> StreamSteps:
    """The adapter from the tracer's record buffer (`workloads.recorder.StepRecords`: a step
    table with offset / count / active-count columns) to this format's columns."""
    table = records.steps
    count = table[:, COL_COUNT]
    offsets = np.concatenate(([0], np.cumsum(count, dtype=np.int64)))
    if not np.array_equal(offsets[:-1], table[:, COL_OFFSET]) or offsets[-1] != len(
        records.ray_ids
    ):
        raise ValueError("recorded steps do not tile the ray-id array in order")
    return StreamSteps(
        int(stream_id),
        table[:, COL_GENERATION],
        table[:, COL_STAGE],
        table[:, COL_KERNEL],
        table[:, COL_OBJECT],
        offsets,
        records.ray_ids,
        records.active,
        dict(meta or {}),
    )


def pass_meta(result: PassResult, tile_index: int) -> dict[str, Any]:
    """Meta of one traced pass: its tile (index in the image's stream grid, corner, size),
    sample index, and rays per generation."""
    tile = result.tile
    return {
        "tile_index": int(tile_index),
        "tile_x": tile.x0,
        "tile_y": tile.y0,
        "tile_width": tile.width,
        "tile_height": tile.height,
        "sample": int(result.sample),
        "rays": int(sum(result.generation_rays)),
        "generation_rays": [int(n) for n in result.generation_rays],
    }


def steps_from_pass(stream_id: int, result: PassResult, tile_index: int) -> StreamSteps:
    """The records of a pass traced with ``record=True`` (`StreamTracer.trace_pass`).

    The columns are the pass's compacted records themselves (no copy): the `StreamSteps`
    shares its arrays with ``result.recorder``."""
    records = result.recorder
    if records is None:
        raise ValueError("the pass was traced without recording")
    return StreamSteps(
        int(stream_id),
        records.generation,
        records.stage,
        records.kernel,
        records.object_id,
        records.ray_offsets,
        records.ray_ids,
        records.active,
        pass_meta(result, tile_index),
    )


def stream_id_of(tile_index: int, sample: int, spp: int) -> int:
    """Stream id of the pass of stream tile ``tile_index`` at sample ``sample``: tile-major,
    so the id names the same pass whether the frame was sampled or traced whole."""
    return int(tile_index) * int(spp) + int(sample)


# --------------------------------------------------------------------------- stream files


def _unsigned_for(values: np.ndarray) -> np.dtype[Any]:
    """The narrowest of uint16 / uint32 / uint64 holding every value of a non-negative array."""
    top = int(values.max()) if values.size else 0
    for dtype in (np.uint16, np.uint32):
        if top <= np.iinfo(dtype).max:
            return np.dtype(dtype)
    return np.dtype(np.uint64)


#: How a step's ray ids are stored (the ``derived`` encoding of ``ray_ids``): most steps take
#: exactly what a neighbouring step produced, so only the others' ids are stored.
SOURCE_LITERAL = 0  # ids stored
SOURCE_ARANGE = 1  # 0, 1, ..., n - 1 (a generation's first traversal and shading steps)
SOURCE_SAME = 2  # the previous step's ids (a leaf's second and later triangle tests)
SOURCE_ACTIVE = 3  # the previous step's active ids, in order (near child; first triangle)
SOURCE_INACTIVE = 4  # the previous step's inactive ids, in order (the next shading filter)


@njit(cache=True, nogil=True)
def _derive_sources(offsets: np.ndarray, ids: np.ndarray, active: np.ndarray,
                    sources: np.ndarray) -> int:  # fmt: skip
    """Fill ``sources`` (one `SOURCE_*` code per step); returns the count of literal ids."""
    literal = 0
    for s in range(offsets.shape[0] - 1):
        begin, end = offsets[s], offsets[s + 1]
        n = end - begin
        code = SOURCE_ARANGE
        for k in range(n):
            if ids[begin + k] != k:
                code = SOURCE_LITERAL
                break
        if code == SOURCE_LITERAL and s > 0:
            previous = offsets[s - 1]
            if end - begin == begin - previous:
                code = SOURCE_SAME
                for k in range(n):
                    if ids[previous + k] != ids[begin + k]:
                        code = SOURCE_LITERAL
                        break
            for wanted, candidate in ((True, SOURCE_ACTIVE), (False, SOURCE_INACTIVE)):
                if code != SOURCE_LITERAL:
                    break
                j = begin
                matches = True
                for k in range(previous, begin):
                    if active[k] == wanted:
                        if j >= end or ids[j] != ids[k]:
                            matches = False
                            break
                        j += 1
                if matches and j == end:
                    code = candidate
        sources[s] = code
        if code == SOURCE_LITERAL:
            literal += n
    return literal


@njit(cache=True, nogil=True)
def _gather_literal(offsets: np.ndarray, ids: np.ndarray, sources: np.ndarray,
                    literal: np.ndarray) -> None:  # fmt: skip
    j = 0
    for s in range(offsets.shape[0] - 1):
        if sources[s] == SOURCE_LITERAL:
            for k in range(offsets[s], offsets[s + 1]):
                literal[j] = ids[k]
                j += 1


@njit(cache=True, nogil=True)
def rebuild_ray_ids(offsets: np.ndarray, sources: np.ndarray, active: np.ndarray,
                    literal: np.ndarray, out: np.ndarray) -> int:  # fmt: skip
    """Inverse of the ``derived`` encoding: fill ``out`` with every step's ids. Returns -1 on
    success, else the first step whose source is invalid (corrupt data)."""
    j = 0
    for s in range(offsets.shape[0] - 1):
        begin, end = offsets[s], offsets[s + 1]
        code = sources[s]
        if code == SOURCE_LITERAL:
            if j + end - begin > literal.shape[0]:
                return s
            for k in range(begin, end):
                out[k] = literal[j]
                j += 1
        elif code == SOURCE_ARANGE:
            for k in range(begin, end):
                out[k] = k - begin
        elif s > 0 and code == SOURCE_SAME and end - begin == begin - offsets[s - 1]:
            for k in range(begin, end):
                out[k] = out[offsets[s - 1] + k - begin]
        elif s > 0 and SOURCE_ACTIVE <= code <= SOURCE_INACTIVE:
            wanted = code == SOURCE_ACTIVE
            m = begin
            for k in range(offsets[s - 1], begin):
                if active[k] == wanted:
                    if m >= end:
                        return s
                    out[m] = out[k]
                    m += 1
            if m != end:
                return s
        else:
            return s
    return -1 if j == literal.shape[0] else offsets.shape[0] - 1


_KERNEL_BOX = 0  # workloads.recorder.Kernel.BOX_TEST
_KERNEL_TRIANGLE = 1  # workloads.recorder.Kernel.TRIANGLE_TEST
_ENTRY_ROOT = 0
_ENTRY_NEAR = 1
_ENTRY_FAR = 2


@njit(cache=True, nogil=True)
def replay_steps(generation: np.ndarray, kernel: np.ndarray, active: np.ndarray,
                 segment_counts: np.ndarray, object_codes: np.ndarray, offsets: np.ndarray,
                 ids: np.ndarray, object_id: np.ndarray, check: bool) -> int:  # fmt: skip
    """The ``replayed`` encoding: a stream's offsets, ray ids and object ids from its kernels,
    generations and active mask, by re-running the tracer's stream discipline.

    A *segment* is a generation's traversal (box and triangle tests) or its shading filters,
    over the rays 0 .. n - 1 (n = its first step's count, from ``segment_counts``) in a
    working order array. Traversal: a stack of (position, count) ranges starting with (0, n);
    a popped range is the next box test's input; the test's active rays move to the front of
    the range (stable partition) and, when some are, either the triangle tests that follow
    take exactly them (a leaf; no partition) or two entries for the children are pushed.
    Shading: each filter takes the range the previous left inactive. Object ids are stored as
    zigzag differences from a prediction (box test: the parent's node, or the sibling visited
    first; triangle test: the previous step's object + 1; else the previous object).

    ``check`` True: offsets, ids and object_id are the stream's; fills segment_counts and
    object_codes and returns the segment count, or -1 if the stream does not follow the
    discipline (then it cannot be stored this way). ``check`` False: fills offsets, ids and
    object_id from segment_counts and object_codes; returns -1, or the first bad step.
    """
    steps = generation.shape[0]
    total = active.shape[0]
    # Sized once, never regrown in the loop (a reassigned array costs numba reference-count
    # updates on every iteration): the order array for the largest segment, and a stack as
    # deep as it can get (a step pushes at most two entries after popping one); only the
    # part in use is ever touched.
    largest = 0
    if check:
        for s in range(steps):
            largest = max(largest, offsets[s + 1] - offsets[s])
    else:
        for s in range(segment_counts.shape[0]):
            largest = max(largest, segment_counts[s])
    order = np.empty(min(max(largest, 0), total), np.int32)
    depth = steps + 2
    stack_position = np.empty(depth, np.int64)
    stack_count = np.empty(depth, np.int64)
    stack_kind = np.empty(depth, np.int64)
    stack_step = np.empty(depth, np.int64)  # near / root: parent step; far: sibling step
    s = 0
    id_pos = 0
    segment = 0
    while s < steps:
        g = generation[s]
        if check:
            n0 = offsets[s + 1] - offsets[s]
            segment_counts[segment] = n0
        else:
            if segment >= segment_counts.shape[0]:
                return s
            n0 = segment_counts[segment]
        segment += 1
        if n0 < 1 or n0 > total:
            return -1 if check else s
        for k in range(n0):
            order[k] = k
        traversal = kernel[s] == _KERNEL_BOX
        if kernel[s] == _KERNEL_TRIANGLE:
            return -1 if check else s
        sp = 0
        if traversal:
            stack_position[0] = 0
            stack_count[0] = n0
            stack_kind[0] = _ENTRY_ROOT
            stack_step[0] = -1
            sp = 1
        position = 0
        count = n0
        while True:
            kind = _ENTRY_ROOT
            link = -1
            if traversal:
                if sp == 0:
                    break
                sp -= 1
                position = stack_position[sp]
                count = stack_count[sp]
                kind = stack_kind[sp]
                link = stack_step[sp]
                if s >= steps or generation[s] != g or kernel[s] != _KERNEL_BOX:
                    return -1 if check else s
                if kind == _ENTRY_NEAR:
                    stack_step[sp - 1] = s  # the far sibling, just below: predicted from s
            elif s >= steps or generation[s] != g or kernel[s] <= _KERNEL_TRIANGLE or count < 1:
                break
            # step s took order[position : position + count]
            if kind == _ENTRY_ROOT:
                if traversal:
                    predicted = 0  # the root
                elif position == 0:
                    predicted = -1  # shadow, miss, light_hit have no object
                else:
                    predicted = object_id[s - 1]
            else:
                predicted = object_id[link]
            if check:
                if offsets[s] != id_pos or offsets[s + 1] - id_pos != count:
                    return -1
                difference = np.int64(object_id[s]) - predicted
                object_codes[s] = (difference << 1) ^ (difference >> 63)
            else:
                if id_pos + count > total:
                    return s
                offsets[s] = id_pos
                code = object_codes[s]
                value = predicted + ((code >> 1) ^ -(code & 1))
                if value < -2147483648 or value > 2147483647:
                    return s
                object_id[s] = value
            # the ids (compared or written), then the stable partition of the range by the
            # mask, from the ids (so no store can clobber an id still to be read)
            survivors = 0
            if check:
                differ = 0
                for k in range(count):
                    differ |= ids[id_pos + k] ^ order[position + k]
                    survivors += active[id_pos + k]
                if differ != 0:
                    return -1
            else:
                for k in range(count):
                    ids[id_pos + k] = order[position + k]
                    survivors += active[id_pos + k]
            front = position
            back = position + survivors
            for k in range(count):
                flag = int(active[id_pos + k])
                order[back + flag * (front - back)] = ids[id_pos + k]
                front += flag
                back += 1 - flag
            id_pos += count
            s += 1
            if not traversal:
                position += survivors
                count -= survivors
                continue
            if survivors == 0:
                continue
            if s < steps and generation[s] == g and kernel[s] == _KERNEL_TRIANGLE:
                while s < steps and generation[s] == g and kernel[s] == _KERNEL_TRIANGLE:
                    predicted = object_id[s - 1] + (1 if kernel[s - 1] == _KERNEL_TRIANGLE else 0)
                    if check:
                        if offsets[s] != id_pos or offsets[s + 1] - id_pos != survivors:
                            return -1
                        if not _take_range(order, position, ids, id_pos, survivors, True):
                            return -1
                        difference = np.int64(object_id[s]) - predicted
                        object_codes[s] = (difference << 1) ^ (difference >> 63)
                    else:
                        if id_pos + survivors > total:
                            return s
                        offsets[s] = id_pos
                        _take_range(order, position, ids, id_pos, survivors, False)
                        code = object_codes[s]
                        value = predicted + ((code >> 1) ^ -(code & 1))
                        if value < -2147483648 or value > 2147483647:
                            return s
                        object_id[s] = value
                    id_pos += survivors
                    s += 1
                continue
            parent = s - 1
            stack_position[sp] = position
            stack_count[sp] = survivors
            stack_kind[sp] = _ENTRY_FAR
            stack_step[sp] = -1
            stack_position[sp + 1] = position
            stack_count[sp + 1] = survivors
            stack_kind[sp + 1] = _ENTRY_NEAR
            stack_step[sp + 1] = parent
            sp += 2
    if id_pos != total:
        return -1 if check else steps
    if check:
        return segment
    offsets[steps] = id_pos
    return -1 if segment == segment_counts.shape[0] else steps


@njit(cache=True, nogil=True, inline="always")
def _take_range(order: np.ndarray, position: int, ids: np.ndarray, id_pos: int, count: int,
                check: bool) -> bool:  # fmt: skip
    """``check``: whether ``ids[id_pos:][:count]`` equals ``order[position:][:count]``;
    else copy the order range there (and return True)."""
    if check:
        differ = 0
        for k in range(count):
            differ |= ids[id_pos + k] ^ order[position + k]
        return differ == 0
    for k in range(count):
        ids[id_pos + k] = order[position + k]
    return True


@njit(cache=True, nogil=True)
def varint_encode(values: np.ndarray) -> np.ndarray:
    """Non-negative int64 values as LEB128 bytes (7 bits a byte, low first; the top bit set
    on every byte but a value's last): most object-id codes take one byte."""
    out = np.empty(10 * values.shape[0], np.uint8)
    j = 0
    for i in range(values.shape[0]):
        v = np.uint64(values[i])
        while v >= 128:
            out[j] = np.uint8((v & np.uint64(127)) | np.uint64(128))
            v >>= np.uint64(7)
            j += 1
        out[j] = np.uint8(v)
        j += 1
    return out[:j].copy()


@njit(cache=True, nogil=True)
def varint_decode(data: np.ndarray, count: int, out: np.ndarray) -> bool:
    """Inverse of `varint_encode` into ``out`` (``count`` values); False when the bytes do
    not hold exactly ``count`` values below 2**63."""
    j = 0
    for i in range(count):
        v = np.uint64(0)
        shift = np.uint64(0)
        while True:
            if j >= data.shape[0] or shift > np.uint64(56):
                return False
            byte = np.uint64(data[j])
            j += 1
            v |= (byte & np.uint64(127)) << shift
            if byte < 128:
                break
            shift += np.uint64(7)
        if v >= np.uint64(9223372036854775808):
            return False
        out[i] = np.int64(v)
    return j == data.shape[0]


def _little(values: np.ndarray) -> np.ndarray:
    """``values`` as a C-contiguous little-endian array (no copy when it already is)."""
    return np.ascontiguousarray(values, dtype=values.dtype.newbyteorder("<"))


def _bytes_view(values: np.ndarray) -> memoryview:
    """The bytes of a C-contiguous array, without a copy."""
    return memoryview(values).cast("B")  # type: ignore[arg-type]


def _checksum(values: np.ndarray) -> int:
    """CRC-32 of a column's canonical (little-endian) bytes, without copying them."""
    return zlib.crc32(_bytes_view(_little(values)))


def _delta(values: np.ndarray) -> tuple[np.ndarray, str]:
    """(payload, stored dtype) of the wrapping first differences of non-negative values."""
    stored_dtype = _unsigned_for(values)
    wide = values.astype(stored_dtype, copy=False)
    deltas = np.empty_like(wide)
    if wide.size:
        deltas[0] = wide[0]
        np.subtract(wide[1:], wide[:-1], out=deltas[1:])  # wraps: decoded by cumsum
    little = _little(deltas)
    return little, little.dtype.str


def _narrow(values: np.ndarray) -> tuple[np.ndarray, str]:
    """(payload, stored dtype) of non-negative values in the narrowest unsigned dtype."""
    little = _little(values.astype(_unsigned_for(values), copy=False))
    return little, little.dtype.str


#: Stage of each kernel code (`workloads.recorder.KERNEL_STAGES`), for the ``kernel`` encoding.
KERNEL_STAGE_CODES = np.asarray([int(stage) for stage in KERNEL_STAGES], np.int8)


@dataclass(frozen=True)
class _ReplayPlan:
    """What the ``replayed`` encodings store of a stream that follows the tracer's
    discipline (`replay_steps`): each segment's first count and the object-id codes, and
    whether every stage is its kernel's."""

    segment_counts: np.ndarray
    object_codes: np.ndarray
    stage_from_kernel: bool


def _replay_plan(steps: StreamSteps) -> _ReplayPlan | None:
    """The replay encoding of ``steps``, or None when replaying would not reproduce them."""
    segment_counts = np.empty(steps.step_count, np.int64)
    object_codes = np.empty(steps.step_count, np.int64)
    segments = replay_steps(
        steps.generation, steps.kernel, steps.active, segment_counts, object_codes,
        steps.ray_offsets, steps.ray_ids, steps.object_id, True,
    )  # fmt: skip
    if segments < 0:
        return None
    return _ReplayPlan(segment_counts[:segments], object_codes, _stage_follows_kernel(steps))


def _stage_follows_kernel(steps: StreamSteps) -> bool:
    """True when every step's stage is its kernel's (so the ``kernel`` encoding applies)."""
    kernel = steps.kernel.astype(np.intp)
    if kernel.size and (kernel.min() < 0 or kernel.max() >= KERNEL_STAGE_CODES.shape[0]):
        return False
    return bool(np.array_equal(steps.stage, KERNEL_STAGE_CODES[kernel]))


def _encode(
    name: str, values: np.ndarray, steps: StreamSteps, plan: _ReplayPlan | None, version: int
) -> tuple[dict[str, Any], list[Any]]:
    """(column table entry, uncompressed payload as buffers) of one column; ``plan`` None
    gives the version-1 encodings. The entry's ``crc32`` is that of the decoded column
    (version 1) or, in version 2 (`encode_stream` sets it), of the payload."""
    crc = _checksum(values) if version < 2 else None
    extra: dict[str, Any] = {}
    payload: list[Any]
    if name == "active":
        payload = [np.packbits(values, bitorder="little")]
        encoding, stored = "bits", "|u1"
    elif name == "ray_offsets" and plan is not None:  # replayed with the ray ids
        payload, encoding, stored = [], "replayed", ""
    elif name == "ray_offsets":  # non-decreasing: store the counts, as narrow as they fit
        counts, stored = _narrow(np.diff(values, prepend=0))
        payload, encoding = [counts], "counts"
    elif name == "object_id" and plan is not None:  # codes as LEB128 bytes
        payload, encoding, stored = [varint_encode(plan.object_codes)], "replayed_delta", "|u1"
    elif name == "object_id":  # node / slot / material ids: successive steps' are close
        deltas, stored = _delta(values.view(np.uint32))  # -1 wraps; decoded back by astype
        payload, encoding = [deltas], "delta"
    elif name == "ray_ids" and plan is not None:
        counts, stored = _narrow(plan.segment_counts)
        payload, encoding = [counts], "replayed"
        extra = {"segments": int(plan.segment_counts.shape[0])}
    elif name == "ray_ids":
        sources = np.empty(steps.step_count, np.int8)
        literal = np.empty(
            _derive_sources(steps.ray_offsets, values, steps.active, sources), RAY_IDS_DTYPE
        )
        _gather_literal(steps.ray_offsets, values, sources, literal)
        literal_deltas, stored = _delta(literal)
        payload = [sources, literal_deltas]
        encoding = "derived"
        extra = {"steps": steps.step_count, "literal_length": int(literal.shape[0])}
    elif name == "stage" and plan is not None and plan.stage_from_kernel:
        payload, encoding, stored = [], "kernel", ""
    else:
        little = _little(values)
        payload, encoding, stored = [little], "raw", little.dtype.str
    entry = {
        "name": name,
        "dtype": values.dtype.str,
        "length": int(values.shape[0]),
        "encoding": encoding,
        "stored_dtype": stored,
        "crc32": crc,
        **extra,
    }
    return entry, payload


#: zlib strategy per column of a replayed stream: run-length matching only (``Z_RLE``) is
#: about twice as fast on the mask bits, kernel codes and object-id codes and costs little or
#: no size (the reader
#: decompresses any zlib stream, whatever strategy made it).
_ZLIB_STRATEGY = {"active": zlib.Z_RLE, "kernel": zlib.Z_RLE, "object_id": zlib.Z_RLE}


def _parts_checksum(parts: list[Any]) -> int:
    """CRC-32 of the concatenated buffers."""
    crc = 0
    for part in parts:
        crc = zlib.crc32(_bytes_view(part), crc)
    return crc


def _compress(parts: list[Any], level: int, strategy: int = zlib.Z_DEFAULT_STRATEGY) -> bytes:
    """One zlib stream of the concatenated buffers (no intermediate copy)."""
    compressor = zlib.compressobj(level, zlib.DEFLATED, zlib.MAX_WBITS, 8, strategy)
    blobs = [compressor.compress(_bytes_view(part)) for part in parts]
    blobs.append(compressor.flush())
    return b"".join(blobs)


def encode_stream(
    steps: StreamSteps, level: int = ZLIB_LEVEL, version: int = FORMAT_VERSION
) -> bytes:
    """The bytes of one stream file (preamble, JSON header, compressed columns).

    ``version`` 2 (the default) stores a stream that follows the tracer's discipline by
    replay (`replay_steps`) and any other as version 1 does; ``version`` 1 writes the
    version-1 layout (for readers of that version, and tests)."""
    if version not in READABLE_VERSIONS:
        raise ValueError(f"format version {version}: this writer writes {READABLE_VERSIONS}")
    plan = _replay_plan(steps) if version >= 2 and steps.kernel.size else None
    entries: list[dict[str, Any]] = []
    blobs: list[bytes] = []
    for name, values in steps.columns().items():
        entry, payload = _encode(name, values, steps, plan, version)
        if version >= 2:  # the payload's checksum (0 for an empty one)
            entry["crc32"] = _parts_checksum(payload)
        strategy = _ZLIB_STRATEGY.get(name, zlib.Z_DEFAULT_STRATEGY) if plan else None
        blob = _compress(payload, level, zlib.Z_DEFAULT_STRATEGY if strategy is None else strategy)
        entry["stored_bytes"] = len(blob)
        entries.append(entry)
        blobs.append(blob)
    header = {
        "stream_id": int(steps.stream_id),
        "step_count": steps.step_count,
        "ray_id_count": steps.ray_id_count,
        "meta": steps.meta,
        "columns": entries,
    }
    header_bytes = json.dumps(header, separators=(",", ":")).encode("utf-8")
    preamble = _PREAMBLE.pack(STREAM_MAGIC, version, len(header_bytes))
    return b"".join([preamble, header_bytes, *blobs])


def write_stream_file(path: str | Path, steps: StreamSteps, level: int = ZLIB_LEVEL) -> int:
    """Write one stream file atomically (temporary file, then rename); returns its bytes."""
    path = Path(path)
    data = encode_stream(steps, level)
    temporary = path.with_name(path.name + ".tmp")
    temporary.write_bytes(data)
    os.replace(temporary, path)
    return len(data)


# --------------------------------------------------------------------------- directories


def code_version() -> dict[str, str]:
    """The product version and, when run from a git checkout, its commit (``-dirty`` if the
    tree has uncommitted changes)."""
    from streamray_des import __version__

    version = {"streamray_des": __version__}
    root = Path(__file__).resolve().parent.parent
    try:
        commit = subprocess.run(
            ["git", "-C", str(root), "describe", "--always", "--dirty", "--abbrev=12"],
            capture_output=True, text=True, timeout=5, check=True,
        ).stdout.strip()  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return version
    if commit:
        version["git"] = commit
    return version


@njit(cache=True, nogil=True)
def _stage_table(generation: np.ndarray, stage: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(stages, 4) int64: steps, rays in, secondary steps, secondary rays in, per stage code
    (codes outside the stages are not counted), in one pass."""
    table = np.zeros((len(STAGE_NAMES), 4), np.int64)
    for s in range(generation.shape[0]):
        code = stage[s]
        if 0 <= code < table.shape[0]:
            n = offsets[s + 1] - offsets[s]
            table[code, 0] += 1
            table[code, 1] += n
            if generation[s] >= FIRST_SECONDARY_GENERATION:
                table[code, 2] += 1
                table[code, 3] += n
    return table


def stage_totals(steps: StreamSteps) -> dict[str, int]:
    """Per-stream totals for the summary table: steps and rays in per stage, all and secondary
    (generation >= 1), the ids recorded and the generations reached."""
    table = _stage_table(steps.generation, steps.stage, steps.ray_offsets).tolist()
    totals: dict[str, int] = {
        "steps": steps.step_count,
        "ray_ids": steps.ray_id_count,
        "generations": int(steps.generation.max()) + 1 if steps.step_count else 0,
    }
    for code, name in enumerate(STAGE_NAMES):
        totals[f"{name}_steps"] = table[code][0]
        totals[f"{name}_rays_in"] = table[code][1]
        totals[f"{name}_secondary_steps"] = table[code][2]
        totals[f"{name}_secondary_rays_in"] = table[code][3]
    return totals


#: Summary columns always present (meta scalars follow, in first-seen order).
SUMMARY_TOTAL_COLUMNS: tuple[str, ...] = (
    "stream_id", "file", "file_bytes", "steps", "ray_ids", "generations",
    *(f"{name}_{what}" for name in STAGE_NAMES
      for what in ("steps", "rays_in", "secondary_steps", "secondary_rays_in")),
)  # fmt: skip


class WorkloadWriter:
    """Writes a workload directory one stream at a time (so memory holds one stream only).

    ``with WorkloadWriter(out, scene=..., settings=..., seed=...) as writer:
    writer.write(steps)``. The manifest is written first with ``complete: false`` and again,
    complete, when the block ends without an exception; the summary CSV at the end.
    """

    def __init__(
        self,
        directory: str | Path,
        scene: Mapping[str, Any],
        settings: Mapping[str, Any],
        seed: int,
        extra: Mapping[str, Any] | None = None,
        level: int = ZLIB_LEVEL,
    ) -> None:
        self.directory = Path(directory)
        self.level = level
        self.manifest: dict[str, Any] = {
            "format": MANIFEST_FORMAT,
            "format_version": FORMAT_VERSION,
            "code_version": code_version(),
            "scene": dict(scene),
            "settings": dict(settings),
            "seed": int(seed),
            "streams_dir": STREAMS_DIR,
            "summary": SUMMARY_NAME,
            "stream_count": 0,
            "complete": False,
            **dict(extra or {}),
        }
        self._rows: list[dict[str, Any]] = []
        self._seen: set[int] = set()
        (self.directory / STREAMS_DIR).mkdir(parents=True, exist_ok=True)
        self._write_manifest()

    def __enter__(self) -> WorkloadWriter:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        if kind is None:
            self.close()

    def write(self, steps: StreamSteps, encoded: bytes | None = None) -> int:
        """Write one stream's file and remember its totals; returns the file's bytes.
        ``encoded``: the stream's `encode_stream` bytes, if already made (e.g. on a worker)."""
        if steps.stream_id in self._seen:
            raise ValueError(f"stream {steps.stream_id} written twice")
        self._seen.add(steps.stream_id)
        name = stream_file_name(steps.stream_id)
        path = self.directory / STREAMS_DIR / name
        data = encoded if encoded is not None else encode_stream(steps, self.level)
        temporary = path.with_name(path.name + ".tmp")
        temporary.write_bytes(data)
        os.replace(temporary, path)
        size = len(data)
        row: dict[str, Any] = {"stream_id": steps.stream_id, "file": f"{STREAMS_DIR}/{name}",
                               "file_bytes": size, **stage_totals(steps)}  # fmt: skip
        for key, value in steps.meta.items():
            if isinstance(value, (bool, int, float, str)) and key not in row:
                row[key] = value
        self._rows.append(row)
        return size

    def close(self, extra: Mapping[str, Any] | None = None) -> None:
        """Write the summary table and the complete manifest (``extra`` keys added to it)."""
        import pandas as pd

        columns = list(SUMMARY_TOTAL_COLUMNS)
        for row in self._rows:
            columns.extend(key for key in row if key not in columns)
        table = pd.DataFrame(self._rows, columns=columns).sort_values("stream_id")
        temporary = self.directory / (SUMMARY_NAME + ".tmp")
        table.to_csv(temporary, index=False)
        os.replace(temporary, self.directory / SUMMARY_NAME)
        self.manifest["stream_count"] = len(self._rows)
        self.manifest["complete"] = True
        self.manifest.update(extra or {})
        self._write_manifest()

    def _write_manifest(self) -> None:
        temporary = self.directory / (MANIFEST_NAME + ".tmp")
        temporary.write_text(json.dumps(self.manifest, indent=2, sort_keys=False) + "\n")
        os.replace(temporary, self.directory / MANIFEST_NAME)


# --------------------------------------------------------------------------- recording


@dataclass(frozen=True)
class RecordingSummary:
    """What `record_workload` wrote: streams, rays, bytes, and the sample's description."""

    directory: Path
    stream_count: int
    rays: int
    steps: int
    bytes_written: int
    sampling: str


def record_workload(
    scene: Scene,
    settings: RenderSettings,
    simd_width: int,
    stream_size: tuple[int, int],
    tiles: int | None,
    seed: int,
    out: str | Path,
    progress: Callable[[int], None] | None = None,
    threads: int | None = None,
    level: int = ZLIB_LEVEL,
    bvh: BVH | None = None,
) -> RecordingSummary:
    """Trace the chosen tiles of a frame of ``scene`` (a `scenes.model.Scene`) with recording
    on and write a workload directory, one stream file per pass as each pass finishes.

    ``settings``: `scenes.model.RenderSettings` (frame size, spp, depth); ``tiles``: sampling
    tiles to trace (None = all; `workloads.frame_sampling`); ``progress(n)`` is told of every
    n passes done; ``bvh``: the scene's BVH if already built (`workloads.bvh.build_bvh`
    defaults). Memory holds the passes in flight only (a few streams), never the frame.
    """
    from workloads.frame_sampling import choose_tiles, map_passes
    from workloads.tracer import StreamTracer

    tracer = StreamTracer(scene, settings, seed, simd_width, stream_size, bvh=bvh)
    sample = choose_tiles(settings.width, settings.height, stream_size, tiles, seed)
    streams = sample.streams(stream_size)
    scene_info = {
        "name": scene.name,
        "source": scene.source,
        "triangles": scene.triangle_count,
        "lights": len(scene.lights),
        "materials": [m.type for m in scene.materials],
    }
    run_settings = {
        "width": settings.width,
        "height": settings.height,
        "spp": settings.spp,
        "max_depth": settings.max_depth,
        "simd_width": int(simd_width),
        "stream_size": f"{stream_size[0]}x{stream_size[1]}",
        "bvh": {
            "max_leaf_size": tracer.bvh.max_leaf_size,
            "bin_count": tracer.bvh.bin_count,
            "node_total": int(tracer.bvh.nodes.shape[0]),
            "slot_count": int(tracer.bvh.prim_order.shape[0]),
        },
    }
    sampling = {
        "description": sample.describe(),
        "sampling_tile": list(sample.tile_size),
        "tiles_traced": len(sample.tiles),
        "tiles_total": sample.total_tiles,
        "tile_indices": list(sample.tile_indices),
        "stream_id": "tile_index * spp + sample (tile_index in the stream-size tile grid)",
    }
    rays = steps_total = written = count = 0
    with WorkloadWriter(out, scene_info, run_settings, seed, {"sampling": sampling},
                        level) as writer:  # fmt: skip

        def encode(
            tile_index: int, sample_index: int, result: PassResult
        ) -> tuple[StreamSteps, bytes]:
            stream_id = stream_id_of(tile_index, sample_index, settings.spp)
            steps = steps_from_pass(stream_id, result, tile_index)
            return steps, encode_stream(steps, level)  # on the worker thread

        for steps, encoded in map_passes(tracer, streams, settings.spp, True, encode, threads):
            written += writer.write(steps, encoded)
            rays += int(steps.meta["rays"])
            steps_total += steps.step_count
            count += 1
            if progress is not None:
                progress(1)
    return RecordingSummary(Path(out), count, rays, steps_total, written, sample.describe())


__all__ = [
    "COLUMN_NAMES",
    "FIRST_SECONDARY_GENERATION",
    "FORMAT_VERSION",
    "KERNEL_STAGE_CODES",
    "MANIFEST_FORMAT",
    "MANIFEST_NAME",
    "READABLE_VERSIONS",
    "STREAMS_DIR",
    "STREAM_MAGIC",
    "SUMMARY_NAME",
    "RecordingSummary",
    "Stage",
    "StreamSteps",
    "WorkloadWriter",
    "code_version",
    "encode_stream",
    "pass_meta",
    "record_workload",
    "replay_steps",
    "stage_totals",
    "steps_from_pass",
    "steps_from_records",
    "stream_file_name",
    "stream_id_of",
    "varint_decode",
    "varint_encode",
    "write_stream_file",
]
