"""`streamray simulate SCENE`: replay a ray-stream workload through the StreamRay model.

The workload is traced on the fly (default a small frame: 64x64 pixels, 1 sample per pixel,
every tile, seed 0; `--width/--height/--spp/--seed` change it) or read from a workload
directory (`--workload DIR`, written by `streamray workload`; its stream size is taken from
the manifest unless the user sets one). The machine is the `paper` preset, overlaid by
`--config arch.toml` and `--set key=value` overrides (validated). The summary names the
frame the fps is for (`frame.*`), what was simulated and how many cores had work
(`streamray_des.analysis.summary_text`). `--compare integer_units` also runs the other integer-unit
placement on the same streams, prints both side by side and Table 7's speedup and per-core
power saving of `ray_engine` over `filter_engine`; `--compare-config A.toml B.toml` runs two
architecture files side by side.

`--streams K` or `--target-ci X` estimate a whole frame by sampling its streams
(`streamray_des.analysis.frame_estimate`): the frame is `--width/--height/--spp` or, if not
given, the configured `frame.*` (1024x1024 at 64 spp); the output says how many streams were
simulated of how many and gives 95% intervals (`fps_ci95`, `ci95` in the JSON).
`--first-phase M` traces M streams first and simulates streams among them only (two-phase
sampling: each total a ratio estimate on figures known from the trace, `streams_traced` in the
JSON), far tighter for the same number of simulated streams. A sampled run prints and writes
(`--out DIR`) the same tables as a full one.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from streamray_des.kernel.errors import BadInputError
from streamray_des.kernel.limits import DEFAULT_FRAME, check_image_size, seed_argument
from streamray_des.kernel.outputs import (
    check_output_dir,
    check_output_file,
    dumps_strict,
    write_file,
)

COMPARABLE = ("integer_units",)


def add_machine_arguments(parser: argparse.ArgumentParser) -> None:
    """SCENE, --config, --set and --workload: what every command that runs the machine takes."""
    parser.add_argument("scene", metavar="SCENE", help="built-in name, .toml scene or mesh file")
    parser.add_argument("--config", type=Path, default=None, help="architecture TOML file")
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a parameter (dotted or short name)",
    )
    parser.add_argument(
        "--workload",
        type=Path,
        default=None,
        metavar="DIR",
        help="read the streams from a workload directory instead of tracing (its stream size "
        "is the manifest's unless --set or --config gives one; default: trace)",
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_machine_arguments(parser)
    parser.add_argument(
        "--streams",
        type=int,
        default=None,
        metavar="K",
        help="sample K of the frame's streams at random (stratified by tile and sample) "
        "and estimate the frame with 95%% intervals (default: simulate every stream)",
    )
    parser.add_argument(
        "--target-ci",
        type=float,
        default=None,
        metavar="X",
        help="sample streams in batches until every headline figure's 95%% half-width is "
        "<= X relative (e.g. 0.03)",
    )
    parser.add_argument(
        "--first-phase",
        type=int,
        default=0,
        metavar="M",
        help="two-phase sampling: trace M streams first (cheap) and simulate streams among "
        "them only; every total is then a ratio estimate on figures known from the trace, "
        "far tighter for the same --streams (e.g. 2048; default 0: one phase)",
    )
    parser.add_argument(
        "--sample-seed", type=seed_argument, default=0, help="seed of the stream sample (default 0)"
    )
    parser.add_argument(
        "--mode",
        choices=("fast", "detailed"),
        default="fast",
        help="fast (transaction level, default) or detailed (every lane a process)",
    )
    parser.add_argument(
        "--json",
        type=Path,
        default=None,
        metavar="OUT",
        help="write the figures as JSON ('-' for stdout)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="also write every table as CSV (and result.json) into DIR",
    )
    parser.add_argument(
        "--compare",
        choices=COMPARABLE,
        default=None,
        help="also run the other placement; print both side by side and Table 7's speedup "
        "and power saving (default: off)",
    )
    parser.add_argument(
        "--compare-config",
        nargs=2,
        type=Path,
        default=None,
        metavar=("A.toml", "B.toml"),
        help="run two architecture files (each overlaid by --set) on the same streams and "
        "print their figures side by side with B / A (default: off)",
    )
    parser.add_argument(
        "--width",
        type=int,
        default=None,
        help=f"traced frame width, pixels (default {DEFAULT_FRAME[0]}; when sampling, frame.*)",
    )
    parser.add_argument(
        "--height",
        type=int,
        default=None,
        help=f"traced frame height, pixels (default {DEFAULT_FRAME[1]}; when sampling, frame.*)",
    )
    parser.add_argument(
        "--spp",
        type=int,
        default=None,
        help=f"traced samples per pixel (default {DEFAULT_FRAME[2]}; when sampling, frame.*)",
    )
    parser.add_argument(
        "--max-depth", type=int, default=None, help="most bounces per path (default the scene's)"
    )
    parser.add_argument("--seed", type=seed_argument, default=0, help="tracer random seed")


def workload_source(args: argparse.Namespace, arch: Any) -> Any:
    """The workload `simulate` replays: `--workload DIR` if given, else traced on the fly."""
    from streamray_des.analysis.results import check_recorded_workload
    from streamray_des.machine.replay import recorded_workload, traced_workload

    stream = (arch.core.stream_width, arch.core.stream_height)
    if args.workload is not None:
        if not (args.workload / "manifest.json").is_file():
            raise BadInputError(args.workload, "manifest.json", "not a workload directory")
        source = recorded_workload(args.workload)
        check_recorded_workload(source, arch, args.workload)
        return source
    return traced_workload(args.scene, stream, **traced_frame(args, arch))


def workload_stream_size(args: argparse.Namespace) -> list[str]:
    """``--workload DIR``'s recorded stream size as an override, unless the user set one
    (``--set stream_size=...`` or ``core.stream_size`` in ``--config``)."""
    from streamray_des.kernel.params import parse_assignment, read_toml

    if args.workload is None:
        return []
    manifest = args.workload / "manifest.json"
    if not manifest.is_file():
        raise BadInputError(args.workload, "manifest.json", "not a workload directory")
    keys = {parse_assignment(text)[0] for text in args.overrides}
    if keys & {"stream_size", "core.stream_size"}:
        return []
    if args.config is not None and "stream_size" in read_toml(args.config).get("core", {}):
        return []
    try:
        recorded = json.loads(manifest.read_text(encoding="utf-8"))["settings"]["stream_size"]
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise BadInputError(manifest, "settings.stream_size", f"unreadable: {error}") from None
    return [f"core.stream_size={recorded}"]


def traced_frame(args: argparse.Namespace, arch: Any) -> dict[str, Any]:
    """The frame to trace (``--width/--height/--spp/--max-depth/--seed``), checked, as the
    keyword arguments of `traced_workload` and `traced_population`."""
    try:
        check_image_size(args.width, args.height, args.spp, args.max_depth)
    except BadInputError as error:
        option = "--" + (error.field or "width").replace("_", "-").replace(" x ", "/--")
        raise BadInputError(None, option, error.reason) from None
    return {
        "width": args.width,
        "height": args.height,
        "spp": args.spp,
        "max_depth": args.max_depth,
        "seed": args.seed,
        "simd_width": arch.core.simd_width,
        "leaf_size": arch.frame.bvh_leaf_size,
    }


def _pct(value: float) -> str:
    return f"{100 * value:5.1f}%"


def format_summary(result: Any) -> str:
    """The summary table `simulate` prints (`streamray_des.analysis.summary_text`)."""
    from streamray_des.analysis.summary_text import format_summary as format_payload

    return format_payload(result.to_dict())


def compare_placements(results: dict[str, Any]) -> dict[str, float]:
    """Table 7: speedup (filter_engine cycles / ray_engine cycles) and per-core power saving
    (1 - P_ray_engine / P_filter_engine)."""
    engine, baseline = results["ray_engine"], results["filter_engine"]
    return {
        "speedup": baseline.cycles / engine.cycles if engine.cycles else 0.0,
        "power_saving": 1 - engine.power_mw_per_core / baseline.power_mw_per_core
        if baseline.power_mw_per_core
        else 0.0,
        "ray_engine_cycles": engine.cycles,
        "filter_engine_cycles": baseline.cycles,
        "ray_engine_power_mw_per_core": engine.power_mw_per_core,
        "filter_engine_power_mw_per_core": baseline.power_mw_per_core,
    }


def _resolve_frame(args: argparse.Namespace, arch: Any, sampling: bool) -> None:
    """Fill in --width/--height/--spp: the configured frame when sampling, else the small
    default frame."""
    defaults = (
        (arch.frame.width_px, arch.frame.height_px, arch.frame.samples_per_pixel)
        if sampling
        else DEFAULT_FRAME
    )
    for name, value in zip(("width", "height", "spp"), defaults, strict=True):
        if getattr(args, name, None) is None:
            setattr(args, name, value)


def frame_population(args: argparse.Namespace, arch: Any) -> Any:
    """The population of streams a sampled estimate draws from (`--workload` or traced)."""
    from streamray_des.analysis.frame_estimate import recorded_population, traced_population

    if args.workload is not None:
        workload_source(args, arch)  # the same checks as an unsampled run
        return recorded_population(args.workload)
    stream = (arch.core.stream_width, arch.core.stream_height)
    return traced_population(args.scene, stream, **traced_frame(args, arch))


def _estimate(args: argparse.Namespace, machine: Any, placement: str) -> Any:
    from tqdm import tqdm

    from streamray_des.analysis.frame_estimate import estimate_frame

    population = frame_population(args, machine)
    with tqdm(
        total=args.streams or 0,
        unit="stream",
        desc=f"sampling {population.scene} ({placement})",
        file=sys.stderr,
        disable=None,
    ) as bar:

        def reporter(what: str) -> Callable[[int, int], None]:
            def report(done: int, planned: int) -> None:
                bar.set_description(what, refresh=False)
                bar.total = planned
                bar.n = done
                bar.refresh()

            return report

        return estimate_frame(
            population,
            machine,
            mode=args.mode,
            streams=args.streams,
            target_ci=args.target_ci,
            seed=args.sample_seed,
            progress=reporter(f"sampling {population.scene} ({placement})"),
            first_phase=args.first_phase,
            traced=reporter(f"tracing {population.scene} (first phase)"),
        )


def run(args: argparse.Namespace) -> int:
    if args.streams is not None and args.streams < 1:
        raise BadInputError(None, "--streams", f"must be >= 1, got {args.streams}")
    if args.target_ci is not None and not 0 < args.target_ci < 1:
        raise BadInputError(None, "--target-ci", "must be > 0 and < 1 (a relative half-width; "
                            f"100% or more says nothing), got {args.target_ci}")  # fmt: skip
    check_outputs(args)
    variants = machine_variants(args)
    sampling = args.streams is not None or args.target_ci is not None
    _resolve_frame(args, next(iter(variants.values())), sampling)
    if args.workload is not None:  # every machine checked against the workload before any work
        for machine in variants.values():
            workload_source(args, machine)
    results = {
        name: _estimate(args, machine, name) if sampling else _simulate(args, machine, name)
        for name, machine in variants.items()
    }
    main = next(iter(results.values()))
    if args.compare == "integer_units":
        main = results[variants_base(args)]
    payload = main.to_dict()
    if len(results) == 1:
        print(format_summary(main))
    else:
        from streamray_des.analysis.summary_text import format_comparison

        runs = {name: result.to_dict() for name, result in results.items()}
        print(format_comparison(runs))
        payload["runs"] = runs
    _finish(args, results, payload)
    if args.out is not None:
        if len(results) == 1:
            main.write(args.out)
        else:
            for name, result in results.items():
                result.write(args.out / name)
    return 0


def variants_base(args: argparse.Namespace) -> str:
    """The placement of the configuration given (`--compare integer_units` prints it)."""
    from streamray_des.machine.config import load_config

    return str(load_config(args.config, overrides=args.overrides).core.integer_units)


def machine_variants(args: argparse.Namespace) -> dict[str, Any]:
    """The machines to run, by name: the configuration given; with `--compare integer_units`
    both placements of it; with `--compare-config A B` each file overlaid by `--set`."""
    from streamray_des.kernel.params import apply_overrides
    from streamray_des.machine.config import load_config

    if args.compare_config is not None:
        if args.config is not None or args.compare is not None:
            raise BadInputError(
                None, "--compare-config", "takes the place of --config and --compare"
            )
        paths = list(args.compare_config)
        names = [path.stem for path in paths]
        if len(set(names)) < len(names):
            names = [str(path) for path in paths]
        out = {}
        for name, path in zip(names, paths, strict=True):
            local = argparse.Namespace(**{**vars(args), "config": path})
            overrides = [*workload_stream_size(local), *args.overrides]
            out[name] = load_config(path, overrides=overrides)
        return out
    arch = load_config(args.config, overrides=[*workload_stream_size(args), *args.overrides])
    if args.compare == "integer_units":
        return {
            placement: apply_overrides(arch, [f"core.integer_units={placement}"])
            for placement in ("ray_engine", "filter_engine")
        }
    return {str(arch.core.integer_units): arch}


def _simulate(args: argparse.Namespace, machine: Any, name: str) -> Any:
    """One full run of `machine`, with a bar counting streams simulated."""
    from tqdm import tqdm

    from streamray_des.analysis.results import simulate_workload

    source = workload_source(args, machine)
    with tqdm(
        total=source.streams_total,
        unit="stream",
        desc=f"simulating {source.scene} ({name})",
        file=sys.stderr,
        disable=None,
    ) as bar:
        return simulate_workload(source, machine, mode=args.mode, progress=bar.update)


def _finish(args: argparse.Namespace, results: dict[str, Any], payload: dict[str, Any]) -> None:
    """Table 7's comparison (if asked) and the JSON output."""
    if args.compare == "integer_units":
        table7 = compare_placements(results)
        payload["compare"] = table7
        print(
            f"  Table 7: ray_engine over filter_engine: speedup {table7['speedup']:.3f}, "
            f"per-core power saving {_pct(table7['power_saving']).strip()} "
            f"({table7['ray_engine_power_mw_per_core']:.1f} vs "
            f"{table7['filter_engine_power_mw_per_core']:.1f} mW)"
        )
    if args.json is not None:
        text = dumps_strict(payload, indent=2)
        if str(args.json) == "-":
            print(text)
        else:
            write_file(args.json, text + "\n")


def check_outputs(args: argparse.Namespace) -> None:
    """`--json FILE` and `--out DIR` checked writable before any work (`BadInputError`)."""
    if args.json is not None and str(args.json) != "-":
        check_output_file(args.json, "--json")
    if args.out is not None:
        check_output_dir(args.out, "--out")
