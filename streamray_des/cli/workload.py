"""`streamray workload SCENE --simd N --stream WxH --out DIR`: record the ray-stream workload.

Traces the chosen tiles of a frame with the stream-filtering tracer, recording every filter
step, and writes a workload directory (`workloads.workload_format`): one compressed file per
stream, written as each stream finishes, plus ``summary.csv`` and ``manifest.json``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from streamray_des.cli.utilization import (
    add_frame_arguments,
    frame_settings,
    parse_simd_list,
    parse_stream_size,
    tile_count,
)
from streamray_des.kernel.errors import BadInputError
from streamray_des.kernel.limits import DEFAULT_LEAF_SIZE, check_leaf_size
from streamray_des.kernel.outputs import check_output_dir, staged_directory


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scene", metavar="SCENE", help="built-in name, .toml scene or mesh file")
    parser.add_argument("--simd", required=True, help="SIMD width N the tracer runs at")
    parser.add_argument("--stream", required=True, help="stream size WxH, e.g. 64x64")
    parser.add_argument("--out", required=True, type=Path, help="workload directory to write")
    parser.add_argument(
        "--leaf-size",
        type=int,
        default=DEFAULT_LEAF_SIZE,
        help="most triangles per BVH leaf of the traced tree (default %(default)s; simulate "
        "it with --set frame.bvh_leaf_size=N)",
    )
    add_frame_arguments(parser, None, None, None)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from scenes import load_scene
    from workloads.bvh import build_bvh
    from workloads.frame_sampling import choose_tiles, parse_tiles
    from workloads.workload_format import MANIFEST_NAME, record_workload

    (simd_width,) = parse_simd_list(args.simd) if "," not in args.simd else (0,)
    if simd_width == 0:
        raise BadInputError(None, "--simd", "one SIMD width, not a list")
    stream_size = parse_stream_size(args.stream)
    check_leaf_size(args.leaf_size)
    if args.tiles is not None:
        parse_tiles(args.tiles)
    out: Path = args.out
    reuse = out.is_dir() and (out / MANIFEST_NAME).is_file()
    if out.exists() and not reuse and (not out.is_dir() or any(out.iterdir())):
        raise BadInputError(out, None, "exists and is not an empty or workload directory")
    if not out.parent.is_dir():
        raise BadInputError(out, None, "its parent directory does not exist")
    check_output_dir(out.parent, "--out")
    scene = load_scene(args.scene)
    bvh = build_bvh(scene.triangles, max_leaf_size=args.leaf_size)
    settings = frame_settings(args, scene)
    tiles = tile_count(args, settings.width, settings.height, stream_size)
    sample = choose_tiles(settings.width, settings.height, stream_size, tiles, args.seed)
    passes = settings.spp * len(sample.tiles)
    # Recorded into a temporary directory that replaces `out` only once complete: an earlier
    # workload there survives a failure or Ctrl-C untouched.
    with staged_directory(out) as staging, tqdm(
        total=passes, unit="stream", desc=f"recording {scene.name}", file=sys.stderr,
        disable=None,
    ) as bar:  # fmt: skip
        summary = record_workload(scene, settings, simd_width, stream_size, tiles, args.seed,
                                  staging, bar.update, args.threads, bvh=bvh)  # fmt: skip
    print(f"{out}: {summary.stream_count} streams, {summary.rays} rays, {summary.steps} filter "
          f"steps, {summary.bytes_written / 2**20:.1f} MiB")  # fmt: skip
    print(summary.sampling)
    return 0
