"""Stream records in memory and as files: encoding round trips, structure checks, the writer."""

from __future__ import annotations

import json
import sys
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import example, given, settings

sys.path.insert(0, str(Path(__file__).parent))
from hypothesis import strategies as st
from workload_replay import flow_errors
from workload_strategies import chained_stream_steps, random_stream_steps, stream_steps

from scenes import load_scene
from scenes.model import RenderSettings
from streamray_des.kernel.errors import BadInputError
from workloads.bvh import build_bvh
from workloads.recorder import KERNEL_NAMES, RecordBuffer
from workloads.stream import FLAG_SHADOW, I_FLAGS, RayStream
from workloads.tracer import StreamTracer, Tile
from workloads.traversal import traverse
from workloads.workload_format import (
    COLUMN_NAMES,
    FORMAT_VERSION,
    STREAM_MAGIC,
    StreamSteps,
    WorkloadWriter,
    encode_stream,
    stage_totals,
    steps_from_pass,
    steps_from_records,
)
from workloads.workload_reader import decode_stream


def hand_made() -> StreamSteps:
    """Three steps: a root box test of rays 0-3 (1 and 3 survive), the child's box test of the
    survivors, then a triangle test of ray 3 (which hits)."""
    return StreamSteps(
        stream_id=7,
        generation=[0, 0, 0],
        stage=[0, 0, 1],
        kernel=[0, 0, 1],
        object_id=[0, 1, 12],
        ray_offsets=[0, 4, 6, 7],
        ray_ids=[0, 1, 2, 3, 1, 3, 3],
        active=[False, True, False, True, False, True, True],
        meta={"tile": [0, 0], "sample": 0},
    )


def test_hand_made_counts_and_steps() -> None:
    steps = hand_made()
    assert steps.n_in.tolist() == [4, 2, 1]
    assert steps.n_active.tolist() == [2, 1, 1]
    ids, mask = steps.step(1)
    assert ids.tolist() == [1, 3] and mask.tolist() == [False, True]
    assert steps.kernel_name(2) == "triangle_test"
    assert steps.structure_errors() == []
    totals = stage_totals(steps)
    assert totals["traversal_steps"] == 2 and totals["traversal_rays_in"] == 6
    assert totals["intersection_rays_in"] == 1 and totals["traversal_secondary_steps"] == 0


def test_file_layout_preamble_and_header() -> None:
    data = encode_stream(hand_made())
    assert data[:8] == STREAM_MAGIC
    assert int.from_bytes(data[8:12], "little") == FORMAT_VERSION
    length = int.from_bytes(data[12:16], "little")
    header = json.loads(data[16 : 16 + length])
    assert header["stream_id"] == 7 and header["step_count"] == 3
    assert [c["name"] for c in header["columns"]] == list(COLUMN_NAMES)
    encodings = {c["name"]: c["encoding"] for c in header["columns"]}
    assert encodings["active"] == "bits" and encodings["ray_ids"] == "derived"
    assert encodings["ray_offsets"] == "counts" and encodings["object_id"] == "delta"
    assert len(data) == 16 + length + sum(c["stored_bytes"] for c in header["columns"])


@settings(max_examples=60, deadline=None)
@given(stream_steps)
def test_round_trip_identical(steps: StreamSteps) -> None:
    back = decode_stream(encode_stream(steps))
    assert back.equals(steps)
    for name in COLUMN_NAMES:
        assert getattr(back, name).dtype == getattr(steps, name).dtype


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 80), st.sampled_from([3, 200, 70_000]))
def test_derived_ray_ids_round_trip(seed: int, steps: int, rays: int) -> None:
    """Every id source (literal, arange, same, active-of, inactive-of) decodes exactly."""
    chained = chained_stream_steps(seed, steps, rays)
    assert decode_stream(encode_stream(chained)).equals(chained)


def test_derived_sources_hand_worked() -> None:
    from workloads.workload_format import _derive_sources

    steps = hand_made()  # root (0..3), child = root's active, triangle = child's active
    sources = np.empty(3, np.int8)
    literal = _derive_sources(steps.ray_offsets, steps.ray_ids, steps.active, sources)
    assert sources.tolist() == [1, 3, 3] and literal == 0
    inactive = StreamSteps(**{**_fields(steps), "ray_ids": [0, 1, 2, 3, 0, 2, 3],
                              "ray_offsets": [0, 4, 6, 7]})  # fmt: skip
    literal = _derive_sources(inactive.ray_offsets, inactive.ray_ids, inactive.active, sources)
    assert sources.tolist() == [1, 4, 0] and literal == 1


