"""Replay: the jobs stream control reads from workload records, and the DRAM's door.

A recorded stream (`workloads.workload_format.StreamSteps`) becomes a `StreamJob`: its ray
working set (records the fill moves into the idle ray buffer) and one `StepJob` per filter
step (kernel, ray ids in stream order, the partition's verdicts, the scene record to stage).
The cores' stream controls (`components.stream_control`: the protocol written once, a SimPy
host and a fast one) take the jobs from one `WorkQueue`. `DramPort` is a core's door to the
shared SimPy DRAM (detailed mode).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Generator, Iterable, Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np
from simpy.events import Event

from components.dram import DramRequest, DramResponse
from components.kernel_control import feeds_next_step
from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.errors import BadInputError
from streamray_des.kernel.limits import DEFAULT_FRAME, DEFAULT_LEAF_SIZE
from streamray_des.kernel.model_errors import ModelError
from workloads.ray_layout import KERNEL_RAY_ACCESS, AddressMap, field_bytes
from workloads.recorder import KERNEL_NAMES as KERNELS

#: Bytes a lane's result carries to the ray buffer (`LaneResult.size_bytes`).
LANE_RESULT_BYTES = 16


# =============================================================================== jobs
@dataclass(frozen=True)
class StepJob:
    """One recorded filter step as the hardware runs it.

    step: core-unique, increasing step id; ray_ids: buffer slots in stream order; mask: the
    partition's verdict per id; operand_bytes: the ray-record bytes the kernel reads;
    scene_address/scene_bytes: the record to stage (0 bytes: none); feeds_next: the next
    step of the stream takes this step's output (`kernel_control.feeds_next_step`).
    """

    step: int
    kernel: str
    stage: int
    generation: int
    ray_ids: tuple[int, ...]
    mask: tuple[bool, ...]
    operand_bytes: int
    scene_address: int = 0
    scene_bytes: int = 0
    #: ray_ids as an int64 array (fast path; made from ray_ids when not given)
    slots: Any = field(default=None, compare=False, repr=False)
    feeds_next: bool = True

    @property
    def n_active(self) -> int:
        return self.mask.count(True)

    def slot_array(self) -> Any:
        """`ray_ids` as an int64 numpy array."""
        if self.slots is None:
            object.__setattr__(self, "slots", np.asarray(self.ray_ids, dtype=np.int64))
        return self.slots


@dataclass(frozen=True)
class StreamJob:
    """One stream: its id, its ray working set (records to fill) and its steps."""

    stream_id: int
    rays: int
    primary_rays: int
    traced_rays: int
    steps: tuple[StepJob, ...]


_OBJECT_REGION = {
    "box_test": "nodes",
    "triangle_test": "triangles",
    "lambert_direct": "materials",
    "lambert_indirect": "materials",
    "dielectric": "materials",
    "coupled": "materials",
}


def scene_address_map(
    node_total: int, slot_count: int, materials: int, capacity: int
) -> AddressMap:
    """The workload's address map from its BVH sizes (`AddressMap.build` needs only these)."""
    bvh = SimpleNamespace(node_total=int(node_total), slot_count=int(slot_count))
    return AddressMap.build(bvh, materials, capacity)  # type: ignore[arg-type]


def stream_job(steps: Any, address_map: AddressMap, step_base: int) -> StreamJob:
    """A `StreamJob` from a stream's `StreamSteps` (steps numbered from `step_base`)."""
    count = int(steps.step_count)
    offsets = np.asarray(steps.ray_offsets)
    ids = np.asarray(steps.ray_ids, dtype=np.int64)
    active = np.asarray(steps.active, dtype=bool)
    kernels = np.asarray(steps.kernel)
    object_ids = np.asarray(steps.object_id, dtype=np.int64)
    addresses = np.full(count, -1, dtype=np.int64)
    sizes = np.zeros(count, dtype=np.int64)
    for name, region_name in _OBJECT_REGION.items():
        chosen = np.flatnonzero(kernels == KERNELS.index(name))
        if chosen.size:
            region = address_map.memory.region(region_name)
            found, size = region.addresses(object_ids[chosen])
            addresses[chosen] = found
            sizes[chosen] = size
    read_bytes = {name: max(4, field_bytes(KERNEL_RAY_ACCESS[name][0])) for name in KERNELS}
    names = [KERNELS[k] for k in kernels.tolist()]
    id_list = ids.tolist()
    active_list = active.tolist()
    off = offsets.tolist()
    generations = np.asarray(steps.generation).tolist()
    stages = np.asarray(steps.stage).tolist()
    scene_addresses = np.maximum(addresses, 0).tolist()
    scene_sizes = sizes.tolist()
    feeds = feeds_next_step(kernels, KERNELS, steps.generation, offsets, ids).tolist()
    jobs = [
        StepJob(
            step_base + index,
            names[index],
            stages[index],
            generations[index],
            tuple(id_list[off[index] : off[index + 1]]),
            tuple(active_list[off[index] : off[index + 1]]),
            read_bytes[names[index]],
            scene_addresses[index],
            scene_sizes[index],
            ids[off[index] : off[index + 1]],
            feeds[index],
        )
        for index in range(count)
    ]
    working_set = int(ids.max()) + 1 if ids.size else 0
    primary, traced = stream_ray_counts(steps)
    return StreamJob(int(steps.stream_id), working_set, primary, traced, tuple(jobs))


