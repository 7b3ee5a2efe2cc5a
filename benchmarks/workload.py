"""Cost of recording the ray-stream workload, and one paper-size frame's wall time and RSS.

Usage: .venv/bin/python -m benchmarks.workload [--frame-tiles K] [--threads T] [--runs R]

1. conf at 256×256, 16 spp, 64×64 streams, SIMD 12 (the whole frame, 256 stream passes):
   rays/s tracing only, tracing + recording in memory (records converted to `StreamSteps`),
   and tracing + recording + writing the workload directory (`record_workload`, same BVH);
   wall and CPU seconds (all threads), the median of R runs each (interleaved: trace, record,
   write, trace, ...), after a warm-up pass, with the machine's load average; and
   the time to read back and validate the written workload, per stream.
2. One conf frame at 1024×1024, 64 spp, 64×64 streams, SIMD 12, sampled by K tiles (default 8
   of 256, so 8 × 64 = 512 stream passes), written by the real command line
   (`streamray workload`) in a child process: its wall time, peak RSS and bytes written, and
   the whole frame's time extrapolated by 256 / K.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a file: keep benchmarks/scenes.py from shadowing scenes
    sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent]

from scenes import load_scene
from scenes.model import RenderSettings, Scene
from workloads.bvh import BVH
from workloads.frame_sampling import choose_tiles, trace_passes
from workloads.tracer import StreamTracer
from workloads.workload_format import record_workload, steps_from_pass
from workloads.workload_reader import WorkloadReader

SCENE = "conf"
SIMD = 12
STREAM = (64, 64)
SMALL = RenderSettings(256, 256, 16, 8)
READ_SECONDS: list[float] = []  # per stream, reading back + validating each written workload


def time_tracing(
    tracer: StreamTracer, record: bool, threads: int | None
) -> tuple[float, float, int]:
    """(wall s, CPU s, rays) to trace every pass of the frame, with or without records."""
    streams = choose_tiles(SMALL.width, SMALL.height, STREAM, None, 0).streams(STREAM)
    start, cpu = time.perf_counter(), time.process_time()
    rays = 0
    for index, sample, result in trace_passes(tracer, streams, SMALL.spp, record, threads):
        rays += sum(result.generation_rays)
        if record:
            steps_from_pass(index * SMALL.spp + sample, result, index)
    return time.perf_counter() - start, time.process_time() - cpu, rays


def time_writing(scene: Scene, bvh: BVH, threads: int | None) -> tuple[float, float, int, int]:
    """(wall s, CPU s, rays, bytes) to trace, record and write the workload directory."""
    with tempfile.TemporaryDirectory() as out:
        start, cpu = time.perf_counter(), time.process_time()
        summary = record_workload(scene, SMALL, SIMD, STREAM, None, 0, Path(out) / "w",
                                  threads=threads, bvh=bvh)  # fmt: skip
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu
        start = time.perf_counter()
        streams = WorkloadReader(Path(out) / "w").validate()
        READ_SECONDS.append((time.perf_counter() - start) / streams)
        return wall, cpu, summary.rays, summary.bytes_written


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frame-tiles", type=int, default=8)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()

    scene = load_scene(SCENE)
    tracer = StreamTracer(scene, SMALL, 0, SIMD, STREAM)
    tracer.trace_pass(tracer.tiles[0], 0, record=True)  # warm-up: compile / load the kernels
    print(f"{SCENE} {SMALL.width}x{SMALL.height}, {SMALL.spp} spp, stream "
          f"{STREAM[0]}x{STREAM[1]}, SIMD {SIMD}, threads {args.threads or 'all'}; "
          f"median of {args.runs}")  # fmt: skip
    plain: list[tuple[float, float, int]] = []
    recorded: list[tuple[float, float, int]] = []
    written: list[tuple[float, float, int, int]] = []
    load_before = os.getloadavg()[0]
    for _ in range(args.runs):  # interleaved, so that a change in the machine's load hits all
        plain.append(time_tracing(tracer, False, args.threads))
        recorded.append(time_tracing(tracer, True, args.threads))
        written.append(time_writing(scene, tracer.bvh, args.threads))
    load_after = os.getloadavg()[0]
    base_wall = statistics.median(w for w, _, _ in plain)
    base_cpu = statistics.median(c for _, c, _ in plain)
    rays = plain[0][2]
    print(f"  {'':<24} {'wall s':>7} {'M rays/s':>9} {'x trace':>8} {'CPU s':>8} {'x trace':>8}")
    with_writing = [(w, c, r) for w, c, r, _ in written]
    for label, runs in (("trace only", plain), ("trace + record (memory)", recorded),
                        ("trace + record + write", with_writing)):  # fmt: skip
        wall = statistics.median(w for w, _, _ in runs)
        cpu = statistics.median(c for _, c, _ in runs)
        print(f"  {label:<24} {wall:7.2f} {rays / wall / 1e6:9.3f} {wall / base_wall:8.2f} "
              f"{cpu:8.2f} {cpu / base_cpu:8.2f}")  # fmt: skip
    size = written[0][3]
    print(
        f"  rays {rays}; workload written {size / 2**20:.1f} MiB ({size / rays:.1f} B/ray); "
        f"read back + validated at {1e3 * statistics.median(READ_SECONDS):.1f} ms/stream"
    )
    print(
        f"  runs interleaved (trace, record, write) x {args.runs}; load average "
        f"{load_before:.1f} before, {load_after:.1f} after, on {os.cpu_count()} CPUs"
    )

    k = args.frame_tiles
    with tempfile.TemporaryDirectory() as out:
        command = [sys.executable, "-m", "streamray_des.cli", "workload", SCENE,
                   "--simd", str(SIMD), "--stream", f"{STREAM[0]}x{STREAM[1]}",
                   "--width", "1024", "--height", "1024", "--spp", "64",
                   "--tiles", str(k), "--out", str(Path(out) / "w")]  # fmt: skip
        if args.threads:
            command += ["--threads", str(args.threads)]
        start = time.perf_counter()
        done = subprocess.run(command, check=True, capture_output=True, text=True)
        wall = time.perf_counter() - start
    peak_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    print(
        f"{SCENE} 1024x1024, 64 spp frame, {k} of 256 tiles ({k * 64} stream passes), "
        "by `streamray workload` in a child process:"
    )
    for line in done.stdout.strip().splitlines():
        print(f"  {line}")
    print(f"  wall {wall:.1f} s; peak RSS {peak_kib / 2**20:.2f} GiB; whole frame extrapolated "
          f"{wall * 256 / k / 60:.1f} min (x 256/{k}, scene load and BVH build included once "
          "in the measured run)")  # fmt: skip


if __name__ == "__main__":
    main()