def test_empty_stream_round_trips() -> None:
    empty = StreamSteps.empty(3, {"note": "nothing"})
    assert decode_stream(encode_stream(empty)).equals(empty)
    assert empty.structure_errors() == []


def test_structure_errors_name_the_problem() -> None:
    good = hand_made()
    duplicate = StreamSteps(**{**_fields(good), "ray_ids": [0, 1, 2, 2, 1, 3, 3]})
    assert any("appears twice" in e for e in duplicate.structure_errors())
    wrong_stage = StreamSteps(**{**_fields(good), "stage": [0, 1, 1]})
    assert any("stage does not match" in e for e in wrong_stage.structure_errors())
    empty_step = StreamSteps(**{**_fields(good), "ray_offsets": [0, 4, 4, 7]})
    assert any("no ray went in" in e for e in empty_step.structure_errors())
    bad_kernel = StreamSteps(**{**_fields(good), "kernel": [0, 0, len(KERNEL_NAMES)]})
    assert any("kernel code" in e for e in bad_kernel.structure_errors())


def test_shape_mismatch_is_refused() -> None:
    with pytest.raises(ValueError, match="ray_offsets"):
        StreamSteps(**{**_fields(hand_made()), "ray_offsets": [0, 4, 7]})


def test_concatenate_rebases_offsets() -> None:
    a, b = random_stream_steps(1, steps=5), random_stream_steps(2, steps=4)
    both = StreamSteps.concatenate(9, [a, b], {"x": 1})
    assert both.step_count == 9 and both.stream_id == 9
    for k in range(4):
        ids, mask = both.step(5 + k)
        ids_b, mask_b = b.step(k)
        assert np.array_equal(ids, ids_b) and np.array_equal(mask, mask_b)


def test_writer_makes_manifest_summary_and_files(tmp_path: Path) -> None:
    streams = [random_stream_steps(s, stream_id=s) for s in (4, 1, 2)]
    with WorkloadWriter(tmp_path, {"name": "synthetic"}, {"simd": 8}, seed=5) as writer:
        partial = json.loads((tmp_path / "manifest.json").read_text())
        assert partial["complete"] is False
        for steps in streams:
            writer.write(steps)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["complete"] is True and manifest["stream_count"] == 3
    assert manifest["format_version"] == FORMAT_VERSION and manifest["seed"] == 5
    assert "streamray_des" in manifest["code_version"]
    lines = (tmp_path / "summary.csv").read_text().splitlines()
    assert [line.split(",")[0] for line in lines[1:]] == ["1", "2", "4"]
    assert sorted(p.name for p in (tmp_path / "streams").iterdir()) == [
        "stream_000001.srw", "stream_000002.srw", "stream_000004.srw"
    ]  # fmt: skip


def test_writer_refuses_a_stream_twice(tmp_path: Path) -> None:
    writer = WorkloadWriter(tmp_path, {}, {}, seed=0)
    writer.write(random_stream_steps(0))
    with pytest.raises(ValueError, match="twice"):
        writer.write(random_stream_steps(0))


def _fields(steps: StreamSteps) -> dict[str, object]:
    return {"stream_id": steps.stream_id, "meta": steps.meta, **steps.columns()}


# --------------------------------------------------------------------------- tracer records

_TRACERS: dict[str, StreamTracer] = {}


def cornell_tracer() -> StreamTracer:
    if "cornell" not in _TRACERS:
        _TRACERS["cornell"] = StreamTracer(
            load_scene("cornell"), RenderSettings(48, 48, 4, 5), seed=2, simd_width=8
        )
    return _TRACERS["cornell"]