def stream_jobs(source: Any, streams: int | None = None, tally: Any = None) -> list[StreamJob]:
    """The `StreamJob`s of `source`'s first `streams` streams (all if None), their steps
    numbered across the queue, each stream's steps also added to `tally` (a `LaneTally`) if
    given; a source with no stream is bad input."""
    jobs: list[StreamJob] = []
    base = 0
    for steps in source.streams:
        if streams is not None and len(jobs) >= streams:
            break
        if tally is not None:
            tally.add(steps)
        job = stream_job(steps, source.address_map, base)
        base += len(job.steps)
        jobs.append(job)
    if not jobs:
        raise BadInputError(source.scene, "streams", "the workload holds no streams")
    return jobs


def stream_ray_counts(steps: Any) -> tuple[int, int]:
    """(camera rays, traced rays) of a stream's `StreamSteps`: from its ``meta`` (rays per
    generation), else the first step's rays."""
    meta = dict(getattr(steps, "meta", None) or {})
    per_generation = meta.get("generation_rays") or []
    if per_generation:
        primary = int(per_generation[0])
    else:
        offsets = np.asarray(steps.ray_offsets)
        primary = int(offsets[1] - offsets[0]) if offsets.size > 1 else 0
    traced = int(meta.get("rays", sum(per_generation) if per_generation else primary))
    return primary, traced


class WorkQueue:
    """Streams waiting for a core: each core's stream control takes the next when it can."""

    def __init__(
        self, jobs: Iterable[StreamJob], progress: Callable[[int], None] | None = None
    ) -> None:
        self._jobs: deque[StreamJob] = deque(jobs)
        self.handed: list[tuple[int, int, int]] = []  # (stream id, core, cycle)
        self._progress = progress  # told 1 each time a core finishes a stream

    def stream_done(self) -> None:
        """A core finished a stream (its last step's `KernelDone` came back)."""
        if self._progress is not None:
            self._progress(1)

    def take(self, core: int, cycle: int) -> StreamJob | None:
        """The next stream for `core` at `cycle`, or None when the queue is empty."""
        if not self._jobs:
            return None
        job = self._jobs.popleft()
        self.handed.append((job.stream_id, core, cycle))
        return job


# =============================================================================== detailed
class DramPort(Block):
    """One requester's door to the shared DRAM: forwards each request at once (`submit`) and
    sends its answer back on `responses` (tags wrapped per core, so cores never collide)."""

    def __init__(self, parent: Block | Simulation, name: str, dram: Any, core: int) -> None:
        super().__init__(parent, name)
        self.dram = dram
        self.core = core
        self.requests = self.in_port("requests", DramRequest)
        self.responses = self.out_port("responses", DramResponse)
        self.process(self._serve())

    def _serve(self) -> Generator[Event, Any, None]:
        while True:
            request: DramRequest = yield self.requests.recv()
            wrapped = DramRequest(
                request.address,
                request.is_write,
                request.length_bytes,
                (self.core, self.name, request.tag),
                request.source,
            )
            event = self.dram.submit_request(wrapped)
            self.env.process(self._answer(event))

    def _answer(self, event: Event) -> Generator[Event, Any, None]:
        response: DramResponse = yield event
        yield self.responses.send(
            DramResponse(
                response.tag[2],
                response.address,
                response.is_write,
                response.done_cycle,
                response.latency_cycles,
                response.length_bytes,
            )
        )


