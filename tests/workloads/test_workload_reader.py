"""Reading workloads back: lazy iteration, random access, and named errors for bad files."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
import numpy as np
from workload_replay import flow_errors, replay_hits
from workload_strategies import random_stream_steps

from scenes import load_scene
from scenes.model import RenderSettings
from streamray_des.kernel.errors import BadInputError
from workloads.ray_queries import any_hit, closest_hit
from workloads.recorder import RecordBuffer
from workloads.stream import (
    F_DIRECTION,
    F_ORIGIN,
    F_TMAX,
    F_TMIN,
    FLAG_SHADOW,
    I_FLAGS,
    I_PRIM,
    RayStream,
)
from workloads.tracer import StreamTracer, Tile
from workloads.traversal import traverse
from workloads.workload_format import (
    StreamSteps,
    WorkloadWriter,
    encode_stream,
    record_workload,
    steps_from_pass,
    steps_from_records,
)
from workloads.workload_reader import (
    WorkloadReader,
    decode_stream,
    read_stream_file,
)

STREAM_IDS = (3, 0, 11, 5)


def synthetic(stream_id: int) -> StreamSteps:
    """Stream 11 has ids beyond 65535 (32-bit delta coding); the others are small."""
    if stream_id == 11:
        return random_stream_steps(stream_id, stream_id=stream_id, steps=3, rays=70_000)
    return random_stream_steps(stream_id, stream_id=stream_id, rays=2000)


@pytest.fixture
def workload(tmp_path: Path) -> Path:
    with WorkloadWriter(tmp_path / "w", {"name": "synthetic"}, {"simd": 8}, seed=1) as writer:
        for stream_id in STREAM_IDS:
            writer.write(synthetic(stream_id))
    return tmp_path / "w"


def test_round_trip_through_a_directory(workload: Path) -> None:
    reader = WorkloadReader(workload)
    assert len(reader) == 4 and reader.stream_ids == sorted(STREAM_IDS)
    for steps in reader:
        assert steps.equals(synthetic(steps.stream_id))
    assert reader.stream(11).equals(synthetic(11))
    assert int(reader.stream(11).ray_ids.max()) > 65535
    assert reader.validate() == 4
    assert reader.manifest["scene"] == {"name": "synthetic"}


def test_iteration_is_lazy(workload: Path) -> None:
    reader = WorkloadReader(workload)
    iterator = iter(reader)
    first = next(iterator)
    assert first.stream_id == 0
    reader.stream_path(5).unlink()  # a later stream: not read until reached
    assert next(iterator).stream_id == 3
    with pytest.raises(BadInputError, match=r"stream_000005\.srw"):
        next(iterator)


def test_missing_directory_and_manifest(tmp_path: Path) -> None:
    with pytest.raises(BadInputError, match="no such workload directory"):
        WorkloadReader(tmp_path / "absent")
    with pytest.raises(BadInputError, match=r"manifest.json: missing"):
        WorkloadReader(tmp_path)


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("format_version", 99, "format_version: version 99"),
        ("format", "other", "format: is 'other'"),
        ("complete", False, "complete: the workload was not finished"),
    ],
)
def test_bad_manifest_names_the_field(workload: Path, key: str, value: object,
                                      message: str) -> None:  # fmt: skip
    path = workload / "manifest.json"
    manifest = json.loads(path.read_text())
    manifest[key] = value
    path.write_text(json.dumps(manifest))
    with pytest.raises(BadInputError, match=message):
        WorkloadReader(workload)


def test_manifest_missing_key(workload: Path) -> None:
    path = workload / "manifest.json"
    manifest = json.loads(path.read_text())
    del manifest["seed"]
    path.write_text(json.dumps(manifest))
    with pytest.raises(BadInputError, match=r"manifest\.json: seed: missing"):
        WorkloadReader(workload)


def test_wrong_version_stream_file(workload: Path) -> None:
    path = WorkloadReader(workload).stream_path(3)
    data = bytearray(path.read_bytes())
    data[8:12] = (99).to_bytes(4, "little")
    path.write_bytes(bytes(data))
    with pytest.raises(BadInputError, match=r"stream_000003.srw: format_version: version 99"):
        read_stream_file(path)


def test_not_a_stream_file(tmp_path: Path) -> None:
    path = tmp_path / "x.srw"
    path.write_bytes(b"hello world, this is not a stream")
    with pytest.raises(BadInputError, match=r"x\.srw: magic"):
        read_stream_file(path)
    path.write_bytes(b"SRW")
    with pytest.raises(BadInputError, match=r"x\.srw: header: file too short"):
        read_stream_file(path)
    with pytest.raises(BadInputError, match="no such stream file"):
        read_stream_file(tmp_path / "absent.srw")


def test_corrupt_column_names_the_column() -> None:
    data = bytearray(encode_stream(random_stream_steps(4, rays=5000)))
    header_end = 16 + int.from_bytes(data[12:16], "little")
    header = json.loads(data[16:header_end])
    position = header_end
    for entry in header["columns"]:
        if entry["name"] == "ray_ids":
            break
        position += entry["stored_bytes"]
    data[position + entry["stored_bytes"] // 2] ^= 0xFF
    with pytest.raises(BadInputError, match="column ray_ids"):
        decode_stream(bytes(data), "s.srw")


def test_truncated_file() -> None:
    data = encode_stream(random_stream_steps(4, rays=5000))
    with pytest.raises(BadInputError, match="file truncated"):
        decode_stream(data[:-10], "s.srw")


def test_checksum_catches_a_consistent_but_wrong_payload() -> None:
    steps = random_stream_steps(6, rays=100)
    data = bytearray(encode_stream(steps))
    header_end = 16 + int.from_bytes(data[12:16], "little")
    header = json.loads(data[16:header_end])
    header["columns"][0]["crc32"] ^= 1  # generation column: checksum no longer matches
    new_header = json.dumps(header, separators=(",", ":")).encode()
    data = data[:12] + len(new_header).to_bytes(4, "little") + new_header + data[header_end:]
    with pytest.raises(BadInputError, match="column generation: checksum mismatch"):
        decode_stream(bytes(data), "s.srw")


def test_summary_disagreeing_with_a_stream(workload: Path) -> None:
    path = workload / "summary.csv"
    lines = path.read_text().splitlines()
    cells = lines[1].split(",")
    cells[3] = str(int(cells[3]) + 1)  # the "steps" column of stream 0
    lines[1] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(BadInputError, match=r"summary\.csv: steps: stream 0"):
        WorkloadReader(workload).validate()


def test_stream_holding_another_id(workload: Path) -> None:
    reader = WorkloadReader(workload)
    reader.stream_path(0).write_bytes(reader.stream_path(3).read_bytes())
    with pytest.raises(BadInputError, match="stream_id: holds stream 3"):
        reader.stream(0)


def test_records_that_break_invariants_are_refused(tmp_path: Path) -> None:
    steps = random_stream_steps(8, rays=50)
    steps.ray_ids[1] = steps.ray_ids[0]
    path = tmp_path / "s.srw"
    path.write_bytes(encode_stream(steps))
    with pytest.raises(BadInputError, match=r"s\.srw: records: step 0: a ray id appears twice"):
        read_stream_file(path)
    assert read_stream_file(path, check=False).ray_ids[1] == steps.ray_ids[0]


# --------------------------------------------------------------------------- traced workloads

RENDER = RenderSettings(64, 32, 2, 5)


def _rays(stream: RayStream) -> np.ndarray:
    n = stream.count
    f = stream.floats
    return np.concatenate(
        [f[F_ORIGIN : F_ORIGIN + 3, :n].T, f[F_DIRECTION : F_DIRECTION + 3, :n].T,
         f[F_TMIN, :n, None], f[F_TMAX, :n, None]], axis=1,
    )  # fmt: skip


@pytest.fixture(scope="module")
def traced(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, StreamTracer]:
    scene = load_scene("cornell")
    out = tmp_path_factory.mktemp("traced") / "w"
    record_workload(scene, RENDER, 8, (32, 32), None, seed=9, out=out, threads=2)
    return out, StreamTracer(scene, RENDER, seed=9, simd_width=8, stream_size=(32, 32))


def test_traced_workload_round_trip(traced: tuple[Path, StreamTracer]) -> None:
    """Read back, every stream equals the same pass traced again in memory."""
    out, tracer = traced
    reader = WorkloadReader(out)
    assert len(reader) == 2 * 2 and reader.validate() == 4
    assert reader.manifest["settings"]["stream_size"] == "32x32"
    for steps in reader:
        tile = Tile(steps.meta["tile_x"], steps.meta["tile_y"], steps.meta["tile_width"],
                    steps.meta["tile_height"])  # fmt: skip
        again = tracer.trace_pass(tile, steps.meta["sample"], record=True)
        assert steps.stream_id == steps.meta["tile_index"] * RENDER.spp + steps.meta["sample"]
        assert steps.equals(steps_from_pass(steps.stream_id, again, steps.meta["tile_index"]))
        assert flow_errors(steps, tracer.bvh, steps.meta["generation_rays"]) == []


def test_replay_reproduces_camera_ray_hits(traced: tuple[Path, StreamTracer]) -> None:
    """The recorded triangle tests of generation 0, replayed by an independent interpreter on
    the camera rays, give the closest hits of an independent BVH query."""
    out, tracer = traced
    for steps in WorkloadReader(out):
        tile = Tile(steps.meta["tile_x"], steps.meta["tile_y"], steps.meta["tile_width"],
                    steps.meta["tile_height"])  # fmt: skip
        rays = _rays(tracer.camera_stream(tile, steps.meta["sample"]))
        t, prim, agreement = replay_hits(steps, 0, rays, tracer.bvh, np.zeros(len(rays), bool))
        reference = closest_hit(tracer.bvh, rays)
        assert np.array_equal(prim, reference.prim)
        np.testing.assert_allclose(t, reference.t, rtol=1e-9)
        assert agreement > 0.999


def test_replay_with_shadow_rays_reproduces_the_tracer() -> None:
    """Mixed path and shadow rays through the tracer's traversal: the replay gives the hits the
    tracer wrote into the stream (closest for path rays, some hit for shadow rays)."""
    tracer = StreamTracer(load_scene("cornell"), RENDER, seed=1)
    rng = np.random.default_rng(5)
    rays = 500
    stream = RayStream.allocate(rays)
    lo, hi = tracer.scene.bounds()
    origin = rng.uniform(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo), (rays, 3))
    direction = rng.normal(size=(rays, 3))
    shadow = rng.random(rays) < 0.5
    t_max = np.where(shadow, rng.uniform(0.05, 1.0, rays) * np.linalg.norm(hi - lo), np.inf)
    stream.set_rays(origin, direction / np.linalg.norm(direction, axis=1, keepdims=True), 1e-6,
                    t_max)  # fmt: skip
    stream.ints[I_FLAGS, :rays] = np.where(shadow, FLAG_SHADOW, 0)
    before = _rays(stream)
    recorder = RecordBuffer()
    traverse(tracer.bvh, stream, simd_width=12, recorder=recorder)
    steps = steps_from_records(0, recorder.records())
    _, prim, _ = replay_hits(steps, 0, before, tracer.bvh, shadow)
    tracer_prim = stream.ints[I_PRIM, :rays]
    assert np.array_equal(prim[~shadow], tracer_prim[~shadow])
    assert np.array_equal(prim[shadow] >= 0, tracer_prim[shadow] >= 0)
    assert np.array_equal(prim[shadow] >= 0, any_hit(tracer.bvh, before[shadow]))
    assert np.array_equal(prim[~shadow], closest_hit(tracer.bvh, before[~shadow]).prim)


#: A version-1 workload written by the version-1 writer (cornell 16x16, 1 spp, max depth 3,
#: N = 8, one 16x16 stream, seed 9) and committed, with figures of its one stream taken
#: when it was written: the reader must keep reading files it no longer writes.
COMMITTED_V1 = Path(__file__).parent / "data" / "workload_v1"
V1_FIGURES = {"step_count": 1249, "ray_ids": 13467, "ray_id_sum": 1400789, "active": 6328,
              "kernel_sum": 373, "object_id_sum": 2709738}  # fmt: skip


def test_a_committed_version_1_workload_still_reads(tmp_path: Path) -> None:
    """The committed version-1 files read back to the figures they were written with, and
    rewritten by today's writer (version 2) read back the same, in fewer bytes."""
    reader = WorkloadReader(COMMITTED_V1)
    assert reader.manifest["format_version"] == 1 and reader.validate() == 1
    data = reader.stream_path(0).read_bytes()
    assert int.from_bytes(data[8:12], "little") == 1  # the stream file's own version
    (steps,) = list(reader)
    figures = {
        "step_count": int(steps.step_count),
        "ray_ids": int(np.asarray(steps.ray_ids).size),
        "ray_id_sum": int(np.asarray(steps.ray_ids).sum()),
        "active": int(np.asarray(steps.active).sum()),
        "kernel_sum": int(np.asarray(steps.kernel).sum()),
        "object_id_sum": int(np.asarray(steps.object_id).sum()),
    }
    assert figures == V1_FIGURES
    assert read_stream_file(reader.stream_path(0)).equals(steps)
    new = tmp_path / "v2"
    with WorkloadWriter(new, reader.manifest["scene"], reader.manifest["settings"],
                        seed=9) as writer:  # fmt: skip
        writer.write(steps, encode_stream(steps))
    again = WorkloadReader(new)
    assert again.manifest["format_version"] == 2
    assert again.stream(0).equals(steps)
    assert again.stream_path(0).stat().st_size < reader.stream_path(0).stat().st_size