@settings(max_examples=12, deadline=None)
@given(
    x0=st.integers(0, 40), y0=st.integers(0, 40), width=st.integers(1, 8),
    height=st.integers(1, 8), sample=st.integers(0, 3),
)  # fmt: skip
def test_conservation_in_traced_passes(x0: int, y0: int, width: int, height: int,
                                       sample: int) -> None:  # fmt: skip
    """Random streams (tile, sample) through the whole tracer: every step conserves its rays
    and what leaves each filter is what enters the next."""
    tracer = cornell_tracer()
    result = tracer.trace_pass(Tile(x0, y0, width, height), sample, record=True)
    steps = steps_from_pass(0, result, 0)
    assert steps.structure_errors() == []
    assert result.recorder is not None
    assert result.recorder.records().conservation_errors() == []
    assert flow_errors(steps, tracer.bvh, result.generation_rays) == []
    n_in, n_active = steps.n_in, steps.n_active
    assert (n_active <= n_in).all() and (n_active + (n_in - n_active) == n_in).all()


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31), rays=st.integers(1, 300), shadow_fraction=st.floats(0, 1))
def test_conservation_random_rays_random_scene(seed: int, rays: int,
                                               shadow_fraction: float) -> None:  # fmt: skip
    """Random rays (some shadow rays with short intervals) against a random triangle soup."""
    rng = np.random.default_rng(seed)
    centers = rng.uniform(-1, 1, (60, 1, 3))
    triangles = centers + rng.normal(0, 0.2, (60, 3, 3))
    bvh = build_bvh(triangles, max_leaf_size=3)
    stream = RayStream.allocate(rays)
    origin = rng.uniform(-2, 2, (rays, 3))
    direction = rng.normal(size=(rays, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    shadow = rng.random(rays) < shadow_fraction
    stream.set_rays(origin, direction, 0.0, np.where(shadow, rng.uniform(0.1, 3, rays), np.inf))
    stream.ints[I_FLAGS, :rays] = np.where(shadow, FLAG_SHADOW, 0)
    recorder = RecordBuffer()
    traverse(bvh, stream, simd_width=8, recorder=recorder)
    steps = steps_from_records(0, recorder.records())
    assert steps.structure_errors() == []
    assert flow_errors(steps, bvh, [rays]) == []


# --------------------------------------------------------------------------- replayed encoding


def replayable() -> StreamSteps:
    """A generation traced by the stream discipline, worked by hand. Traversal: the root's
    box test of rays 0-3 keeps 1 and 3 (order 1 3 0 2); the near child's takes 1 3 and keeps
    3 (order 3 1); a leaf: its triangle test takes 3; the far child's box test takes 3 1 and
    keeps none. Shading over 0-3: shadow keeps none, miss keeps 0 1 2, light_hit takes 3
    (keeps none), lambert_direct (material 0) takes 3."""
    return StreamSteps(
        stream_id=8,
        generation=[0] * 8,
        stage=[0, 0, 1, 0, 2, 2, 2, 2],
        kernel=[0, 0, 1, 0, 2, 3, 4, 5],
        object_id=[0, 1, 12, 2, -1, -1, -1, 0],
        ray_offsets=[0, 4, 6, 7, 9, 13, 17, 18, 19],
        ray_ids=[0, 1, 2, 3, 1, 3, 3, 3, 1, 0, 1, 2, 3, 0, 1, 2, 3, 3, 3],
        active=[False, True, False, True, False, True, True, False, False,
                False, False, False, False, True, True, True, False, False, True],
    )  # fmt: skip


def _header(data: bytes) -> dict[str, Any]:
    return dict(json.loads(data[16 : 16 + int.from_bytes(data[12:16], "little")]))


def test_replay_hand_worked() -> None:
    from workloads.workload_format import _replay_plan

    steps = replayable()
    plan = _replay_plan(steps)
    assert plan is not None
    assert plan.segment_counts.tolist() == [4, 4]
    # zigzag(object - prediction): root vs 0; near child vs parent 0 (+1); triangle vs the
    # previous object (+11); far child vs its sibling 1 (+1); shadow, miss vs -1; light_hit
    # vs miss's -1; lambert vs light_hit's -1 (+1)
    assert plan.object_codes.tolist() == [0, 2, 22, 2, 0, 0, 0, 2]
    data = encode_stream(steps)
    encodings = {c["name"]: c["encoding"] for c in _header(data)["columns"]}
    assert encodings == {"generation": "raw", "stage": "kernel", "kernel": "raw",
                         "object_id": "replayed_delta", "ray_offsets": "replayed",
                         "ray_ids": "replayed", "active": "bits"}  # fmt: skip
    assert decode_stream(data).equals(steps)


def test_replay_refuses_what_it_cannot_reproduce() -> None:
    from workloads.workload_format import _replay_plan

    assert _replay_plan(hand_made()) is None  # the far child's box test is missing
    swapped = replayable()
    swapped.ray_ids[4:6] = [3, 1]  # the near child's ids out of stream order
    assert _replay_plan(swapped) is None
    assert decode_stream(encode_stream(swapped)).equals(swapped)  # stored as version 1 does


def test_version_1_files_still_read() -> None:
    for steps in (replayable(), hand_made(), random_stream_steps(3)):
        data = encode_stream(steps, version=1)
        assert int.from_bytes(data[8:12], "little") == 1
        encodings = {c["name"]: c["encoding"] for c in _header(data)["columns"]}
        assert encodings["ray_ids"] == "derived" and encodings["stage"] == "raw"
        assert decode_stream(data).equals(steps)


def _split(data: bytes) -> tuple[dict[str, Any], list[bytes]]:
    """(header, compressed column payloads) of a stream file."""
    length = int.from_bytes(data[12:16], "little")
    header = json.loads(data[16 : 16 + length])
    blobs, position = [], 16 + length
    for column in header["columns"]:
        blobs.append(data[position : position + column["stored_bytes"]])
        position += column["stored_bytes"]
    return header, blobs


def _join(data: bytes, header: dict[str, Any], blobs: list[bytes]) -> bytes:
    text = json.dumps(header, separators=(",", ":")).encode()
    return data[:12] + len(text).to_bytes(4, "little") + text + b"".join(blobs)


def test_corrupt_replayed_stream_is_named() -> None:
    """A mask that no longer replays to the stored id count (checksum kept consistent)."""
    data = encode_stream(replayable())
    header, blobs = _split(data)
    names = [c["name"] for c in header["columns"]]
    mask = replayable().active
    mask[13] = False
    column = header["columns"][names.index("active")]
    blobs[names.index("active")] = zlib.compress(np.packbits(mask, bitorder="little").tobytes())
    column["stored_bytes"] = len(blobs[names.index("active")])
    column["crc32"] = zlib.crc32(np.packbits(mask, bitorder="little").tobytes())
    with pytest.raises(BadInputError, match="column ray_ids: step"):
        decode_stream(_join(data, header, blobs))
    codes = header["columns"][names.index("object_id")]
    blobs[names.index("active")] = _split(data)[1][names.index("active")]
    header["columns"][names.index("active")] = _split(data)[0]["columns"][names.index("active")]
    blobs[names.index("object_id")] = zlib.compress(b"\x80")  # a code cut short
    codes["stored_bytes"] = len(blobs[names.index("object_id")])
    codes["crc32"] = zlib.crc32(b"\x80")
    with pytest.raises(BadInputError, match="column object_id: 1 bytes are not 8 codes"):
        decode_stream(_join(data, header, blobs))


def _disciplined(seed: int, generations: int, rays: int, cut: int = 400) -> StreamSteps:
    """A random stream made by the tracer's discipline (random masks, random leaves); past
    `cut` steps every traversal step keeps no ray, so that each traversal still ends with an
    empty stack, as the tracer's do."""
    rng = np.random.default_rng(seed)
    columns: dict[str, list[int]] = {k: [] for k in ("generation", "stage", "kernel", "object_id")}
    ids: list[int] = []
    active: list[bool] = []
    offsets = [0]

    def step(g: int, kernel: int, obj: int, taken: np.ndarray, mask: np.ndarray) -> None:
        columns["generation"].append(g)
        columns["stage"].append(0 if kernel == 0 else 1 if kernel == 1 else 2)
        columns["kernel"].append(kernel)
        columns["object_id"].append(obj)
        ids.extend(int(i) for i in taken)
        active.extend(bool(m) for m in mask)
        offsets.append(len(ids))

    n = rays
    for g in range(generations):
        order = np.arange(n, dtype=np.int32)
        stack = [(0, n)]
        node = 0
        while stack:
            begin, count = stack.pop()
            mask = rng.random(count) < 0.6
            if len(offsets) > cut:  # past the size wanted: no ray survives, the stack drains
                mask[:] = False
            step(g, 0, node, order[begin : begin + count].copy(), mask)
            taken = order[begin : begin + count]
            order[begin : begin + count] = np.concatenate([taken[mask], taken[~mask]])
            node += int(rng.integers(1, 40))
            kept = int(mask.sum())
            if kept and rng.random() < 0.4:
                for t in range(int(rng.integers(1, 4))):
                    hits = rng.random(kept) < 0.3
                    step(g, 1, 1000 + node + t, order[begin : begin + kept].copy(), hits)
            elif kept:
                stack += [(begin, kept), (begin, kept)]
        order = np.arange(n, dtype=np.int32)
        begin, count = 0, n
        for kernel in (2, 3, 4, 5, 6):
            if count == 0:
                break
            mask = rng.random(count) < 0.5
            step(g, kernel, -1 if kernel < 5 else int(rng.integers(0, 4)),
                 order[begin : begin + count].copy(), mask)  # fmt: skip
            taken = order[begin : begin + count]
            order[begin : begin + count] = np.concatenate([taken[mask], taken[~mask]])
            begin, count = begin + int(mask.sum()), count - int(mask.sum())
        n = max(1, n // 2)
    return StreamSteps(seed, **columns, ray_offsets=offsets, ray_ids=ids, active=active)  # type: ignore[arg-type]


def test_a_stream_cut_short_in_a_traversal_is_stored_derived_and_decodes() -> None:
    """The replay needs each traversal to end with its stack empty: a stream cut after its
    root box test (whose survivors pushed two children) is stored by the version-1 ray-id
    encoding instead, and still decodes identically. (The hypothesis example that found
    this: a generator that cut streams at 400 steps mid-traversal.)"""
    whole = _disciplined(3, 1, 40)
    assert whole.kernel[0] == 0 and whole.kernel[1] == 0  # the root pushed its children
    cut = 2
    ends = int(whole.ray_offsets[cut])
    steps = StreamSteps(
        whole.stream_id,
        generation=whole.generation[:cut],
        stage=whole.stage[:cut],
        kernel=whole.kernel[:cut],
        object_id=whole.object_id[:cut],
        ray_offsets=whole.ray_offsets[: cut + 1],
        ray_ids=whole.ray_ids[:ends],
        active=whole.active[:ends],
    )
    encodings = {c["name"]: c["encoding"] for c in _header(encode_stream(steps))["columns"]}
    assert encodings["ray_ids"] == "derived"
    assert decode_stream(encode_stream(steps)).equals(steps)
    assert {c["name"]: c["encoding"] for c in _header(encode_stream(whole))["columns"]}[
        "ray_ids"
    ] == "replayed"


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 4), st.integers(1, 70))
@example(43, 2, 43)  # reaches the 400-step cut inside its second traversal
def test_disciplined_streams_replay_exactly(seed: int, generations: int, rays: int) -> None:
    """Any stream the discipline makes is stored by replay and decodes identically."""
    steps = _disciplined(seed, generations, rays)
    data = encode_stream(steps)
    encodings = {c["name"]: c["encoding"] for c in _header(data)["columns"]}
    assert encodings["ray_ids"] == "replayed"
    assert decode_stream(data).equals(steps)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 2**63 - 1), max_size=50))
def test_varint_round_trip(values: list[int]) -> None:
    from workloads.workload_format import varint_decode, varint_encode

    array = np.asarray(values, np.int64)
    data = varint_encode(array)
    out = np.empty(len(values), np.int64)
    assert varint_decode(data, len(values), out) and out.tolist() == values
    assert data.shape[0] == sum(max(1, (v.bit_length() + 6) // 7) for v in values)
    if values:
        assert not varint_decode(data[:-1], len(values), out)


def test_traced_pass_is_stored_by_replay() -> None:
    tracer = cornell_tracer()
    steps = steps_from_pass(3, tracer.trace_pass(Tile(8, 8, 16, 16), 1, record=True), 3)
    data = encode_stream(steps)
    encodings = {c["name"]: c["encoding"] for c in _header(data)["columns"]}
    assert encodings["ray_ids"] == "replayed" and encodings["ray_offsets"] == "replayed"
    assert decode_stream(data).equals(steps)
    old = encode_stream(steps, version=1)
    assert decode_stream(old).equals(steps) and len(data) < len(old)
