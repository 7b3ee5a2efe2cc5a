"""The architecture configuration: one frozen section per block, presets, TOML and ``--set``.

`ArchConfig` gathers one section per block: `CoreConfig` (lanes, clock, cores, stream size,
integer-unit placement), `FrameConfig` (the frame fps refers to), and each block's own
``XxxConfig`` (ray_buffer, scratchpad, afu, interconnect, kernel_control,
filter_accelerator, execution_units, energy, dram), and `LinkConfig` (the links' latencies).
Every parameter has one owner: a block
config that repeats another section's field (e.g. ``afu.banks``) gets it copied from its
owner (`MIRRORS`), and naming a repeat in a file or ``--set`` is an error naming the owner.
The short sweep names of DESIGN.md map to dotted fields through `SHORT_NAMES`.

    config = load_config("arch.toml", overrides=["simd_width=16", "ray_buffer.buffer_kb=256"])
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from components.afu import AfuConfig
from components.choices import IntegerUnits as IntegerUnits
from components.choices import Interconnect as Interconnect
from components.dram import DramClocks, DramConfig
from components.energy import EnergyConfig
from components.filter_accelerator import FilterAcceleratorConfig
from components.interconnect import InterconnectConfig
from components.kernel_control import KernelControlConfig
from components.kernel_schedule import ExecutionUnitsConfig
from components.ray_buffer import RayBufferConfig
from components.scratchpad import ScratchpadConfig
from streamray_des.kernel.clock import Clock
from streamray_des.kernel.errors import BadInputError
from streamray_des.kernel.limits import (
    DEFAULT_LEAF_SIZE,
    LEAF_SIZE_WHY,
    MAX_IMAGE_SIDE,
    MAX_LEAF_SIZE,
    MAX_SPP,
    check_image_size,
    check_stream_size,
)
from streamray_des.kernel.params import (
    Config,
    ConfigError,
    apply_overrides,
    merge_mapping,
    param,
    read_toml,
    section_doc,
)
from streamray_des.machine.topology import LinkConfig

# Interconnect variants and integer-unit placements live in components.choices (re-exported
# here); the fields below spell the Literal out, since ruff's RUF009 cannot see through an alias.

_STREAM_SIZE = re.compile(r"^([1-9][0-9]*)x([1-9][0-9]*)$")


def _check_stream_size(value: str) -> str | None:
    match = _STREAM_SIZE.match(value)
    if not match:
        return "must be WIDTHxHEIGHT in rays, e.g. '64x64'"
    try:
        check_stream_size(int(match[1]), int(match[2]), "stream_size")
    except BadInputError as error:
        return error.reason.rsplit(", got ", 1)[0]  # the caller adds the value
    return None


@dataclass(frozen=True)
class CoreConfig(Config):
    """Whole-core parameters (Table 2 and Sections 3-4 of the paper)."""

    clock_mhz: float = param(
        500.0,
        "MHz",
        "Section 4: the achievable 90 nm clock, limited by the interconnect",
        min=1,
        max=10_000,
        max_why="10 GHz, past any CMOS logic clock",
    )
    simd_width: int = param(
        12, "lanes", "Section 4.2: N = 12 is the paper's optimum (Tables 4, 5)", min=1, max=64
    )
    cores: int = param(
        16,
        "cores",
        "paper silent; 16 SIMD cores as in the 90 nm G80 it compares with (~6 W at 350 mW/core)",
        min=1,
        max=256,
        max_why="16x the paper's 16; every core is built and stepped, ~0.3 s each even idle",
    )
    stream_size: str = param(
        "64x64",
        "rays (width x height)",
        "Table 2: 64x64 (16 KB) gives higher utilisation than 32x32 (Tables 4, 5)",
        check=_check_stream_size,
    )
    integer_units: Literal["ray_engine", "filter_engine"] = param(
        "ray_engine",
        "placement",
        "Section 3: address arithmetic sits in the AGUs (filter_engine is the Table 7 baseline)",
    )

    @property
    def stream_width(self) -> int:
        """Stream width in rays (64 for "64x64")."""
        return int(self.stream_size.split("x")[0])

    @property
    def stream_height(self) -> int:
        """Stream height in rays (64 for "64x64")."""
        return int(self.stream_size.split("x")[1])

    def clock(self) -> Clock:
        """The core clock."""
        return Clock(self.clock_mhz)


@dataclass(frozen=True)
class FrameConfig(Config):
    """The rendered frame whose time gives frames per second (Table 2)."""

    width_px: int = param(
        1024, "pixels", "Table 2: 1024 x 1024 image", min=1, max=MAX_IMAGE_SIDE,
        max_why="16K, past any display (streamray_des.kernel.limits)",
    )  # fmt: skip
    height_px: int = param(
        1024, "pixels", "Table 2: 1024 x 1024 image", min=1, max=MAX_IMAGE_SIDE,
        max_why="16K, past any display (streamray_des.kernel.limits)",
    )  # fmt: skip
    samples_per_pixel: int = param(
        64, "samples/pixel", "Table 2: 64 samples per pixel", min=1, max=MAX_SPP,
        max_why="1000x the paper's 64 (streamray_des.kernel.limits)",
    )  # fmt: skip
    # The traced workload's, not the machine's: the BVH the frame is traced on
    # (workloads.bvh.build_bvh). No block reads it; its streams' filter steps differ.
    bvh_leaf_size: int = param(
        DEFAULT_LEAF_SIZE, "triangles", "not stated by the paper: at most 4 triangles per "
        "BVH leaf, where the binned SAH finds a leaf no dearer than a split "
        "(workloads.bvh.build_bvh)",
        min=1, max=MAX_LEAF_SIZE, max_why=f"{LEAF_SIZE_WHY} (streamray_des.kernel.limits)",
    )  # fmt: skip

    def validate(self) -> None:
        try:
            check_image_size(self.width_px, self.height_px, self.samples_per_pixel)
        except BadInputError as error:
            raise ConfigError(None, "width_px", error.reason) from None

    @property
    def primary_rays(self) -> int:
        """Camera rays per frame."""
        return self.width_px * self.height_px * self.samples_per_pixel


#: Largest numerator or denominator of the DRAM-cycles-per-core-cycle fraction: the fast
#: model multiplies cycles (up to the 10^11-cycle guard) by them in 64-bit integers.
MAX_CLOCK_RATIO_TERM = 10**7

#: Fields a block's config repeats from another section: (section, field) -> owner (dotted).
#: The owner is the one source of truth; `ArchConfig` copies it into the repeats (in this
#: order), and a file or ``--set`` naming a repeat is an error that names the owner.
MIRRORS: dict[tuple[str, str], str] = {
    ("ray_buffer", "simd_width"): "core.simd_width",
    ("afu", "simd_width"): "core.simd_width",
    ("interconnect", "simd_width"): "core.simd_width",
    ("afu", "integer_units"): "core.integer_units",
    ("interconnect", "integer_units"): "core.integer_units",
    ("afu", "banks"): "ray_buffer.banks",
    ("interconnect", "banks"): "ray_buffer.banks",
    ("afu", "interconnect"): "interconnect.interconnect",
    ("interconnect", "stream_assembly"): "afu.stream_assembly",
    ("afu", "record_layout"): "ray_buffer.record_layout",
    ("interconnect", "record_layout"): "ray_buffer.record_layout",
    ("afu", "bank_width_bytes"): "ray_buffer.bank_width_bytes",
    ("interconnect", "bank_width_bytes"): "ray_buffer.bank_width_bytes",
    ("filter_accelerator", "bank_port_bytes"): "ray_buffer.bank_width_bytes",
}


@dataclass(frozen=True)
class ArchConfig(Config):
    """Every parameter of one modelled StreamRay system, one section per block."""

    core: CoreConfig = field(
        default_factory=CoreConfig, metadata=section_doc("whole-core parameters the paper sweeps")
    )
    frame: FrameConfig = field(
        default_factory=FrameConfig, metadata=section_doc("the frame that fps refers to")
    )
    ray_buffer: RayBufferConfig = field(
        default_factory=RayBufferConfig,
        metadata=section_doc("the two banked ray buffers (double buffering)"),
    )
    scratchpad: ScratchpadConfig = field(
        default_factory=ScratchpadConfig,
        metadata=section_doc("the dual-ported scratchpad staging scene data and textures"),
    )
    afu: AfuConfig = field(
        default_factory=AfuConfig, metadata=section_doc("the address fetch unit's N AGU lanes")
    )
    interconnect: InterconnectConfig = field(
        default_factory=InterconnectConfig,
        metadata=section_doc("the 4 x N multiplexer network between banks and lanes"),
    )
    kernel_control: KernelControlConfig = field(
        default_factory=KernelControlConfig,
        metadata=section_doc("kernel control's sequencing overheads"),
    )
    filter_accelerator: FilterAcceleratorConfig = field(
        default_factory=FilterAcceleratorConfig,
        metadata=section_doc("each filter-accelerator lane's register files and partition"),
    )
    execution_units: ExecutionUnitsConfig = field(
        default_factory=ExecutionUnitsConfig,
        metadata=section_doc("each filter-accelerator lane's execution units and latencies"),
    )
    energy: EnergyConfig = field(
        default_factory=EnergyConfig,
        metadata=section_doc("the 90 nm energy table, areas and leakage"),
    )
    dram: DramConfig = field(
        default_factory=DramConfig,
        metadata=section_doc("main memory: DDR3-1600 x8 channels shared by every core"),
    )
    links: LinkConfig = field(
        default_factory=LinkConfig,
        metadata=section_doc("wire latencies of the links between one core's blocks"),
    )

    def __post_init__(self) -> None:
        # Copy each owner's value into the sections that repeat it (before validating them).
        # ray_buffer.banks follows core.simd_width while it equals the lanes (the paper's one
        # bank per lane): set banks explicitly to decouple them.
        for section in dict.fromkeys(section for section, _ in MIRRORS):
            current = getattr(self, section)
            changes: dict[str, Any] = {}
            for (repeat_section, name), owner in MIRRORS.items():
                if repeat_section != section:
                    continue
                owner_section, owner_name = owner.split(".")
                value = getattr(getattr(self, owner_section), owner_name)
                if getattr(current, name) != value:
                    changes[name] = value
            follows = section == "ray_buffer" and current.banks == current.simd_width
            if follows and "simd_width" in changes:
                changes["banks"] = changes["simd_width"]
            if not changes:
                continue
            try:
                object.__setattr__(self, section, dataclasses.replace(current, **changes))
            except ConfigError as error:
                raise ConfigError(None, f"{section}.{error.field}", error.reason) from None
        super().__post_init__()

    def validate(self) -> None:
        ratio = DramClocks(self.core.clock_mhz, self.dram.tck_ns).core_to_dram
        if max(ratio.numerator, ratio.denominator) > MAX_CLOCK_RATIO_TERM:
            raise ConfigError(
                None, "core.clock_mhz", f"with dram.tck_ns = {self.dram.tck_ns} the DRAM cycles "
                f"per core cycle are {ratio}, a fraction with terms past {MAX_CLOCK_RATIO_TERM:,} "
                "(cycle conversions up to the 10^11-cycle guard must fit 64 bits): give the "
                "clock and tck_ns fewer decimals",
            )  # fmt: skip

    def clock(self) -> Clock:
        """The core clock (time unit of the simulation)."""
        return self.core.clock()


def _mirrored(dotted: str) -> str | None:
    """The owner of `dotted` if it is a repeat (`MIRRORS`), else None."""
    parts = dotted.split(".")
    return MIRRORS.get((parts[0], parts[1])) if len(parts) == 2 else None


def _reject_mirrors(data: Any, source: str | Path, prefix: str = "") -> None:
    if not isinstance(data, dict):
        return
    for key, value in data.items():
        dotted = f"{prefix}{key}"
        owner = _mirrored(dotted)
        if owner is not None:
            short = next((k for k, v in SHORT_NAMES.items() if v == owner), owner)
            raise ConfigError(source, dotted, f"is set by {owner} (--set {short}=...)")
        _reject_mirrors(value, source, f"{dotted}.")


#: Short sweep names (DESIGN.md, "Parameter names for --set and sweeps") -> dotted fields.
#: Re-point an entry when the parameter moves into its block's own section.
SHORT_NAMES: dict[str, str] = {
    "simd_width": "core.simd_width",
    "stream_size": "core.stream_size",
    "buffer_kb": "ray_buffer.buffer_kb",
    "banks": "ray_buffer.banks",
    "interconnect": "interconnect.interconnect",
    "interconnect_delay_cycles": "interconnect.interconnect_delay_cycles",
    "integer_units": "core.integer_units",
    "clock_mhz": "core.clock_mhz",
    "cores": "core.cores",
}


def _paper() -> ArchConfig:
    return ArchConfig()


def _paper_750mhz() -> ArchConfig:
    return apply_overrides(
        ArchConfig(), ["clock_mhz=750", "interconnect_delay_cycles=2"], SHORT_NAMES
    )


def _traditional() -> ArchConfig:
    return apply_overrides(ArchConfig(), ["integer_units=filter_engine"], SHORT_NAMES)


def _interconnect(variant: str) -> Callable[[], ArchConfig]:
    return lambda: apply_overrides(ArchConfig(), [f"interconnect={variant}"], SHORT_NAMES)


#: Named starting points: the paper's defaults and the variants its experiments sweep.
PRESETS: dict[str, Callable[[], ArchConfig]] = {
    "paper": _paper,  # Table 2 defaults: N = 12, 512 KB, 2-cycle access, neighbours, 500 MHz
    "paper_750mhz": _paper_750mhz,  # Table 8: 750 MHz with the interconnect delay doubled
    "traditional": _traditional,  # Table 7 baseline: integer units in the filter engine
    "full_interconnect": _interconnect("full"),  # Table 1: fully connected N x N
    "simple_interconnect": _interconnect("simple"),  # Table 1: 1:1 bank-to-lane
}


def preset(name: str) -> ArchConfig:
    """The preset of this name (`PRESETS`)."""
    try:
        return PRESETS[name]()
    except KeyError:
        raise ConfigError(
            "preset", name, f"unknown preset; choose one of {', '.join(PRESETS)}"
        ) from None


def load_config(
    path: str | Path | None = None,
    *,
    preset_name: str = "paper",
    overrides: Iterable[str] = (),
) -> ArchConfig:
    """A preset, overlaid by a TOML file, then by ``--set`` overrides (in that order).

    The TOML file may name its own starting point with a top-level ``preset = "..."`` key;
    every other key must be a known section/parameter (errors name the file and the key).
    """
    config = preset(preset_name)
    if path is not None:
        data: dict[str, Any] = dict(read_toml(path))
        if "preset" in data:
            name = data.pop("preset")
            if not isinstance(name, str) or name not in PRESETS:
                raise ConfigError(
                    path, "preset", f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}"
                )
            config = preset(name)
        _reject_mirrors(data, path)
        if isinstance(data.get("core"), dict):  # the lanes first: banks may follow them
            config = merge_mapping(config, {"core": data.pop("core")}, path)
        config = merge_mapping(config, data, path)
    overrides = list(overrides)
    for text in overrides:
        key = text.partition("=")[0].strip()
        owner = _mirrored(SHORT_NAMES.get(key, key))
        if owner is not None:
            short = next((k for k, v in SHORT_NAMES.items() if v == owner), owner)
            raise ConfigError("--set", key, f"is set by {owner} (--set {short}=...)")
    return apply_overrides(config, overrides, SHORT_NAMES)
