"""`streamray simulate SCENE`: replay a ray-stream workload through the StreamRay model.

The workload is traced on the fly (default a small frame: 64x64 pixels, 1 sample per pixel,
every tile, seed 0; `--width/--height/--spp/--seed` change it) or read from a workload
directory (`--workload DIR`, written by `streamray workload`). The machine is the `paper`
preset, overlaid by `--config arch.toml` and `--set key=value` overrides (validated).
`--compare integer_units` also runs the other integer-unit placement on the same streams and
prints Table 7's speedup and per-core power saving of `ray_engine` over `filter_engine`.

`--streams K` or `--target-ci X` estimate a whole frame by sampling its streams
(`streamray_des.frame_estimate`): the frame is `--width/--height/--spp` or, if not given, the
configured `frame.*` (1024x1024 at 64 spp); the output says how many streams were simulated of
how many and gives 95% intervals (`fps_ci95`, `ci95` in the JSON). `--first-phase M` traces M
streams first and simulates streams among them only (two-phase sampling: each total a ratio
estimate on figures known from the trace, `streams_traced` in the JSON), far tighter for the
same number of simulated streams.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from streamray_des.errors import BadInputError
from streamray_des.limits import check_image_size, seed_argument
from streamray_des.outputs import check_output_dir, check_output_file, dumps_strict, write_file

NAME = "simulate"
HELP = "replay a workload through the hardware model: cycles, stalls, utilisation, energy, fps"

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
        help="read the streams from a workload directory instead of tracing",
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from streamray_des.replay import DEFAULT_FRAME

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
        help="also run the other placement; print Table 7's speedup and power saving",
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
    from streamray_des.replay import recorded_workload, traced_workload

    stream = (arch.core.stream_width, arch.core.stream_height)
    if args.workload is not None:
        if not (args.workload / "manifest.json").is_file():
            raise BadInputError(args.workload, "manifest.json", "not a workload directory")
        source = recorded_workload(args.workload)
        recorded = str(source.settings.get("stream_size", ""))
        if recorded != arch.core.stream_size:
            raise BadInputError(
                args.workload,
                "settings.stream_size",
                f"recorded with {recorded} streams but core.stream_size is "
                f"{arch.core.stream_size} (use --set stream_size={recorded})",
            )
        return source
    return traced_workload(args.scene, stream, **traced_frame(args, arch))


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
    }


def _pct(value: float) -> str:
    return f"{100 * value:5.1f}%"


def format_summary(result: Any) -> str:
    """The summary table `simulate` prints."""
    d = result.to_dict()
    cores = d["config"]["core"]["cores"]
    total = max(1, d["cycles"] * cores)
    lines = [
        f"{d['scene']}: {d['streams_simulated']} of {d['streams_total']} streams, "
        f"{d['mode']} mode, {cores} core(s), N = {d['config']['core']['simd_width']}",
        f"  cycles            {d['cycles']:>14,}   ({d['seconds'] * 1e3:.3f} ms simulated)",
        f"  busy core-cycles  {d['busy_cycles']:>14,}   {_pct(d['busy_cycles'] / total)}",
    ]
    for cause, cycles in sorted(d["stall_cycles"].items(), key=lambda kv: -kv[1]):
        if cycles:
            lines.append(f"    {cause:<16}{cycles:>14,}   {_pct(cycles / total)}")
    lines.append("  SIMD utilisation (secondary rays)   model  oracle")
    for stage, value in d["utilization"].items():
        oracle = d["oracle_utilization"].get(stage, float("nan"))
        lines.append(f"    {stage:<32}{_pct(value)}  {_pct(oracle)}")
    mix = "  ".join(f"{k} {_pct(v).strip()}" for k, v in d["op_mix"].items())
    lines += [
        f"  op mix            {mix}",
        f"  ray-buffer hits   {_pct(d['buffer_hit_rate'])}",
        f"  energy            {d['energy_pj'] / 1e6:,.3f} uJ   "
        f"{d['power_mw_per_core']:.1f} mW per core (DRAM excluded)",
        f"  throughput        {d['rays_per_second'] / 1e6:,.2f} Mrays/s   "
        f"{d['fps']:.3f} fps for the configured frame",
    ]
    return "\n".join(lines)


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
    from streamray_des.replay import DEFAULT_FRAME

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
    from streamray_des.frame_estimate import recorded_population, traced_population

    if args.workload is not None:
        workload_source(args, arch)  # the same checks as an unsampled run
        return recorded_population(args.workload)
    stream = (arch.core.stream_width, arch.core.stream_height)
    return traced_population(args.scene, stream, **traced_frame(args, arch))


def _estimate(args: argparse.Namespace, machine: Any, placement: str) -> Any:
    from tqdm import tqdm

    from streamray_des.frame_estimate import estimate_frame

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
    from tqdm import tqdm

    from streamray_des.config import load_config
    from streamray_des.params import apply_overrides
    from streamray_des.results import simulate_workload

    if args.streams is not None and args.streams < 1:
        raise BadInputError(None, "--streams", f"must be >= 1, got {args.streams}")
    if args.target_ci is not None and not 0 < args.target_ci < 1:
        raise BadInputError(None, "--target-ci", "must be > 0 and < 1 (a relative half-width; "
                            f"100% or more says nothing), got {args.target_ci}")  # fmt: skip
    check_outputs(args)
    arch = load_config(args.config, overrides=args.overrides)
    sampling = args.streams is not None or args.target_ci is not None
    _resolve_frame(args, arch, sampling)
    if sampling:
        return _run_sampled(args, arch)
    placements = [arch.core.integer_units]
    if args.compare == "integer_units":
        placements = ["ray_engine", "filter_engine"]
    results: dict[str, Any] = {}
    for placement in placements:
        machine = apply_overrides(arch, [f"core.integer_units={placement}"])
        source = workload_source(args, machine)
        with tqdm(
            total=source.streams_total,
            unit="stream",
            desc=f"simulating {source.scene} ({placement})",
            file=sys.stderr,
            disable=None,
        ) as bar:
            results[placement] = simulate_workload(
                source, machine, mode=args.mode, progress=bar.update
            )
    main = results[arch.core.integer_units]
    print(format_summary(main))
    _finish(args, results, main.to_dict(), arch.core.integer_units)
    if args.out is not None:
        main.write(args.out)
    return 0


def _run_sampled(args: argparse.Namespace, arch: Any) -> int:
    """`--streams K` / `--target-ci X`: a sampled estimate of the frame."""
    from streamray_des.frame_estimate import describe
    from streamray_des.params import apply_overrides

    placements = [arch.core.integer_units]
    if args.compare == "integer_units":
        placements = ["ray_engine", "filter_engine"]
    results: dict[str, Any] = {}
    for placement in placements:
        machine = apply_overrides(arch, [f"core.integer_units={placement}"])
        results[placement] = _estimate(args, machine, placement)
    main = results[arch.core.integer_units]
    print(describe(main))
    payload = main.to_dict()
    _finish(args, results, payload, arch.core.integer_units)
    if args.out is not None:
        write_file(args.out / "result.json", dumps_strict(payload, indent=2) + "\n")
    return 0


def _finish(args: argparse.Namespace, results: dict[str, Any], payload: dict[str, Any],
            placement: str) -> None:  # fmt: skip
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
