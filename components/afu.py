"""The address fetch unit (AFU): N AGU lanes that turn stream positions into bank accesses.

Each AGU lane has an integer affine unit (``base + index * stride``: one address per cycle) and
a small register file (base, stride, pointer of each active stream), and feeds its own bank(s):
the AGU of an element is the home lane of the bank its ray slot lives in
(`components.ray_buffer`). Modes: ``sequential`` (slots base, base+1, ...), ``strided`` (base,
base+stride, ...), ``gather`` (explicit slots: reads by ray id) and ``scatter`` (explicit
slots: writes). An `AfuRequest` is one SIMD group (element k -> lane k mod N); a ``fill``
request moves ray records from DRAM into the idle buffer (stream assembly).

Timing rules: an AGU computes one address per cycle (``agu_cycles_per_address``), in
(step, group, lane) order, fills last; the bank request leaves when the address is ready.
Elements of one group in N different AGUs all get their addresses in the same cycle: N
addresses per cycle.

Placement (``integer_units``):
- ``ray_engine`` (StreamRay): the AGUs compute every address (gathers, scatters, sequential).
- ``filter_engine`` (Table 7's baseline): per-element (gather/scatter) addresses are computed
  on the filter engine's units (the compute side schedules them: issue slots and register-file
  ports) and reach the AFU over the interconnect: a gather is announced by an `AfuRequest`
  (which rays, which buffer) but each access starts only when its `AddressToAfu` arrives from
  the lane (one interconnect transfer into the lane's mux), after which the lane's AGU forwards
  it (one cycle, no arithmetic); an `AddressToAfu` with ``access < accesses`` of an announced
  group's element starts that access (``data_bytes``). Other addresses (scatters, further field
  blocks) also cost their mux slot and one AGU cycle, and start nothing (a `LaneResult` is
  written when it arrives), so both placements move the same data. Sequential and strided
  streams still use the AGU's pointer increment in both placements (as
  `components.kernel_schedule` assumes).

Record blocks (`components.ray_buffer.bank_of_block`, ``record_layout``): under
``across_banks`` a read or write of k bank widths is k bank requests, block j to bank
``(slot + j) mod B``, each addressed by that bank's AGU (ray engine) or forwarded by the lane's
(filter engine: the element's address starts all k); a fill stays one request of the whole
record (the buffer writes its blocks). Under ``one_bank`` (default) every access is one
request.

Stream assembly (`components.ray_buffer.via_lane`, `copy_reach`): the AFU sends an element
through its lane's own bank (`BankRequest.via_bank`, an explicit bank-to-bank copy) when the
interconnect cannot carry it in the hops it allows: under ``simple`` every element whose bank is
not its lane's own; under ``neighbours`` with ``stream_assembly = "aligned"`` every element
whose bank is two or more lanes away (its operand then reaches the lane from its own bank, a
result leaves through it; the default, Section 3's stream assembly). ``in_place`` copies
nothing on ``neighbours`` (an operand then takes as many hops as its bank is lanes away).
Energy activity: ``address_computations`` (affine-unit operations), ``addresses_received``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numba import njit

from components.messages import AddressToAfu, LaneResult
from components.ray_buffer import (
    BankRequest,
    bank_of_block,
    block_bytes,
    copy_reach,
    home_lane_of_bank,
    lane_of_element,
    layout_code,
    record_blocks,
    via_lane,
)
from streamray_des.kernel.arbitration import ArbitratedBlock
from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.compiled import python_of
from streamray_des.kernel.fast_engine import count_probe
from streamray_des.kernel.link import Message, message
from streamray_des.kernel.model_errors import ModelError
from streamray_des.kernel.params import Config, ConfigError, param
from streamray_des.kernel.trace import Cause

MODES = ("sequential", "strided", "gather", "scatter")
#: The AFU's wake-up item: take the results that have reached it (`GroupPricer.take_results`).
TAKE_RESULTS = "take_results"
#: The step id of a fill's requests (a fill belongs to no filter step).
FILL_STEP = -1
#: Arbitration step of fill requests: after every filter step's own requests in a cycle.
FILL_ORDER = 1 << 60
#: The stream-assembly rule (`components.ray_buffer.via_lane`) in its Python form.
_via_lane = python_of(via_lane)
#: The record-layout rule (`components.ray_buffer.bank_of_block`) and its block counts.
_bank_of_block = python_of(bank_of_block)
_record_blocks = python_of(record_blocks)
_block_bytes = python_of(block_bytes)


class StepGathers:
    """Fast path: one filter step's gathers for the AFU (one `AfuRequest` per SIMD group in
    the message path): the step's slots in stream order, the buffer, bytes per element."""

    __slots__ = ("buffer", "data_bytes", "groups", "slots", "step")

    def __init__(self, step: int, slots: Any, buffer: int, data_bytes: int, lanes: int) -> None:
        self.step = step
        self.slots = slots
        self.buffer = buffer
        self.data_bytes = data_bytes
        self.groups = -(-len(slots) // lanes)

    def __repr__(self) -> str:
        return f"StepGathers(step={self.step}, groups={self.groups}, buffer={self.buffer})"


@message
class AfuRequest(Message):
    """One SIMD group for the AFU: which slots of which buffer, how, and how many bytes.

    ``sequential``/``strided``: slots ``base + k * stride`` for k < count (stride 1 for
    sequential); ``gather``/``scatter``: ``slots`` as given. Element k goes to lane k mod N.
    ``accesses`` field blocks are moved per element (one address each). Fills and scatters are
    acknowledged with one `GroupAck(tag)` from the ray buffer.
    """

    tag: int
    step: int
    group: int
    buffer: int
    mode: str = "gather"
    slots: tuple[int, ...] = ()
    base: int = 0
    stride: int = 1
    count: int = 0
    fill: bool = False
    data_bytes: int = 32
    accesses: int = 1

    def elements(self) -> list[int]:
        """The slot of each element, in lane order."""
        if self.mode == "sequential":
            return [self.base + k for k in range(self.count)]
        if self.mode == "strided":
            return [self.base + k * self.stride for k in range(self.count)]
        return list(self.slots)

    def __str__(self) -> str:
        return f"afu({self.mode},b{self.buffer},s{self.step}g{self.group},{self.tag})"


@message
class ActiveBuffer(Message):
    """Stream control's swap: lane results and addresses now refer to buffer `buffer`."""

    buffer: int


@dataclass(frozen=True)
class AfuConfig(Config):
    """The AFU's lanes (field names follow CoreConfig)."""

    simd_width: int = param(12, "lanes", "CoreConfig.simd_width: one AGU per lane", min=1)
    banks: int = param(12, "banks per buffer", "Section 3: each AGU feeds one bank", min=1)
    integer_units: Literal["ray_engine", "filter_engine"] = param(
        "ray_engine", "placement", "Section 3: address arithmetic in the AGUs (Table 7: FE)"
    )
    interconnect: Literal["neighbours", "full", "simple"] = param(
        "neighbours", "variant", "Table 1: the paper's choice; simple needs bank copies"
    )
    agu_cycles_per_address: int = param(
        1, "cycles", "Section 3: an integer affine unit, one address per cycle", min=1
    )
    stream_assembly: Literal["in_place", "aligned"] = param(
        "aligned",
        "policy",
        "Section 3: the AFU supports 'stream assembly', its AGUs 'fetch data to one bank' and "
        "neighbours transmit 'in a single cycle', so aligned: no operand travels beyond a "
        "neighbour's bank; in_place (for comparison): read where the ray lives, multi-hop on "
        "neighbours (components/README.md)",
    )
    record_layout: Literal["one_bank", "across_banks"] = param(
        "one_bank", "layout", "RayBufferConfig.record_layout: which banks a record's blocks use"
    )
    bank_width_bytes: int = param(
        32, "bytes per access", "RayBufferConfig.bank_width_bytes: one record block", min=4
    )
    register_file_words: int = param(
        16,
        "32-bit words per AGU",
        "paper: 'small register file'; base, stride and pointer of a few live streams",
        min=3,
    )

    def validate(self) -> None:
        if self.banks < self.simd_width:
            raise ConfigError(None, "banks", "must be >= simd_width (each AGU feeds a bank)")


@njit(cache=True, inline="always")
def reserve_agu(agu_free: Any, agu: int, ready: int, cycles: int) -> int:
    """The AGU rule, for both fidelities: AGU `agu` (busy until ``agu_free[agu]``) takes an
    address ready at `ready` when it is free and holds it `cycles` cycles; returns the cycle
    the address is ready (its end). The fast path's compiled pricing inlines it."""
    start = max(ready, agu_free[agu])
    agu_free[agu] = start + cycles
    return start + cycles


_reserve_agu = python_of(reserve_agu)


class AguSchedule:
    """Busy-until state of every AGU lane, on an array the fast path's compiled pricing shares
    (`reserve_agu`, the rule of both fidelities)."""

    __slots__ = ("cycles", "free_at")

    def __init__(self, config: AfuConfig) -> None:
        self.cycles = config.agu_cycles_per_address
        self.free_at = np.zeros(config.simd_width, dtype=np.int64)

    def reserve(self, lane: int, ready: int) -> tuple[int, int]:
        """Book one address on AGU `lane`, ready at `ready`: (start, end) cycles."""
        end = int(_reserve_agu(self.free_at, lane, ready, self.cycles))
        return end - self.cycles, end


@dataclass
class _Gather:
    """A filter-engine gather announced by stream control, served as the lanes' addresses come."""

    request: AfuRequest
    slots: list[int]


class AfuLogic:
    """What the AFU does with each request (shared by the block and the fast path).

    Hooks: ``emit(port, cycle, message)`` (port ``to_buffer``), ``now_cycle()`` and
    ``on_address(lane, start, end, computed)`` for statistics.
    """

    def _init_logic(self, config: AfuConfig) -> None:
        self.config = config
        self.agus = AguSchedule(config)
        #: hops a transfer may take before it goes through the lane's own bank (`via_lane`)
        self._reach = copy_reach(config.interconnect, config.stream_assembly)
        self._homes = [home_lane_of_bank(bank, config.simd_width) for bank in range(config.banks)]
        self._layout = layout_code(config.record_layout)
        self.active_buffer = 0
        self._tag = 0
        self._gathers: dict[tuple[int, int], _Gather] = {}
        self.counts = dict.fromkeys(
            ("address_computations", "addresses_received", "bank_requests", "groups"), 0
        )

    def emit(self, port: str, cycle: int, msg: Any) -> None:
        raise NotImplementedError

    def now_cycle(self) -> int:
        raise NotImplementedError

    def on_address(self, lane: int, start: int, end: int, computed: bool) -> None:
        """AGU `lane` spent [start, end) on one address (block: timeline and counters)."""

    def key_of(self, msg: Any) -> Any:
        if isinstance(msg, ActiveBuffer):
            return (-1, -1, -1, -1, 0)
        if isinstance(msg, AfuRequest):  # fills (background stream assembly) go last
            return (FILL_ORDER if msg.fill else msg.step, msg.group, -1, 0, msg.tag)
        if isinstance(msg, AddressToAfu):
            return (msg.step, msg.group, msg.lane, 1, msg.access)
        if isinstance(msg, LaneResult):
            return (msg.step, msg.group, msg.lane, 2, msg.ray_id)
        raise ModelError(f"AFU: unexpected message {msg}")

    def handle(self, batch: list[tuple[Any, Any]]) -> None:
        now = self.now_cycle()
        for _key, msg in batch:
            if isinstance(msg, ActiveBuffer):
                self.active_buffer = msg.buffer
            elif isinstance(msg, AfuRequest):
                self._request(msg, now)
            elif isinstance(msg, AddressToAfu):
                self._address(msg, now)
            else:
                self._result(msg, now)

    def _issue(
        self,
        agu: int,
        ready: int,
        computed: bool,
        step: int,
        group: int,
        lane: int,
        buffer: int,
        slot: int,
        kind: str,
        data_bytes: int,
        group_tag: int = -1,
        group_size: int = 1,
        block: int = 0,
        blocks: int = 1,
    ) -> None:
        start, end = self.agus.reserve(agu, ready)
        counts = self.counts
        counts["address_computations" if computed else "addresses_received"] += 1
        counts["bank_requests"] += 1
        self.on_address(agu, start, end, computed)
        # through the lane's own bank (bank index = lane, home lane = lane) when too far
        via = -1 if kind == "fill" else _via_lane(self._home_of(slot, block), lane, self._reach)
        self._tag += 1
        size = data_bytes + 8 if kind == "write" else 8
        request = BankRequest(
            self._tag,
            step,
            group,
            lane,
            buffer,
            slot,
            kind,
            data_bytes,
            via,
            group_tag,
            group_size,
            size,
            block,
            blocks,
        )
        self.emit("to_buffer", end, request)

    def _home_of(self, slot: int, block: int = 0) -> int:
        """The home lane (= AGU) of the bank holding block `block` of ray slot `slot`'s
        record (`bank_of_block`)."""
        return self._homes[_bank_of_block(slot, block, self.config.banks, self._layout)]

    def _blocks(self, data_bytes: int) -> int:
        """Block accesses an element's read or write of `data_bytes` makes (`record_blocks`)."""
        return int(_record_blocks(data_bytes, self.config.bank_width_bytes, self._layout))

    def _block_bytes(self, data_bytes: int, block: int) -> int:
        """Bytes block `block` of such an access moves (`block_bytes`)."""
        return int(_block_bytes(data_bytes, self.config.bank_width_bytes, self._layout, block))

    def _request(self, request: AfuRequest, now: int) -> None:
        config = self.config
        if request.mode not in MODES:
            raise ModelError(f"AFU: unknown mode {request.mode!r} in {request}")
        slots = request.elements()
        self.counts["groups"] += 1
        kind = "fill" if request.fill else ("write" if request.mode == "scatter" else "read")
        indexed = request.mode in ("gather", "scatter")
        if config.integer_units == "filter_engine" and indexed and not request.fill:
            if kind == "write":
                raise ModelError(
                    "AFU (filter_engine): scatters arrive as LaneResults carrying their address"
                )
            self._gathers[(request.step, request.group)] = _Gather(request, slots)
            stale = [key for key in self._gathers if key[0] < request.step - 1]
            for key in stale:  # steps before the previous one can send no more addresses
                del self._gathers[key]
            return
        # a fill is one access of the whole record (the buffer writes its blocks); a read or
        # write, one per record block its bytes span (`record_blocks`), each on its bank's AGU
        blocks = 1 if request.fill else self._blocks(request.data_bytes)
        size = len(slots) * request.accesses * blocks
        group_tag = request.tag if kind != "read" else -1
        for k, slot in enumerate(slots):
            lane = lane_of_element(k, config.simd_width)
            for _access in range(request.accesses):
                for block in range(blocks):
                    self._issue(
                        self._home_of(slot, block),
                        now,
                        True,
                        request.step,
                        request.group,
                        lane,
                        request.buffer,
                        slot,
                        kind,
                        request.data_bytes
                        if blocks == 1
                        else self._block_bytes(request.data_bytes, block),
                        group_tag,
                        size,
                        block,
                        blocks,
                    )

    def _address(self, address: AddressToAfu, now: int) -> None:
        if self.config.integer_units != "filter_engine":
            raise ModelError(f"AFU (ray_engine): lanes send no addresses, got {address}")
        gather = self._gathers.get((address.step, address.group))
        if (
            gather is None
            or address.lane >= len(gather.slots)
            or address.access >= gather.request.accesses
        ):
            # Not one of an announced gather's accesses (a scatter's address, or a field block
            # beyond the request's `accesses`): the lane's AGU takes it into its register file
            # (one cycle) and no bank access starts, so both placements move the same data.
            _start, end = self.agus.reserve(address.lane, now)
            self.counts["addresses_received"] += 1
            self.on_address(address.lane, end - self.agus.cycles, end, False)
            return
        request = gather.request
        blocks = self._blocks(request.data_bytes)
        for block in range(blocks):  # the lane's AGU forwards one request per record block
            self._issue(
                address.lane,
                now,
                False,
                address.step,
                address.group,
                address.lane,
                request.buffer,
                gather.slots[address.lane],
                "read",
                request.data_bytes if blocks == 1 else self._block_bytes(request.data_bytes, block),
                block=block,
                blocks=blocks,
            )

    def _result(self, result: LaneResult, now: int) -> None:
        blocks = self._blocks(result.size_bytes)
        for block in range(blocks):  # one write per record block (`record_blocks`)
            home = self._home_of(result.ray_id, block)
            # a result copied through the lane's own bank is addressed by the lane's own AGU
            agu = result.lane if _via_lane(home, result.lane, self._reach) >= 0 else home
            self._issue(
                agu,
                now,
                self.config.integer_units == "ray_engine",
                result.step,
                result.group,
                result.lane,
                self.active_buffer,
                result.ray_id,
                "write",
                result.size_bytes if blocks == 1 else self._block_bytes(result.size_bytes, block),
                block=block,
                blocks=blocks,
            )


class AguLane(Block):
    """One AGU lane: its affine unit's busy timeline and address counts."""

    def __init__(self, parent: Block, name: str) -> None:
        super().__init__(parent, name)
        # (own names: the AFU's total `address_computations` is the energy count)
        self.computed = self.stats.counter(
            "affine_ops", "addresses", "addresses this lane's affine unit computed"
        )
        self.received = self.stats.counter(
            "forwarded", "addresses", "filter-engine addresses this lane forwarded"
        )


#: The block's activity counts: name -> (unit, description) (both modes; the fast
#: path's counters take theirs from here too).
COUNT_DOCS: dict[str, tuple[str, str]] = {
    "address_computations": ("addresses", "affine-unit computations (energy activity)"),
    "addresses_received": ("addresses", "addresses received from the filter engine"),
    "bank_requests": ("requests", "bank requests issued"),
    "groups": ("groups", "AFU requests (SIMD groups) accepted"),
}


class AddressFetchUnit(AfuLogic, ArbitratedBlock):
    """The AFU as a block: `requests` (AfuRequest, ActiveBuffer from stream control),
    `from_interconnect` (AddressToAfu, LaneResult) in; `to_buffer` (BankRequest) out."""

    def __init__(self, parent: Block | Simulation, name: str, config: AfuConfig) -> None:
        super().__init__(parent, name)
        self._init_logic(config)
        self.requests = self.in_port("requests")
        self.from_interconnect = self.in_port("from_interconnect")
        self.to_buffer = self.out_port("to_buffer", BankRequest)
        for key, (unit, text) in COUNT_DOCS.items():
            self.stats.probe(key, unit, text, count_probe(self.counts, key))
        self.lanes = [AguLane(self, f"agu{a}") for a in range(config.simd_width)]
        self.arbitrated_ports = [self.requests, self.from_interconnect]
        self.start_arbitration()

    def now_cycle(self) -> int:
        return self.now

    def emit(self, port: str, cycle: int, msg: Any) -> None:
        self.send_at(self.to_buffer, cycle, msg)

    def on_address(self, lane: int, start: int, end: int, computed: bool) -> None:
        block = self.lanes[lane]
        (block.computed if computed else block.received).value += 1
        block.timeline.record(start, end, Cause.BUSY)


class FastAfu(AfuLogic):
    """The AFU's logic for the fast path (hooks from a `FastEngine`).

    With a `components.fast_pricing.GroupPricer` attached (`pricer`), it also takes a whole
    step's gathers as one `StepGathers` and has the pricer book them (the system's fast path);
    without one it is the message path alone.
    """

    pricer: Any = None

    def __init__(self, config: AfuConfig) -> None:
        self._init_logic(config)

    def key_of(self, msg: Any) -> Any:
        if type(msg) is StepGathers:
            return (msg.step, -1, -1, 0, 0)
        return super().key_of(msg)

    def handle(self, batch: list[tuple[Any, Any]]) -> None:
        if self.pricer is None:
            super().handle(batch)
            return
        now = self.now_cycle()
        for pair in batch:
            msg = pair[1]
            if type(msg) is StepGathers:
                self.pricer.gathers(msg, now)
                continue
            if msg is TAKE_RESULTS:
                self.pricer.take_results(now)
                continue
            if type(msg) is AfuRequest and msg.fill:
                self.pricer.take_results(now)
                self.pricer.fill(msg, now)
                continue
            # results on their way arrive before a fill (and after a swap) in this cycle
            self.pricer.take_results(now - 1 if type(msg) is ActiveBuffer else now)
            super().handle([pair])


__all__ = [
    "FILL_STEP",
    "MODES",
    "ActiveBuffer",
    "AddressFetchUnit",
    "AfuConfig",
    "AfuLogic",
    "AfuRequest",
    "AguLane",
    "AguSchedule",
    "FastAfu",
    "reserve_agu",
]
