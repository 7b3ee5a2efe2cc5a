"""The text `streamray simulate` prints: one layout for a full run and a sampled estimate.

It reads the `--json` object (`SimulationResult.to_dict`, `FrameEstimate.to_dict`), so the
printed figures are the saved ones. A sampled estimate's 95% intervals (``ci95``) are shown
beside its figures; an interval moved to its figure's domain is marked, and a figure whose
sample gave no variance says so instead of showing one.
"""

from __future__ import annotations

from typing import Any

#: Energy units, largest first: (factor from pJ, name).
ENERGY_UNITS: tuple[tuple[float, str], ...] = ((1e12, "J"), (1e9, "mJ"), (1e6, "µJ"), (1e3, "nJ"))
#: Width of a row's label.
LABEL = 24


def energy_unit(pj: float) -> tuple[float, str]:
    """(factor from pJ, unit name) that shows `pj` picojoules as 1–999 of the unit."""
    for factor, unit in ENERGY_UNITS:
        if abs(pj) >= factor:
            return factor, unit
    return 1.0, "pJ"


def _pct(value: float) -> str:
    return f"{100 * value:5.1f}%"


def _row(label: str, text: str) -> str:
    return f"  {label:<{LABEL}}{text}"


def _interval(d: dict[str, Any], path: tuple[str, ...], fmt: Any) -> str:
    """The 95% interval text of the figure at `path` in ``d["ci95"]`` ("" for a full run)."""
    ci = d.get("ci95")
    if ci is None:
        return ""
    node: Any = ci
    for key in path:
        node = node[key]
    low, high = node
    if low is None or high is None:
        return "   (no interval: one stream in a stratum gives no variance)"
    name = ".".join(path)
    marked = " *" if name in ci.get("bounded", []) else ""
    return f"   95% [{fmt(low)}, {fmt(high)}]{marked}"


def _sampling_notes(d: dict[str, Any]) -> list[str]:
    """What a sampled estimate's intervals need said (lines): none, or ends moved to the
    domain."""
    ci = d["ci95"]
    notes = []
    if ci["cycles"][0] is None:
        notes += [
            "note: no intervals: each stratum needs two simulated streams for a variance;",
            "  a frame's streams differ by tile, so one stream can be far off (--streams 4+)",
        ]
    if ci.get("bounded"):
        notes += [
            "note: * too few streams for a useful interval: the t interval crossed the",
            "  figure's domain, and its end is put at the domain's (a total at least what the",
            "  simulated streams hold, a utilisation in [0, 1]); use more --streams or",
            "  --first-phase M",
        ]
    return notes


def format_summary(d: dict[str, Any]) -> str:
    """The summary of one run or estimate, from its `--json` object."""
    core = d["config"]["core"]
    cores, with_work = core["cores"], d.get("cores_with_work", core["cores"])
    sampled = "ci95" in d
    lines = [
        f"{d['scene']}: {d['simulated']}; {d['mode']} mode",
        _row(
            "machine",
            f"{cores} core(s), N = {core['simd_width']}, {core['clock_mhz']:g} MHz; "
            f"{with_work} of {cores} core(s) had work",
        ),
    ]
    cycles_label = "frame cycles" if sampled else "cycles"
    seconds = f"({d['seconds'] * 1e3:,.3f} ms at {core['clock_mhz']:g} MHz)"
    lines.append(
        _row(cycles_label, f"{d['cycles']:>16,}   {seconds}")
        + _interval(d, ("cycles",), lambda v: f"{v:,.0f}")
    )
    stalls = {k: v for k, v in d["stall_cycles"].items() if v}
    total = max(1, d["busy_cycles"] + sum(stalls.values()))
    busy = d["busy_cycles"]
    lines.append(_row("busy core-cycles", f"{busy:>16,}   {_pct(busy / total)}"))
    lines.append("  stalls (core-cycles, by cause)")
    for cause, value in sorted(stalls.items(), key=lambda kv: -kv[1]):
        lines.append(_row(f"  {cause}", f"{value:>16,}   {_pct(value / total)}"))
    lines.append(
        "  SIMD utilisation, secondary rays (stall-adjusted: every held cycle; oracle: no stalls)"
    )
    oracle = d.get("oracle_utilization", {})
    for stage, value in d["utilization"].items():
        bound = oracle.get(stage)
        bound_text = f"   oracle {_pct(bound)}" if bound is not None else ""
        lines.append(
            _row(f"  {stage}", f"{_pct(value):>16}{bound_text}")
            + _interval(d, ("utilization", stage), lambda v: _pct(v).strip())
        )
    if d.get("utilization_paper"):
        lines.append(
            "  Table 4's utilisation (issue + operand and partition stalls; no drains;"
            " no stall: neither)"
        )
        free = d.get("utilization_no_stall", {})
        for stage, value in d["utilization_paper"].items():
            bound = free.get(stage)
            bound_text = f"   no stall {_pct(bound)}" if bound is not None else ""
            lines.append(
                _row(f"  {stage}", f"{_pct(value):>16}{bound_text}")
                + _interval(d, ("utilization_paper", stage), lambda v: _pct(v).strip())
            )
    mix = "  ".join(f"{k} {_pct(v).strip()}" for k, v in d["op_mix"].items())
    lines.append(_row("op mix", mix))
    lines.append(_row("ray-buffer hits", f"{_pct(d['buffer_hit_rate']):>16}"))
    factor, unit = energy_unit(d["energy_pj"])
    lines.append(
        _row(
            "energy" + (" (the frame)" if sampled else " (this run)"),
            f"{d['energy_pj'] / factor:>13,.3f} {unit:<2}",
        )
        + f"   {d['power_mw_per_core']:.1f} mW per core (DRAM excluded)"
        + _interval(d, ("energy_pj",), lambda v: f"{v / factor:,.3f} {unit}")
    )
    lines.append(_row("throughput", f"{d['rays_per_second'] / 1e6:>13,.2f} Mrays/s"))
    frame = d["frame"]["label"]
    lines.append(
        _row("fps", f"{d['fps']:>16.3f}   for frame.* = {frame}")
        + _interval(d, ("fps",), lambda v: f"{v:.3f}")
    )
    lines += [f"  {line}" for line in _fps_rule(sampled, cores, with_work)]
    if sampled:
        lines += [f"  {line}" for line in _sampling_notes(d)]
    return "\n".join(lines)