def require_finished(controls: Sequence[Any]) -> None:
    """Raise if a core's stream control did not finish (a model bug, never user input)."""
    for control in controls:
        if not control.finished:
            raise ModelError(f"stream control of core {control.core} did not finish")


# =============================================================================== workloads


@dataclass
class WorkloadSource:
    """Recorded streams to replay: the scene's name, its address map, the streams (lazy, in
    id order), how many the workload holds, and the tracer's frame settings."""

    scene: str
    address_map: AddressMap
    streams: Iterable[Any]
    streams_total: int
    settings: dict[str, Any]


def recording_tracer(
    scene_name: str,
    stream_size: tuple[int, int],
    *,
    width: int,
    height: int,
    spp: int,
    max_depth: int | None,
    seed: int,
    simd_width: int,
    leaf_size: int = DEFAULT_LEAF_SIZE,
) -> tuple[Any, Any, AddressMap]:
    """(scene, stream tracer, address map) for tracing `scene_name`'s frame with recording,
    on a BVH of at most `leaf_size` triangles per leaf (``frame.bvh_leaf_size``)."""
    from scenes import load_scene
    from scenes.model import RenderSettings
    from workloads.bvh import build_bvh
    from workloads.tracer import StreamTracer

    scene = load_scene(scene_name)
    settings = RenderSettings(
        width=width,
        height=height,
        spp=spp,
        max_depth=max_depth if max_depth is not None else scene.render.max_depth,
    )
    bvh = build_bvh(scene.triangles, max_leaf_size=leaf_size)
    tracer = StreamTracer(scene, settings, seed, simd_width, stream_size, bvh=bvh)
    capacity = stream_size[0] * stream_size[1]
    return scene, tracer, AddressMap.build(tracer.bvh, len(scene.materials), capacity)


def traced_workload(
    scene_name: str,
    stream_size: tuple[int, int],
    *,
    width: int = DEFAULT_FRAME[0],
    height: int = DEFAULT_FRAME[1],
    spp: int = DEFAULT_FRAME[2],
    max_depth: int | None = None,
    seed: int = 0,
    simd_width: int = 12,
    leaf_size: int = DEFAULT_LEAF_SIZE,
) -> WorkloadSource:
    """Trace `scene_name`'s frame (every tile, `spp` samples) with recording on, lazily, on a
    BVH of at most `leaf_size` triangles per leaf."""
    from workloads.frame_sampling import choose_tiles, trace_passes
    from workloads.workload_format import steps_from_pass, stream_id_of

    scene, tracer, address_map = recording_tracer(
        scene_name, stream_size, width=width, height=height, spp=spp,
        max_depth=max_depth, seed=seed, simd_width=simd_width, leaf_size=leaf_size,
    )  # fmt: skip
    sample = choose_tiles(width, height, stream_size, None, seed)
    tiles = sample.streams(stream_size)

    def streams() -> Iterable[Any]:
        for tile_index, sample_index, result in trace_passes(
            tracer, tiles, spp, record=True, threads=1
        ):
            yield steps_from_pass(stream_id_of(tile_index, sample_index, spp), result, tile_index)

    return WorkloadSource(
        scene.name,
        address_map,
        streams(),
        len(tiles) * spp,
        {
            "width": width,
            "height": height,
            "spp": spp,
            "max_depth": tracer.settings.max_depth,
            "stream_size": f"{stream_size[0]}x{stream_size[1]}",
            "seed": seed,
            "bvh": {"max_leaf_size": tracer.bvh.max_leaf_size},
        },
    )


def recorded_workload(directory: Any) -> WorkloadSource:
    """The streams of a workload directory (`workloads.workload_reader.WorkloadReader`)."""
    from workloads.workload_reader import WorkloadReader

    reader = WorkloadReader(directory)
    manifest = reader.manifest
    settings = dict(manifest.get("settings", {}))
    bvh = settings.get("bvh", {})
    scene = manifest.get("scene", {})
    try:
        width, height = (int(v) for v in str(settings["stream_size"]).split("x"))
        address_map = scene_address_map(
            int(bvh["node_total"]),
            int(bvh["slot_count"]),
            len(scene.get("materials", [1])),
            width * height,
        )
    except (KeyError, ValueError) as error:
        raise BadInputError(directory, "manifest.json", f"settings lack {error}") from None
    return WorkloadSource(
        str(scene.get("name", "?")), address_map, iter(reader), len(reader), settings
    )
