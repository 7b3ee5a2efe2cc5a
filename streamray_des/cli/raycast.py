"""`streamray raycast SCENE --rays rays.npy --out hits.npz`: closest hits of a batch of rays.

``rays.npy`` is float64 (M, 8): origin xyz, direction xyz (any nonzero length), tmin, tmax
(tmax may be +inf). ``hits.npz`` holds ``t`` (float64, inf on a miss) and ``prim`` (int64, -1
on a miss), the triangle's index in the scene's file order. A bare mesh file is traced as its
own triangles only: the two area lights `render` adds to light it are not in the file. Prints
the ray count, the fraction that hit, the BVH build time and the trace speed.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import TYPE_CHECKING

from streamray_des.kernel.errors import BadInputError
from streamray_des.kernel.limits import DEFAULT_LEAF_SIZE, MAX_BINS, check_count, check_leaf_size
from streamray_des.kernel.outputs import check_output_file, staged_file

if TYPE_CHECKING:
    import numpy as np

#: The first bytes of every .npy file (format 1.0 and later).
NPY_MAGIC = b"\x93NUMPY"
#: Columns of a ray record in the rays file.
RAY_COLUMNS = 8


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scene", metavar="SCENE", help="built-in name, .toml scene or mesh file")
    parser.add_argument(
        "--rays",
        required=True,
        type=Path,
        help="float64 (M, 8) .npy: origin, direction, tmin, tmax",
    )
    parser.add_argument("--out", required=True, type=Path, help="output .npz with t and prim")
    parser.add_argument(
        "--leaf-size", type=int, default=DEFAULT_LEAF_SIZE, help="most triangles per BVH leaf"
    )
    parser.add_argument("--bins", type=int, default=16, help="SAH bins per axis")


def load_rays(path: Path) -> np.ndarray:
    """The rays of a .npy file as (M, 8) float64; `BadInputError` naming the file otherwise."""
    import numpy as np

    if path.is_dir():
        raise BadInputError(path, None, "is a directory, not a .npy file")
    if not path.is_file():
        raise BadInputError(path, None, "no such file")
    try:
        with path.open("rb") as handle:
            magic = handle.read(len(NPY_MAGIC))
    except OSError as error:
        raise BadInputError(path, None, f"cannot read: {error.strerror or error}") from None
    if magic != NPY_MAGIC:
        raise BadInputError(path, None, "not a .npy file (it does not start with the NumPy header)")
    try:
        rays = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as error:
        raise BadInputError(path, None, f"not a readable .npy array ({error})") from None
    if not isinstance(rays, np.ndarray):
        raise BadInputError(path, None, "not a single .npy array")
    if rays.dtype != np.float64:
        raise BadInputError(path, "dtype", f"must be float64, got {rays.dtype}")
    if rays.ndim != 2 or rays.shape[1] != RAY_COLUMNS:
        raise BadInputError(path, "shape", f"must be (M, {RAY_COLUMNS}), got {rays.shape}")
    from workloads.ray_queries import validate_rays  # numba's: after the cheap checks

    try:
        return validate_rays(rays)
    except ValueError as error:
        raise BadInputError(path, None, str(error)) from None


def file_triangles(spec: str) -> np.ndarray:
    """The triangles SCENE's file holds, (T, 3, 3) in file order: a mesh file's own (without
    the lights a bare mesh gets for rendering), else the scene's."""
    import numpy as np

    from scenes.mesh_io import MESH_EXTENSIONS, load_mesh

    path = Path(spec)
    if path.suffix.lower() in MESH_EXTENSIONS:
        return np.asarray(load_mesh(path), np.float64)
    from scenes import load_scene  # the scene files and built-ins: not needed for a mesh

    return np.asarray(load_scene(spec).triangles, np.float64)


def run(args: argparse.Namespace) -> int:
    # numpy, scene loading and the compiled kernels are imported where they are used, so that
    # `streamray raycast --help` stays fast and a missing or malformed rays file is refused
    # before numba loads.
    import numpy as np

    rays = load_rays(args.rays)
    check_output_file(args.out, "--out")
    check_leaf_size(args.leaf_size)
    check_count(args.bins, "--bins", 2, MAX_BINS, "finer SAH splits stop improving the BVH")
    triangles = file_triangles(args.scene)

    from workloads.bvh import build_bvh
    from workloads.ray_queries import closest_hit

    start = time.perf_counter()
    bvh = build_bvh(triangles, max_leaf_size=args.leaf_size, bin_count=args.bins)
    build_seconds = time.perf_counter() - start
    start = time.perf_counter()
    hits = closest_hit(bvh, rays)
    trace_seconds = time.perf_counter() - start

    with staged_file(args.out) as temporary, temporary.open("wb") as handle:
        np.savez(handle, t=hits.t, prim=hits.prim)  # into a handle: savez appends no .npz

    ray_total = rays.shape[0]
    hit_fraction = float(np.mean(hits.prim >= 0)) if ray_total else 0.0
    speed = ray_total / trace_seconds / 1e6 if trace_seconds > 0 else float("inf")
    print(f"rays:         {ray_total:,d}")
    print(f"hit fraction: {hit_fraction:.4f}")
    print(
        f"build:        {build_seconds:.3f} s ({len(triangles):,d} triangles, "
        f"{bvh.node_total:,d} nodes)"
    )
    print(f"trace:        {speed:.2f} Mrays/s ({trace_seconds:.3f} s)")
    print(f"wrote {args.out}")
    return 0