def _fps_rule(sampled: bool, cores: int, with_work: int) -> list[str]:
    """How the fps was reached from what was simulated."""
    if sampled:
        return [
            "fps rule: frame cycles = mean first fill + Σ streams' steady cycles / cores",
            "  (balanced work queue, no inter-core DRAM contention)",
        ]
    rule = ["fps rule: the frame takes the simulated time × frame camera rays / simulated ones"]
    if with_work < cores:
        rule.append(
            f"  ({cores - with_work} core(s) had no stream: assumed to work as the "
            f"{with_work} with work did)"
        )
    return rule


def comparison_rows(d: dict[str, Any]) -> list[tuple[str, float, str]]:
    """(figure, value, format) rows of one run for `format_comparison`."""
    stalls = d["stall_cycles"]
    total = max(1, d["busy_cycles"] + sum(stalls.values()))
    rows = [
        ("cores", d["config"]["core"]["cores"], "d"),
        ("cores with work", d.get("cores_with_work", d["config"]["core"]["cores"]), "d"),
        ("SIMD width N", d["config"]["core"]["simd_width"], "d"),
        ("cycles", d["cycles"], ",.0f"),
        ("busy core-cycles %", 100 * d["busy_cycles"] / total, ".1f"),
    ]
    rows += [(f"  stall {c} %", 100 * v / total, ".1f") for c, v in sorted(stalls.items())]
    rows += [(f"utilisation {k} %", 100 * v, ".1f") for k, v in d["utilization"].items()]
    rows += [(f"oracle {k} %", 100 * v, ".1f") for k, v in d.get("oracle_utilization", {}).items()]
    paper = d.get("utilization_paper", {})
    rows += [(f"Table 4 utilisation {k} %", 100 * v, ".1f") for k, v in paper.items()]
    rows += [(f"op mix {k} %", 100 * v, ".1f") for k, v in d["op_mix"].items()]
    rows += [
        ("ray-buffer hits %", 100 * d["buffer_hit_rate"], ".1f"),
        ("energy µJ", d["energy_pj"] / 1e6, ",.3f"),
        ("power mW per core", d["power_mw_per_core"], ".1f"),
        ("Mrays/s", d["rays_per_second"] / 1e6, ".2f"),
        ("fps", d["fps"], ".4f"),
    ]
    return rows


def format_comparison(runs: dict[str, dict[str, Any]]) -> str:
    """Several runs' figures side by side (one column per run, from their `--json` objects),
    and each later run's ratio to the first."""
    names = list(runs)
    first = runs[names[0]]
    tables = [{label: (v, fmt) for label, v, fmt in comparison_rows(runs[n])} for n in names]
    labels = list(dict.fromkeys(label for table in tables for label in table))
    label_width = max(len(label) for label in labels) + 2
    ratios = [f"{n} / {names[0]}" for n in names[1:]]
    width = max(12, *(len(n) for n in names + ratios)) + 2
    lines = [
        f"{first['scene']}: {first['simulated']}; {first['mode']} mode",
        f"  fps for frame.* = {first['frame']['label']}",
        f"  {'figure':<{label_width}}" + "".join(f"{n:>{width}}" for n in names + ratios),
    ]
    for label in labels:
        cells = []
        for table in tables:
            value, fmt = table.get(label, (None, ""))
            cells.append(f"{'-' if value is None else format(value, fmt):>{width}}")
        base = tables[0].get(label, (None, ""))[0]
        for table in tables[1:]:
            other = table.get(label, (None, ""))[0]
            ratio = f"{other / base:.3f}" if other is not None and base else "-"
            cells.append(f"{ratio:>{width}}")
        lines.append(f"  {label:<{label_width}}" + "".join(cells))
    return "\n".join(lines)


__all__ = ["comparison_rows", "energy_unit", "format_comparison", "format_summary"]
