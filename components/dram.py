"""DRAM: channels of ranks of banks with open rows, an FR-FCFS controller, refresh and energy.

Defaults are DRAMsim3's ``DDR3_4Gb_x8_1600`` configuration (tCK 1.25 ns, 11-11-11, tRAS 28,
BL8, 8 banks, 8 KB rows, 2 ranks of eight x8 devices on a 64-bit channel, open page, address
mapping row-channel-rank-bank-bankgroup-column-offset). The timing engine lives in
`components.dram_engine` and works in DRAM cycles; this module holds its configuration, the
multi-channel front end (`DramEngine`), the fixed-latency comparison model, the statistics
and energy (`DramResult`), and the SimPy block (`Dram`) that the rest of the machine uses,
which converts between core cycles and DRAM cycles in one place (`DramClocks`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Generator
from dataclasses import asdict, dataclass
from fractions import Fraction
from typing import Any, Literal, cast

import numpy as np
from simpy.events import Event

from components.dram_engine import (
    MAX_BANKS,
    N_LAYOUT,
    X_COUNTS,
    X_CYCLE,
    AddressMapping,
    ChannelController,
    ChannelCounts,
    CompletionCallback,
    fixed_latency_add,
    fixed_latency_advance,
    fixed_latency_memory,
)
from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.clock import NEVER
from streamray_des.kernel.link import Message, message
from streamray_des.kernel.params import Config, ConfigError, param
from streamray_des.kernel.trace import Cause

_DS3 = "DRAMsim3 DDR3_4Gb_x8_1600.ini"


#: Deepest command queue, transaction queue or write buffer: 1024, 16x DRAMsim3's deepest
#: presets; the controller allocates its arrays per slot.
MAX_QUEUE = 1024
_QUEUE_WHY = "16x DRAMsim3's deepest presets; the controller allocates per slot"


def _power_of_two(value: int) -> str | None:
    return None if value >= 1 and not value & (value - 1) else "must be a power of two"


def _mapping_fields(value: str) -> str | None:
    tokens = sorted(value[i : i + 2] for i in range(0, len(value), 2))
    if len(value) != 12 or tokens != sorted(AddressMapping.FIELDS):
        return "must name each of ch, ra, bg, ba, ro, co once (two letters each)"
    return None


@dataclass(frozen=True)
class DramConfig(Config):
    """Every DRAM parameter, with its unit and the reason for its default.

    Timing parameters are in DRAM clock cycles (tCK), currents in mA, voltage in V.
    """

    mode: Literal["detailed", "fixed_latency"] = param(
        "detailed", "mode", "detailed = bank/row/refresh model; fixed_latency = comparison model"
    )
    tck_ns: float = param(1.25, "ns", f"DDR3-1600 (800 MHz command clock), {_DS3}", min=0.01)
    channels: int = param(1, "channels", f"one 64-bit channel, {_DS3}", check=_power_of_two)
    ranks: int = param(
        2,
        "ranks",
        "8192 MB channel of 4 Gb x8 parts = 2 ranks (DRAMsim3 derives it)",
        check=_power_of_two,
    )
    banks: int = param(
        8, "banks per rank", f"DDR3: 8 banks, no bank groups, {_DS3}", check=_power_of_two
    )
    rows: int = param(65536, "rows per bank", f"4 Gb x8 device, {_DS3}", check=_power_of_two)
    columns: int = param(
        1024,
        "columns per row",
        f"1024 x 8 bit x 8 devices = 8 KB rows, {_DS3}",
        check=_power_of_two,
    )
    device_width_bits: int = param(8, "bits", f"x8 devices, {_DS3}", choices=(4, 8, 16, 32))
    bus_width_bits: int = param(
        64, "bits", f"standard 64-bit channel, {_DS3}", min=8, max=1024, check=_power_of_two,
        max_why="an HBM channel's 1024 bits is the widest there is",
    )  # fmt: skip
    burst_length: int = param(
        8, "beats", f"DDR3 BL8: 64 B per access, {_DS3}", min=2, check=_power_of_two
    )
    AL: int = param(0, "tCK", f"no additive latency, {_DS3}", min=0)
    CL: int = param(11, "tCK", f"DDR3-1600K 11-11-11, {_DS3}", min=1)
    CWL: int = param(8, "tCK", f"CAS write latency at 1600 MT/s, {_DS3}", min=1)
    tRCD: int = param(11, "tCK", f"11-11-11, {_DS3}", min=1)  # noqa: N815
    tRP: int = param(11, "tCK", f"11-11-11, {_DS3}", min=1)  # noqa: N815
    tRAS: int = param(28, "tCK", f"35 ns, {_DS3}", min=1)  # noqa: N815
    tRFC: int = param(208, "tCK", f"260 ns for 4 Gb parts, {_DS3}", min=1)  # noqa: N815
    tREFI: int = param(  # noqa: N815
        7800,
        "tCK",
        "what DRAMsim3 runs: its ini spells the key REFI (= 6240, 7.8 us), which it does not "
        "read, so it falls back to its built-in tREFI of 7800",
        min=2,
    )
    tRRD: int = param(5, "tCK", f"tRRD_S = tRRD_L = 5 (no bank groups), {_DS3}", min=1)  # noqa: N815
    tWTR: int = param(6, "tCK", f"tWTR_S = tWTR_L = 6, {_DS3}", min=0)  # noqa: N815
    tFAW: int = param(24, "tCK", f"30 ns for 1 KB-page x8 parts, {_DS3}", min=0)  # noqa: N815
    tWR: int = param(12, "tCK", f"15 ns write recovery, {_DS3}", min=0)  # noqa: N815
    tRTP: int = param(6, "tCK", f"7.5 ns read to precharge, {_DS3}", min=0)  # noqa: N815
    tCCD: int = param(4, "tCK", f"tCCD_S = tCCD_L = 4, {_DS3}", min=1)  # noqa: N815
    tRTRS: int = param(1, "tCK", f"rank-to-rank data-bus turnaround, {_DS3}", min=0)  # noqa: N815
    refresh: bool = param(True, "switch", "DDR3 must refresh; off only to isolate other effects")
    VDD: float = param(1.35, "V", f"DDR3L supply, {_DS3}", min=0)
    IDD0: float = param(55.0, "mA", f"one-bank activate-precharge current, {_DS3}", min=0)
    IDD2N: float = param(32.0, "mA", f"precharge standby current, {_DS3}", min=0)
    IDD3N: float = param(38.0, "mA", f"active standby current, {_DS3}", min=0)
    IDD4R: float = param(157.0, "mA", f"burst read current, {_DS3}", min=0)
    IDD4W: float = param(125.0, "mA", f"burst write current, {_DS3}", min=0)
    IDD5AB: float = param(235.0, "mA", f"all-bank refresh current, {_DS3}", min=0)
    address_mapping: str = param(
        "rochrababgco",
        "field order",
        f"row-channel-rank-bank-bankgroup-column-offset, {_DS3}",
        check=_mapping_fields,
    )
    cmd_queue_size: int = param(
        8, "requests", f"per-bank command queue depth, {_DS3}", min=1, max=MAX_QUEUE,
        max_why=_QUEUE_WHY,
    )  # fmt: skip
    trans_queue_size: int = param(
        32, "requests", f"read queue and write buffer depth (a full write buffer drains), {_DS3}",
        min=1, max=MAX_QUEUE, max_why=_QUEUE_WHY,
    )  # fmt: skip
    write_drain_threshold: int = param(
        8, "requests", "the write buffer also drains when it holds more than this and every "
        "command queue is empty: DRAMsim3 controller.cc ScheduleTransaction's literal 8",
        min=0, max=MAX_QUEUE, max_why=_QUEUE_WHY,
    )  # fmt: skip
    fixed_latency_cycles: int = param(
        27,
        "tCK",
        "the detailed model's unloaded closed-bank read latency (1 + tRCD + CL + BL/2), so "
        "fixed_latency differs from it only by queueing, row and refresh effects",
        min=0,
    )

    def validate(self) -> None:
        if self.columns < self.burst_length:
            raise ConfigError(None, "columns", "must be at least burst_length")
        if self.bus_width_bits % self.device_width_bits or self.bus_width_bits % 8:
            raise ConfigError(
                None, "bus_width_bits", "must be a multiple of 8 and of device_width_bits"
            )
        if self.tRCD <= self.AL:
            raise ConfigError(None, "tRCD", "must exceed AL")
        if self.refresh and (self.tREFI // self.ranks) <= self.tRFC:
            raise ConfigError(None, "tREFI", "tREFI / ranks must exceed tRFC")
        if self.refresh and self.row_cycle_tck >= self.tREFI // self.ranks:
            raise ConfigError(
                None, "tREFI", f"tREFI / ranks ({self.tREFI // self.ranks}) must exceed the "
                f"longest open-to-refreshed sequence, tRCD + CL + CWL + BL/2 + tRAS + tRTP + "
                f"tWR + tRP + tRFC = {self.row_cycle_tck} tCK, or refreshes pile up",
            )  # fmt: skip
        if self.ranks * self.banks > MAX_BANKS:
            raise ConfigError(
                None,
                "banks",
                f"ranks x banks must be at most {MAX_BANKS} per channel (the controller keeps "
                f"per-bank bit masks in 64-bit words), got {self.ranks} x {self.banks}",
            )

    # ---------------------------------------------------------------- derived quantities
    @property
    def row_cycle_tck(self) -> int:
        """A bound on the cycles from opening a row to having refreshed its rank: every row
        timing in turn, then the precharge and the refresh (tCK)."""
        return (
            self.tRCD + self.CL + self.CWL + self.burst_cycles + self.tRAS + self.tRTP
            + self.tWR + self.tRP + self.tRFC
        )  # fmt: skip

    @property
    def burst_cycles(self) -> int:
        """Data-bus cycles of one burst: BL / 2 (double data rate)."""
        return self.burst_length // 2

    @property
    def request_bytes(self) -> int:
        """Bytes moved by one burst (one transaction): bus width x burst length."""
        return self.bus_width_bits // 8 * self.burst_length

    @property
    def devices_per_rank(self) -> int:
        return self.bus_width_bits // self.device_width_bits

    @property
    def row_bytes(self) -> int:
        """Bytes of one row across the rank (8 KB by default)."""
        return self.columns * self.device_width_bits // 8 * self.devices_per_rank

    @property
    def peak_bandwidth_gbps(self) -> float:
        """Peak data rate of all channels in GB/s (10^9 bytes per second)."""
        return self.channels * self.request_bytes / (self.burst_cycles * self.tck_ns)

    def mapping(self) -> AddressMapping:
        """The address mapping (DRAMsim3's: the column field loses log2(BL) bits to the burst)."""
        widths = {
            "ch": _log2(self.channels),
            "ra": _log2(self.ranks),
            "bg": 0,
            "ba": _log2(self.banks),
            "ro": _log2(self.rows),
            "co": _log2(self.columns) - _log2(self.burst_length),
        }
        return AddressMapping(self.address_mapping, widths, _log2(self.request_bytes))

    def energy_per_command_pj(self) -> dict[str, float]:
        """Energy of one command (pJ) and of one cycle of standby per rank (pJ per tCK).

        DRAMsim3's equations (``configuration.cc``), each V x mA x cycles x devices per rank,
        times tCK in ns to turn V x mA x ns into picojoules:
        act = VDD (IDD0 tRC - IDD3N tRAS - IDD2N tRP); read = VDD (IDD4R - IDD3N) BL/2;
        write = VDD (IDD4W - IDD3N) BL/2; refresh = VDD (IDD5AB - IDD3N) tRFC;
        standby = VDD IDD3N (some bank open) or VDD IDD2N (all banks precharged).
        """
        scale = self.devices_per_rank * self.tck_ns
        tRC = self.tRAS + self.tRP
        return {
            "activate": self.VDD
            * (self.IDD0 * tRC - (self.IDD3N * self.tRAS + self.IDD2N * self.tRP))
            * scale,
            "read": self.VDD * (self.IDD4R - self.IDD3N) * self.burst_cycles * scale,
            "write": self.VDD * (self.IDD4W - self.IDD3N) * self.burst_cycles * scale,
            "refresh": self.VDD * (self.IDD5AB - self.IDD3N) * self.tRFC * scale,
            "active_standby_per_cycle": self.VDD * self.IDD3N * scale,
            "precharge_standby_per_cycle": self.VDD * self.IDD2N * scale,
        }


def _log2(value: int) -> int:
    if value < 1 or value & (value - 1):
        raise ValueError(f"{value} is not a power of two")
    return value.bit_length() - 1


def dram_config(**values: Any) -> DramConfig:
    """A `DramConfig` with some parameters changed from the DDR3-1600 defaults (validated).

    (Equivalent to ``DramConfig(**values)``; it exists because mypy does not yet see `param`
    fields as having defaults.)
    """
    return cast(Any, DramConfig)(**values)


#: Named DRAM configurations for ``streamray dram --config NAME``.
DRAM_PRESETS: dict[str, DramConfig] = {
    "DDR3_4Gb_x8_1600": dram_config(),
    "fixed_latency": dram_config(mode="fixed_latency"),
    "DDR3_4Gb_x8_1600_no_refresh": dram_config(refresh=False),
    "DDR3_4Gb_x8_1600_jedec_refi": dram_config(tREFI=6240),
    "DDR3_4Gb_x8_1600_2ch": dram_config(channels=2),
}


def dram_preset(name: str) -> DramConfig:
    """The preset of this name (KeyError listing the known names otherwise)."""
    try:
        return DRAM_PRESETS[name]
    except KeyError:
        known = ", ".join(DRAM_PRESETS)
        raise KeyError(f"unknown DRAM configuration {name!r} (known: {known})") from None


# =================================================================================== results
@dataclass
class DramResult:
    """Statistics of one DRAM run, with DRAMsim3's definitions.

    cycles: DRAM cycles simulated (0 .. cycles-1). Row-hit rates are hits over column
    commands issued; bandwidth is completed requests x 64 B over the simulated time.
    """

    config: DramConfig
    cycles: int
    counts: ChannelCounts
    active_standby_cycles: int  # rank-cycles with some bank open
    precharge_standby_cycles: int  # rank-cycles with every bank precharged

    @property
    def reads(self) -> int:
        return self.counts.num_reads_done

    @property
    def writes(self) -> int:
        return self.counts.num_writes_done

    @property
    def average_read_latency_cycles(self) -> float:
        reads = self.counts.num_reads_done
        return self.counts.total_read_latency_cycles / reads if reads else 0.0

    @property
    def read_row_hit_rate(self) -> float:
        cmds = self.counts.num_read_cmds
        return self.counts.num_read_row_hits / cmds if cmds else 0.0

    @property
    def write_row_hit_rate(self) -> float:
        cmds = self.counts.num_write_cmds
        return self.counts.num_write_row_hits / cmds if cmds else 0.0

    @property
    def bandwidth_gbps(self) -> float:
        """Completed requests x request bytes / simulated time, in GB/s (bytes per ns)."""
        if self.cycles <= 0:
            return 0.0
        moved = (self.reads + self.writes) * self.config.request_bytes
        return moved / (self.cycles * self.config.tck_ns)

    def energy_breakdown_pj(self) -> dict[str, float]:
        """Energy by kind, in picojoules (commands x per-command energy, plus standby)."""
        e = self.config.energy_per_command_pj()
        c = self.counts
        return {
            "activate": c.num_act_cmds * e["activate"],
            "read": c.num_read_cmds * e["read"],
            "write": c.num_write_cmds * e["write"],
            "refresh": c.num_ref_cmds * e["refresh"],
            "active_standby": self.active_standby_cycles * e["active_standby_per_cycle"],
            "precharge_standby": self.precharge_standby_cycles * e["precharge_standby_per_cycle"],
        }

    @property
    def energy_pj(self) -> float:
        return sum(self.energy_breakdown_pj().values())

    @property
    def dramsim3_total_energy(self) -> float:
        """DRAMsim3's ``total_energy``: the same sum in V x mA x tCK (pJ only when tCK = 1 ns)."""
        return self.energy_pj / self.config.tck_ns

    def summary(self) -> dict[str, Any]:
        """The figures `streamray dram` prints and writes (stable JSON keys first)."""
        c = self.counts
        return {
            "average_read_latency_cycles": self.average_read_latency_cycles,
            "read_row_hit_rate": self.read_row_hit_rate,
            "write_row_hit_rate": self.write_row_hit_rate,
            "reads": self.reads,
            "writes": self.writes,
            "bandwidth_gbps": self.bandwidth_gbps,
            "energy_pj": self.energy_pj,
            "cycles": self.cycles,
            "mode": self.config.mode,
            "dramsim3_total_energy": self.dramsim3_total_energy,
            "energy_breakdown_pj": self.energy_breakdown_pj(),
            "commands": {
                "activate": c.num_act_cmds,
                "precharge": c.num_pre_cmds,
                "read": c.num_read_cmds,
                "write": c.num_write_cmds,
                "refresh": c.num_ref_cmds,
            },
            "read_row_hits": c.num_read_row_hits,
            "write_row_hits": c.num_write_row_hits,
            "write_buffer_read_hits": c.num_write_buf_hits,
        }


def _sum_counts(parts: list[ChannelCounts]) -> ChannelCounts:
    total = ChannelCounts()
    for part in parts:
        for name, value in asdict(part).items():
            setattr(total, name, getattr(total, name) + value)
    return total


# ================================================================================== engines
class DramEngine:
    """The detailed DRAM of all channels, in DRAM cycles, without SimPy.

    Protocol: `advance(cycle)` simulates every cycle before `cycle`; then `can_accept` and
    `add` place requests at `cycle` (at most what `can_accept` allows). `on_complete(token,
    done_cycle)` is called exactly once per request, as soon as its completion is known
    (never later than `done_cycle`, never earlier than the cycle it was added).
    """

    def __init__(self, config: DramConfig, on_complete: CompletionCallback) -> None:
        if config.mode != "detailed":
            raise ValueError("DramEngine is the detailed model; use make_engine for any mode")
        self.config = config
        self.mapping = config.mapping()
        self.channels = [
            ChannelController(config, self.mapping, on_complete) for _ in range(config.channels)
        ]
        self._single = self.channels[0] if config.channels == 1 else None

    @property
    def cycle(self) -> int:
        """The next DRAM cycle to simulate (every channel is at it)."""
        return self.channels[0].cycle

    def channel_of(self, address: int) -> ChannelController:
        if self._single is not None:
            return self._single
        return self.channels[self.mapping.decode(address)[0]]

    def advance(self, until: int) -> None:
        """Simulate every DRAM cycle before `until`."""
        if until < self.cycle:
            raise ValueError(f"DRAM time runs forward: cycle {until} < {self.cycle}")
        if self._single is not None:
            self._single.advance(until)
        else:
            for channel in self.channels:
                channel.advance(until)

    def can_accept(self, address: int, is_write: bool) -> bool:
        return self.channel_of(address).can_accept(is_write)

    def add(self, address: int, is_write: bool, token: Any) -> None:
        self.channel_of(address).add(address, is_write, token)

    def admit(self, backlog: deque[tuple[int, bool, Any]]) -> None:
        """Add requests (address, is_write, token) from the front of `backlog`, in order,
        while the controller accepts them; the accepted ones leave the deque."""
        channel_of = self.channel_of
        while backlog:
            address, is_write, token = backlog[0]
            channel = channel_of(address)
            if not channel.can_accept(is_write):
                return
            backlog.popleft()
            channel.add(address, is_write, token)

    def next_activity(self) -> int:
        """Earliest cycle at which a queued request may make progress (NEVER if none can)."""
        if self._single is not None:
            return self._single.next_activity_for_requests()
        return min(channel.next_activity_for_requests() for channel in self.channels)

    def memory(self) -> tuple[tuple[Any, ...], Any]:
        """The channels' memory blocks and their layouts (one row each), for compiled code
        that drives the controllers itself (`components.fast_dram`); valid until `reserve`."""
        channels = self.channels
        return tuple(c.mem for c in channels), np.stack([c.layout for c in channels])

    def reserve(self, slots: int) -> None:
        """At least `slots` free transaction slots in every channel (`memory` changes)."""
        for channel in self.channels:
            channel.reserve(slots)

    def result(self, end_cycle: int | None = None) -> DramResult:
        """Statistics of cycles 0 .. end_cycle - 1 (advancing to `end_cycle` if given)."""
        if end_cycle is not None and end_cycle > self.cycle:
            self.advance(end_cycle)
        active = idle = 0
        for channel in self.channels:
            a, i = channel.standby_cycles(self.cycle)
            active += a
            idle += i
        return DramResult(
            config=self.config,
            cycles=self.cycle,
            counts=_sum_counts([channel.counts for channel in self.channels]),
            active_standby_cycles=active,
            precharge_standby_cycles=idle,
        )


class FixedLatencyDram:
    """Every request completes a fixed number of DRAM cycles after it arrives (DRAMsim3's
    ideal memory): no banks, no queue limit, no bandwidth limit. Energy counts one burst per
    request and precharge standby for every rank-cycle (no activations or refresh).

    Its state is one array (`mem`) and its rule the compiled `fixed_latency_add` /
    `fixed_latency_advance` (`components.dram_engine`), which the fast DRAM calls too."""

    def __init__(self, config: DramConfig, on_complete: CompletionCallback) -> None:
        self.config = config
        self.on_complete = on_complete
        self.mem = fixed_latency_memory(config.fixed_latency_cycles)

    @property
    def cycle(self) -> int:
        return int(self.mem[X_CYCLE])

    @property
    def counts(self) -> ChannelCounts:
        return ChannelCounts(*self.mem[X_COUNTS:].tolist())

    def advance(self, until: int) -> None:
        if until < self.cycle:
            raise ValueError(f"DRAM time runs forward: cycle {until} < {self.cycle}")
        fixed_latency_advance(self.mem, until)

    def can_accept(self, address: int, is_write: bool) -> bool:
        return True

    def add(self, address: int, is_write: bool, token: Any) -> None:
        self.on_complete(token, int(fixed_latency_add(self.mem, is_write)))

    def admit(self, backlog: deque[tuple[int, bool, Any]]) -> None:
        """Add every request (address, is_write, token) of `backlog` (never full)."""
        while backlog:
            self.add(*backlog.popleft())

    def next_activity(self) -> int:
        return NEVER

    def memory(self) -> tuple[tuple[Any, ...], Any]:
        """`DramEngine.memory`: the one array (it has no layout)."""
        return (self.mem,), np.zeros((1, N_LAYOUT), np.int64)

    def reserve(self, slots: int) -> None:
        """`DramEngine.reserve`: there is always room."""

    def result(self, end_cycle: int | None = None) -> DramResult:
        if end_cycle is not None and end_cycle > self.cycle:
            self.advance(end_cycle)
        rank_cycles = self.cycle * self.config.ranks * self.config.channels
        return DramResult(self.config, self.cycle, self.counts, 0, rank_cycles)


AnyDramEngine = DramEngine | FixedLatencyDram


def make_engine(config: DramConfig, on_complete: CompletionCallback) -> AnyDramEngine:
    """The engine for `config.mode`."""
    if config.mode == "fixed_latency":
        return FixedLatencyDram(config, on_complete)
    return DramEngine(config, on_complete)


# ========================================================================== clock crossing
class DramClocks:
    """The one place where DRAM cycles and core cycles meet (exact integer arithmetic).

    A request made at core cycle t reaches the controller at the first DRAM clock edge at
    or after t; a completion at DRAM cycle d is seen by the core at the first core edge at
    or after d.
    """

    def __init__(self, core_mhz: float, tck_ns: float) -> None:
        # core cycle length / DRAM cycle length = (1000 / core_mhz) / tck_ns
        ratio = Fraction(1000) / (Fraction(str(core_mhz)) * Fraction(str(tck_ns)))
        self.core_to_dram = ratio  # DRAM cycles per core cycle
        self._num = ratio.numerator
        self._den = ratio.denominator

    def dram_cycle_at(self, core_cycle: int) -> int:
        """First DRAM cycle at or after core cycle `core_cycle` (ceil)."""
        return -((-core_cycle * self._num) // self._den)

    def core_cycle_at(self, dram_cycle: int) -> int:
        """First core cycle at or after DRAM cycle `dram_cycle` (ceil)."""
        return -((-dram_cycle * self._den) // self._num)

    def core_cycle_after(self, dram_cycle: int) -> int:
        """First core cycle whose DRAM edge comes after `dram_cycle` (so that cycle is past)."""
        return (dram_cycle * self._den) // self._num + 1

    def drive_cycle(self, engine: Any, now: int) -> int:
        """The core cycle after `now` at which to drive `engine` to its next activity (NEVER:
        nothing to do)."""
        wake = engine.next_activity()
        if wake >= NEVER:
            return NEVER
        return max(self.core_cycle_after(wake), now + 1)


def bursts_covering(address: int, length_bytes: int, burst_bytes: int) -> int:
    """How many `burst_bytes` bursts the bytes [address, address + length_bytes) touch."""
    return -(-(address % burst_bytes + length_bytes) // burst_bytes)


# =============================================================================== the block
@message
class DramRequest(Message):
    """A memory access: byte address, read or write, length in bytes, tag and source.

    The DRAM splits it into the 64-byte bursts it covers and answers once, with one
    `DramResponse`, when the last burst is done. `tag` must be unique among the requests
    outstanding at the DRAM.
    """

    address: int
    is_write: bool
    length_bytes: int = 64
    tag: Any = None
    source: str = ""

    @property
    def size_bytes(self) -> int:  # type: ignore[override]
        """Link occupancy: an 8-byte command, plus the data of a write."""
        return 8 + self.length_bytes if self.is_write else 8

    def __str__(self) -> str:
        kind = "wr" if self.is_write else "rd"
        return f"{kind}(0x{self.address:x},{self.length_bytes}B,{self.tag})"


@message
class DramResponse(Message):
    """The answer to one `DramRequest`: its tag, and the core cycle the data is done."""

    tag: Any
    address: int
    is_write: bool
    done_cycle: int
    latency_cycles: int  # core cycles from the request reaching the DRAM to `done_cycle`

    length_bytes: int = 64

    @property
    def size_bytes(self) -> int:  # type: ignore[override]
        """Link occupancy: an 8-byte header, plus the data of a read."""
        return 8 if self.is_write else 8 + self.length_bytes

    def __str__(self) -> str:
        kind = "wr" if self.is_write else "rd"
        return f"{kind}-done({self.tag}@{self.done_cycle})"


class _Pending:
    """A request in flight: bursts left, latest burst completion (DRAM cycle), its event."""

    __slots__ = ("arrived", "bursts_left", "done_dram", "event", "request", "via_port")

    def __init__(
        self, request: DramRequest, event: Event, arrived: int, bursts: int, via_port: bool
    ) -> None:
        self.request = request
        self.event = event
        self.arrived = arrived
        self.bursts_left = bursts
        self.done_dram = 0
        self.via_port = via_port


#: The DRAM's counts: {name: (unit, description)}, for the detailed block and the fast path's
#: rows (`streamray_des.machine.counter_docs`).
COUNT_DOCS: dict[str, tuple[str, str]] = {
    "reads": ("requests", "read requests answered"),
    "writes": ("requests", "write requests answered"),
    "bursts": ("bursts", "64-byte bursts the requests covered"),
    "read_latency_cycles": ("cycles", "sum over reads of core cycles from arrival to done"),
    "activates": ("commands", "ACT commands"),
    "precharges": ("commands", "PRE commands"),
    "refreshes": ("commands", "REF commands"),
    "read_row_hits": ("commands", "READs to an already-used open row"),
    "write_row_hits": ("commands", "WRITEs to an already-used open row"),
    "energy_pj": ("pJ", "DRAM energy (IDD model, DRAMsim3)"),
}


class Dram(Block):
    """The DRAM as a block: requests in, exactly one response per request out.

    Two ways in:
    - ports: `requests` (`DramRequest`) and `responses` (`DramResponse`). A request is taken
      from the in-port only when the controller can accept its bursts, so a full DRAM queue
      back-pressures the link feeding it; each response is sent on the out-port at its
      completion cycle.
    - direct: ``event = dram.submit(address, is_write, length_bytes, tag)``; the event fires
      at the completion cycle with the `DramResponse` as its value (``resp = yield event``).
      Bursts the controller cannot take yet wait, in order, in the block's admission queue
      (`admission_wait_cycles` counts the cycles they wait).

    The controller is clocked by callbacks scheduled only at cycles where something can
    change, so an idle DRAM costs no events; DRAM cycles convert to core cycles only in
    `DramClocks` (rounded up to the next core edge).
    """

    def __init__(
        self,
        parent: Block | Simulation,
        name: str = "dram",
        config: DramConfig | None = None,
        *,
        tracing: bool | None = None,
    ) -> None:
        super().__init__(parent, name, tracing=tracing)
        self.config = config if config is not None else dram_config()
        self.clocks = DramClocks(self.sim.clock.freq_mhz, self.config.tck_ns)
        self.engine: AnyDramEngine = make_engine(self.config, self._burst_done)
        self.burst_bytes = self.config.request_bytes
        self._backlog: deque[tuple[int, bool, _Pending]] = deque()
        self._backlog_since = 0
        self._drive_at = NEVER
        self._room: Event | None = None
        self._outbox: deque[DramResponse] = deque()
        self._outbox_ready: Event | None = None
        self.requests = self.in_port("requests", DramRequest)
        self.responses = self.out_port("responses", DramResponse)
        stats = self.stats
        self.reads = stats.counter("reads", *COUNT_DOCS["reads"])
        self.writes = stats.counter("writes", *COUNT_DOCS["writes"])
        self.bursts = stats.counter("bursts", *COUNT_DOCS["bursts"])
        self.read_latency = stats.counter("read_latency_cycles", *COUNT_DOCS["read_latency_cycles"])
        self.admission_wait = stats.counter(
            "admission_wait_cycles",
            "cycles",
            "cycles with bursts waiting for room in a full DRAM queue",
        )
        self.outstanding = stats.level(
            "outstanding", "requests", "requests accepted and not yet answered"
        )
        self._probe("activates", lambda r: r.counts.num_act_cmds)
        self._probe("precharges", lambda r: r.counts.num_pre_cmds)
        self._probe("refreshes", lambda r: r.counts.num_ref_cmds)
        self._probe("read_row_hits", lambda r: r.counts.num_read_row_hits)
        self._probe("write_row_hits", lambda r: r.counts.num_write_row_hits)
        self._probe("energy_pj", lambda r: r.energy_pj)
        self.answers = self.tracker("requests")
        self.timeline.enter(Cause.IDLE)  # busy = some request outstanding
        self.process(self._serve_port(), "serve_port")
        self.process(self._send_responses(), "send_responses")

    def _probe(self, name: str, pick: Callable[[DramResult], float]) -> None:
        self.stats.probe(name, *COUNT_DOCS[name], lambda: float(pick(self.result())))

    # ------------------------------------------------------------------ direct interface
    def submit(
        self, address: int, is_write: bool, length_bytes: int = 64, tag: Any = None
    ) -> Event:
        """Start an access now; the returned event fires with its `DramResponse` when done."""
        return self.submit_request(DramRequest(address, is_write, length_bytes, tag))

    def submit_request(self, request: DramRequest, *, via_port: bool = False) -> Event:
        """`submit` for a ready-made `DramRequest` (`via_port`: also answer on `responses`)."""
        if request.length_bytes < 1 or request.address < 0:
            raise ValueError(f"{self.full_name}: bad request {request}")
        now = int(self.env.now)
        event = Event(self.env)
        size = self.burst_bytes
        first = request.address - request.address % size
        bursts = bursts_covering(request.address, request.length_bytes, size)
        pending = _Pending(request, event, now, bursts, via_port)
        self.answers.register(request, request.tag if request.tag is not None else id(event))
        if not self.outstanding.value:
            self.timeline.enter(Cause.BUSY)
        self.outstanding.add(1)
        self._catch_up(now)
        if not self._backlog:
            self._backlog_since = now
        backlog = self._backlog
        for index in range(bursts):
            backlog.append((first + index * size, request.is_write, pending))
        self._admit(now)
        self._plan(now)
        return event

    def can_accept(self, address: int, is_write: bool) -> bool:
        """Whether a one-burst access made now would enter the controller at once."""
        self._catch_up(int(self.env.now))
        return not self._backlog and self.engine.can_accept(address, is_write)

    def result(self) -> DramResult:
        """The DRAM statistics so far (DRAM cycles up to the current core cycle)."""
        target = self.clocks.dram_cycle_at(int(self.env.now))
        return self.engine.result(target if target > self.engine.cycle else None)

    # ------------------------------------------------------------------ clocking
    def _catch_up(self, now: int) -> None:
        target = self.clocks.dram_cycle_at(now)
        if target > self.engine.cycle:
            self.engine.advance(target)
        if self._backlog:
            self._admit(now)

    def _admit(self, now: int) -> None:
        self.engine.admit(self._backlog)
        if self._backlog:
            return
        self.admission_wait.value += now - self._backlog_since
        if self._room is not None:
            room, self._room = self._room, None
            room.succeed()

    def _plan(self, now: int) -> None:
        at = self.clocks.drive_cycle(self.engine, now)
        if at < self._drive_at:
            self._drive_at = at
            self.env.timeout(at - now).callbacks.append(self._drive)

    def _drive(self, _event: Event) -> None:
        now = int(self.env.now)
        if now != self._drive_at:
            return  # superseded by an earlier wake-up
        self._drive_at = NEVER
        self._catch_up(now)
        self._plan(now)

    def _burst_done(self, pending: _Pending, done_dram: int) -> None:
        if done_dram > pending.done_dram:
            pending.done_dram = done_dram
        pending.bursts_left -= 1
        if pending.bursts_left:
            return
        now = int(self.env.now)
        done = self.clocks.core_cycle_at(pending.done_dram)
        if done < now:
            done = now
        request = pending.request
        latency = done - pending.arrived
        self.bursts.value += bursts_covering(
            request.address, request.length_bytes, self.burst_bytes
        )
        if request.is_write:
            self.writes.value += 1
        else:
            self.reads.value += 1
            self.read_latency.value += latency
        response = DramResponse(
            request.tag, request.address, request.is_write, done, latency, request.length_bytes
        )
        event = pending.event
        event._ok = True
        event._value = response
        # Bookkeeping runs before the requester resumes, so it may reuse the tag at once.
        event.callbacks.insert(0, self._answer_on_port if pending.via_port else self._answered)
        self.env.schedule(event, delay=done - now)

    def _answered(self, event: Event) -> None:
        response: DramResponse = event._value
        self.answers.answer(response.tag if response.tag is not None else id(event))
        self.outstanding.add(-1)
        if not self.outstanding.value:
            self.timeline.enter(Cause.IDLE)

    def _answer_on_port(self, event: Event) -> None:
        self._answered(event)
        self._outbox.append(event._value)
        if self._outbox_ready is not None:
            ready, self._outbox_ready = self._outbox_ready, None
            ready.succeed()

    # ------------------------------------------------------------------ port processes

    def _serve_port(self) -> Generator[Event, Any, None]:
        if not self.requests.connected:
            return
        while True:
            request = yield self.requests.recv()
            self.submit_request(request, via_port=True)
            while self._backlog:
                self._room = Event(self.env)
                yield self._room

    def _send_responses(self) -> Generator[Event, Any, None]:
        if not self.requests.connected:
            return
        outbox = self._outbox
        while True:
            while not outbox:
                self._outbox_ready = Event(self.env)
                yield self._outbox_ready
            yield self.responses.send(outbox.popleft())


__all__ = [
    "COUNT_DOCS",
    "DRAM_PRESETS",
    "Dram",
    "DramClocks",
    "DramConfig",
    "DramEngine",
    "DramRequest",
    "DramResponse",
    "DramResult",
    "FixedLatencyDram",
    "bursts_covering",
    "dram_preset",
    "make_engine",
]
