"""Start-up: what a command costs before its work begins, and a whole `streamray raycast`
process beside a whole embreex process on the same ray file.

Every figure is the median wall-clock time of whole processes, run interleaved (one of each
per round, after one unmeasured warm-up round), so that load from other processes falls on
all of them alike:

- ``streamray --help`` and ``streamray raycast --help``;
- **time before work** of a warm ``raycast`` and ``simulate``: the whole process on a tiny
  input, whose work itself takes milliseconds (raycast: one triangle, 16 rays; simulate:
  cornell, an 8x8 frame at 1 spp, one 8x8 stream, one core). What it measures is what the
  command pays first: the interpreter, imports, parsing, numba's cached kernels loaded, the
  machine's set-up; warm means numba's cache and the scene cache are filled. Precisely: from
  the process's launch to its exit, less nothing (the raycast line gives the build and trace
  seconds the command printed, the only work it does: under a millisecond); the process is
  started with ``python -c`` calling `streamray_des.cli.main`, as the console script does;
- **whole process**: ``streamray raycast MESH --rays R.npy --out H.npz`` against a Python
  process that does the same with embreex (`embree_raycast`: read the mesh with trimesh and
  the rays with numpy, build, trace, write ``t`` and ``prim``), on 2M random rays (origins
  uniform in the mesh's own bounds, directions uniform on the sphere) and 2M coherent camera
  rays (the framing camera's 1414 x 1414 image). Our line also gives the median BVH build and
  trace seconds `streamray raycast` prints, and what the rest of the process took.

The processes run as a user's shell runs them, with Python's bytecode cache on (a
``PYTHONDONTWRITEBYTECODE`` in this environment is dropped for them). Beside each wall-clock
median is the median CPU time (user + system) of the same processes: on a loaded machine the
wall clock also counts the time a process waited for a core, the CPU time does not.

``--peer DIR`` runs each command also from another checkout of the project (e.g. the previous
head, ``git worktree add --detach DIR COMMIT``), interleaved with this one's, with this
interpreter and the peer's sources first on ``sys.path``; warm its numba cache first (run each
command once from there). ``--skip-whole`` leaves out the 2M-ray processes.

    .venv/bin/python -m benchmarks.startup                      # the 100k-triangle dragon
    .venv/bin/python -m benchmarks.startup --repeats 3 --rays 500000 --mesh some.ply
    .venv/bin/python -m benchmarks.startup --peer ../peer --repeats 7
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: The repository (the peer runs as ``python -m benchmarks.startup`` from here).
REPO = Path(__file__).resolve().parents[1]
#: The default mesh: the 100k-triangle Stanford dragon of the shared scenes (``../shared`` of
#: the repository, or of a directory above it for a git worktree).
DRAGON = next(
    (
        base / "shared/scenes/stanford_dragon_100k/dragon.ply"
        for base in REPO.parents
        if (base / "shared/scenes").is_dir()
    ),
    REPO.parent / "shared/scenes/stanford_dragon_100k/dragon.ply",
)
#: What the issue asks (issue 24, target 2), printed beside each figure.
TARGETS = {"help": 0.3, "before_work": 0.5, "whole_ratio": 0.8}
#: The tiny simulate run: one 8x8 stream on one core.
TINY_SIMULATE = ["simulate", "cornell", "--width", "8", "--height", "8", "--spp", "1",
                 "--set", "stream_size=8x8", "--set", "cores=1"]  # fmt: skip
#: One triangle and 16 rays for the tiny raycast run.
TRIANGLE_OBJ = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
#: How each streamray process starts: what the console script runs, from the checkout on
#: ``sys.path`` (the process's working directory, ``sys.path[0]`` of ``python -c``).
LAUNCH = "import sys; from streamray_des.cli import main; sys.exit(main(sys.argv[1:]))"


def embree_raycast(mesh: str, rays_file: str, out: str) -> None:
    """The peer's whole process: closest hits of a rays file through embreex, as a user of
    embreex writes it (trimesh reads the mesh)."""
    import numpy as np
    import trimesh
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh

    loaded = trimesh.load(mesh, process=False, force="mesh")
    triangles = np.asarray(loaded.triangles, dtype=np.float32)
    rays = np.load(rays_file)
    scene = rtcore_scene.EmbreeScene()
    TriangleMesh(scene, triangles)
    origins = np.ascontiguousarray(rays[:, 0:3], dtype=np.float32)
    directions = np.ascontiguousarray(rays[:, 3:6], dtype=np.float32)
    far = np.ascontiguousarray(rays[:, 7], dtype=np.float32)
    hits = scene.run(origins, directions, dists=far, output=1)
    prim = np.asarray(hits["primID"], dtype=np.int64)
    t = np.where(prim >= 0, np.asarray(hits["tfar"], dtype=np.float64), np.inf)
    with open(out, "wb") as handle:
        np.savez(handle, t=t, prim=prim)


def _environment(root: Path = REPO) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPATH"] = os.pathsep.join([str(root), *filter(None, [env.get("PYTHONPATH")])])
    return env


#: One run: the command line and the checkout it runs from.
Run = tuple[list[str], Path]
#: One measured process: wall-clock seconds, CPU seconds (user + system), stdout.
Sample = tuple[float, float, str]


def _timed(run: Run) -> Sample:
    """Wall-clock and CPU seconds of one whole process, and its stdout; fails loudly if it
    fails."""
    argv, root = run
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(argv, capture_output=True, text=True, env=_environment(root), cwd=root)
    seconds = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} exited {done.returncode}: {done.stderr.strip()}")
    return seconds, cpu, done.stdout


def interleaved(runs: dict[str, Run], repeats: int) -> dict[str, list[Sample]]:
    """Each run once unmeasured (warm-up), then `repeats` rounds of one of each."""
    for run in runs.values():
        _timed(run)
    out: dict[str, list[Sample]] = {name: [] for name in runs}
    for _ in range(repeats):
        for name, run in runs.items():
            out[name].append(_timed(run))
    return out


def _median(samples: list[Sample]) -> float:
    return statistics.median(sample[0] for sample in samples)


def _median_cpu(samples: list[Sample]) -> float:
    return statistics.median(sample[1] for sample in samples)


#: The seconds on `streamray raycast`'s "build:" and "trace:" lines.
PRINTED = {
    "build": re.compile(r"^build:\s+([0-9.]+) s", re.MULTILINE),
    "trace": re.compile(r"^trace:.*\(([0-9.]+) s\)$", re.MULTILINE),
}


def _printed_seconds(samples: list[Sample], label: str) -> float:
    """The median of the seconds `streamray raycast` printed on its `label` line."""
    values = []
    for _, _, stdout in samples:
        match = PRINTED[label].search(stdout)
        if match is None:
            raise SystemExit(f"no '{label}:' line in streamray raycast's output:\n{stdout}")
        values.append(float(match.group(1)))
    return statistics.median(values)


def _ray_files(mesh: Path, count: int, directory: Path) -> dict[str, Path]:
    """Random rays (origins uniform in the mesh's own bounds, directions uniform on the
    sphere) and coherent ones (the framing camera's image, `benchmarks.raycast`'s rays)."""
    import numpy as np

    from benchmarks.raycast import coherent_rays
    from scenes import load_mesh, load_scene

    points = load_mesh(mesh).reshape(-1, 3)
    lo, hi = points.min(axis=0), points.max(axis=0)
    rng = np.random.default_rng(1)
    directions = rng.normal(size=(count, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    random = np.hstack([lo + (hi - lo) * rng.random((count, 3)), directions,
                        np.zeros((count, 1)), np.full((count, 1), np.inf)])  # fmt: skip
    side = round(count**0.5)
    files = {"random": directory / "random.npy", "coherent": directory / "coherent.npy"}
    np.save(files["random"], random)
    np.save(files["coherent"], coherent_rays(load_scene(str(mesh)), side, side))
    return files


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="measured rounds (median)")
    parser.add_argument("--mesh", type=Path, default=DRAGON, help="mesh file for raycast")
    parser.add_argument("--rays", type=int, default=2_000_000, help="rays per whole-process run")
    parser.add_argument("--peer", type=Path, help="another checkout, run interleaved")
    parser.add_argument("--skip-whole", action="store_true", help="start-up figures only")
    parser.add_argument("--embree-peer", nargs=3, metavar=("MESH", "RAYS", "OUT"),
                        help=argparse.SUPPRESS)  # fmt: skip
    args = parser.parse_args()
    if args.embree_peer is not None:
        embree_raycast(*args.embree_peer)
        return

    roots = {"": REPO}
    if args.peer is not None:
        if not (args.peer / "streamray_des" / "cli" / "__init__.py").is_file():
            raise SystemExit(f"--peer {args.peer}: not a checkout of this project")
        roots = {" (this)": REPO, " (peer)": args.peer.resolve()}

    def streamray(*argv: str) -> dict[str, Run]:
        return {tag: ([sys.executable, "-c", LAUNCH, *argv], root) for tag, root in roots.items()}

    try:
        import embreex  # noqa: F401

        have_embree = True
    except ImportError:
        have_embree = False

    with tempfile.TemporaryDirectory() as name:
        directory = Path(name)
        tiny_mesh = directory / "triangle.obj"
        tiny_mesh.write_text(TRIANGLE_OBJ)
        tiny_rays = directory / "tiny.npy"
        import numpy as np

        rng = np.random.default_rng(0)
        np.save(tiny_rays, np.hstack([rng.uniform(-1, 1, (16, 6)), np.zeros((16, 1)),
                                      np.full((16, 1), np.inf)]))  # fmt: skip
        commands = {
            "streamray --help": ("--help",),
            "streamray raycast --help": ("raycast", "--help"),
            "raycast, tiny input": ("raycast", str(tiny_mesh), "--rays", str(tiny_rays),
                                    "--out", str(directory / "tiny.npz")),
            "simulate, tiny input": tuple(TINY_SIMULATE),
        }  # fmt: skip
        runs = {
            f"{label}{tag}": run
            for label, argv in commands.items()
            for tag, run in streamray(*argv).items()
        }
        start = interleaved(runs, args.repeats)
        print(f"start-up, median of {args.repeats} interleaved rounds (whole processes): "
              "wall clock, CPU (user + system)")  # fmt: skip
        targets = {"streamray --help": "help", "raycast, tiny input": "before_work",
                   "simulate, tiny input": "before_work"}  # fmt: skip
        for label, samples in start.items():
            line = f"  {label:35s} {_median(samples):6.3f} s   CPU {_median_cpu(samples):6.3f} s"
            base = label.removesuffix(" (this)").removesuffix(" (peer)")
            if base in targets:
                line += f"   (target {TARGETS[targets[base]]} s)"
            if base == "raycast, tiny input":
                work = _printed_seconds(samples, "build") + _printed_seconds(samples, "trace")
                line += f"   work printed {work:.4f} s"
            print(line)
        if args.skip_whole:
            return

        files = _ray_files(args.mesh, args.rays, directory)
        print(f"whole process: {args.mesh.name}, {args.rays:,d} rays per file")
        for kind, rays in files.items():
            whole = {
                f"streamray{tag}": run
                for tag, run in streamray("raycast", str(args.mesh), "--rays", str(rays),
                                          "--out", str(directory / "ours.npz")).items()
            }  # fmt: skip
            if have_embree:
                peer = ["--embree-peer", str(args.mesh), str(rays), str(directory / "peer.npz")]
                whole["embreex"] = ([sys.executable, "-m", "benchmarks.startup", *peer], REPO)
            samples = interleaved(whole, args.repeats)
            for name in (name for name in whole if name.startswith("streamray")):
                ours = _median(samples[name])
                build = _printed_seconds(samples[name], "build")
                trace = _printed_seconds(samples[name], "trace")
                line = (
                    f"  {kind:9s} {name:17s} {ours:6.2f} s (build {build:.2f} s, trace "
                    f"{trace:.2f} s, the rest {ours - build - trace:.2f} s)"
                )
                if have_embree:
                    theirs = _median(samples["embreex"])
                    line += f"   embreex {theirs:6.2f} s   ratio {theirs / ours:4.2f}x"
                    line += f" (target {TARGETS['whole_ratio']}x)"
                print(line)
    if not have_embree:
        print("embreex not installed (pip install embreex, the 'peers' extra): no ratio")


if __name__ == "__main__":
    main()
