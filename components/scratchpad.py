"""The dual-ported scratchpad: texture data, and the staging point of scene data for broadcast.

Timing rules: two ports, each serving one access at a time for
``scratchpad_access_cycles * ceil(bytes / port_width_bytes)`` cycles; a request takes the port
free first (port 0 on a tie), in (step, tag) order among same-cycle requests. So two accesses
in one cycle proceed together and a third waits.

Scene data (where it is staged and how it reaches the lanes): for each stream step, stream
control sends a `ScratchpadStage` naming the BVH node or the leaf's triangles (byte address and
size in `workloads.memory_layout`). The scratchpad fetches the record from DRAM, writes it (one
port), reads it back on the next free port once the write is done, and sends one
`SceneBroadcast` to the interconnect's scratchpad input, which gives every lane's mux one slot
and delivers it to all N lanes. Scene records are fetched afresh each step (no reuse across
steps: the model makes no claim about a scene cache the paper does not describe). Texture
accesses (`ScratchpadAccess`) are served from the resident texture data without DRAM.

Energy activity: ``scratchpad_accesses``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from components.dram import DramRequest, DramResponse
from components.messages import SceneBroadcast
from streamray_des.kernel.arbitration import ArbitratedBlock, ReservationTimeline
from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.fast_engine import count_probe
from streamray_des.kernel.link import Message, message
from streamray_des.kernel.model_errors import ModelError
from streamray_des.kernel.params import Config, param
from streamray_des.kernel.trace import Cause


@message
class ScratchpadStage(Message):
    """Stage scene record (`address`, `data_bytes`) of `step` and broadcast it to the lanes."""

    step: int
    address: int
    data_bytes: int = 32


@message
class ScratchpadAccess(Message):
    """A texture read or write of `data_bytes` at `address`; answered by `ScratchpadData`."""

    tag: int
    address: int
    data_bytes: int = 4
    is_write: bool = False


@message
class ScratchpadData(Message):
    """The answer to `ScratchpadAccess` `tag`."""

    tag: int


@dataclass(frozen=True)
class ScratchpadConfig(Config):
    """The scratchpad SRAM."""

    scratchpad_kb: int = param(
        32, "KB", "paper silent; texture tiles plus a few staged scene records", min=1
    )
    scratchpad_ports: int = param(
        2, "ports", "Section 3: a dual-ported scratchpad", min=1, max=16,
        max_why="no SRAM macro has more; each port is a modelled block",
    )  # fmt: skip
    scratchpad_access_cycles: int = param(
        2, "cycles", "paper gives no figure; same SRAM technology as the 2-cycle ray buffers", min=1
    )
    port_width_bytes: int = param(
        32,
        "bytes per access",
        "one BVH node (32 B) per access, as wide as a ray-buffer port",
        min=4,
    )


class ScratchpadLogic:
    """What the scratchpad does with each request (shared by the block and the fast path).

    Hooks: ``emit(port, cycle, message)`` (``broadcast``, ``responses``, ``dram_req``),
    ``emit_last`` (the same, as the batch's last act), ``now_cycle()``,
    ``on_access(port, ready, start, end)``.
    """

    def _init_logic(self, config: ScratchpadConfig) -> None:
        self.config = config
        self.free_at = [0] * config.scratchpad_ports
        self._serial = 0
        self._staging: dict[tuple[str, int], ScratchpadStage] = {}
        self.counts = dict.fromkeys(
            ("scratchpad_accesses", "stages", "texture_accesses", "dram_reads"), 0
        )

    def emit(self, port: str, cycle: int, msg: Any) -> None:
        raise NotImplementedError

    def emit_last(self, port: str, cycle: int, msg: Any) -> None:
        """`emit`, as the batch's last act (a `FastEngine` may hand it on at once)."""
        self.emit(port, cycle, msg)

    def now_cycle(self) -> int:
        raise NotImplementedError

    def on_access(self, port: int, ready: int, start: int, end: int) -> None:
        """Port `port` served an access ready at `ready` during [start, end)."""

    def on_track(self, request: Any, tag: Any, answered: bool) -> None:
        """A stage's DRAM read was issued (False) or answered (True)."""

    def key_of(self, msg: Any) -> Any:
        if isinstance(msg, ScratchpadStage):
            return (msg.step, 0, msg.address)
        if isinstance(msg, ScratchpadAccess):
            return (-1, 1, msg.tag)
        if isinstance(msg, DramResponse):
            return (self._staging[msg.tag].step, 2, msg.tag[1])
        raise ModelError(f"scratchpad: unexpected message {msg}")

    def reserve(self, ready: int, data_bytes: int) -> tuple[int, int]:
        """Book the first-free port for an access ready at `ready`: (start, end)."""
        free_at = self.free_at
        free = min(free_at)
        port = free_at.index(free)  # the first free port, the lowest on a tie
        start = ready if ready > free else free
        width = self.config.port_width_bytes
        end = start + self.config.scratchpad_access_cycles * max(1, -(-data_bytes // width))
        free_at[port] = end
        self.counts["scratchpad_accesses"] += 1
        self.on_access(port, ready, start, end)
        return start, end

    def _staged(self, tag: Any, now: int) -> tuple[ScratchpadStage, int]:
        """The DRAM read `tag` of a stage answered at `now`: the record written, then read
        for the broadcast; (the stage, the cycle its read ends)."""
        stage = self._staging.pop(tag)
        self.on_track(stage, tag, True)
        _start, end = self.reserve(now, stage.data_bytes)  # write the record
        _start, end = self.reserve(end, stage.data_bytes)  # read it for the broadcast
        return stage, end

    def _broadcast(self, stage: ScratchpadStage, end: int) -> None:
        """`stage`'s record leaves for the interconnect at `end` (its read done)."""
        self.emit("broadcast", end, SceneBroadcast(stage.step, stage.address, stage.data_bytes))

    def handle(self, batch: list[tuple[Any, Any]]) -> None:
        now = self.now_cycle()
        counts = self.counts
        last = batch[-1][1]
        for _key, msg in batch:
            if type(msg) is ScratchpadStage:
                counts["stages"] += 1
                counts["dram_reads"] += 1
                self._serial += 1
                tag = ("scratchpad", self._serial)
                self._staging[tag] = msg
                self.on_track(msg, tag, False)
                request = DramRequest(msg.address, False, msg.data_bytes, tag, "scratchpad")
                if msg is last:
                    self.emit_last("dram_req", now, request)
                else:
                    self.emit("dram_req", now, request)
            elif type(msg) is DramResponse:
                self._broadcast(*self._staged(msg.tag, now))
            else:
                counts["texture_accesses"] += 1
                _start, end = self.reserve(now, msg.data_bytes)
                self.emit("responses", end, ScratchpadData(msg.tag))


class ScratchpadPort(Block):
    """One scratchpad port's timeline (busy / waits counted as bank conflicts)."""

    def __init__(self, parent: Block, name: str) -> None:
        super().__init__(parent, name)
        self.reservations = ReservationTimeline(self)


#: The block's activity counts: name -> (unit, description) (both modes; the fast
#: path's counters take theirs from here too).
COUNT_DOCS: dict[str, tuple[str, str]] = {
    "scratchpad_accesses": ("accesses", "port accesses (energy activity)"),
    "stages": ("records", "scene records staged and broadcast"),
    "texture_accesses": ("accesses", "texture reads and writes served"),
    "dram_reads": ("requests", "DRAM reads of scene records"),
}


class Scratchpad(ScratchpadLogic, ArbitratedBlock):
    """The scratchpad as a block: `requests` (ScratchpadStage, ScratchpadAccess) and
    `dram_resp` in; `broadcast` (SceneBroadcast, to the interconnect), `responses`
    (ScratchpadData) and `dram_req` out."""

    def __init__(self, parent: Block | Simulation, name: str, config: ScratchpadConfig) -> None:
        super().__init__(parent, name)
        self._init_logic(config)
        self.requests = self.in_port("requests")
        self.dram_resp = self.in_port("dram_resp", DramResponse)
        self.out = {
            "broadcast": self.out_port("broadcast", SceneBroadcast),
            "responses": self.out_port("responses", ScratchpadData),
            "dram_req": self.out_port("dram_req", DramRequest),
        }
        for key, (unit, text) in COUNT_DOCS.items():
            self.stats.probe(key, unit, text, count_probe(self.counts, key))
        self.requests_tracker = self.tracker("stages")  # answered when the DRAM data is back
        self.ports = [ScratchpadPort(self, f"port{p}") for p in range(config.scratchpad_ports)]
        self.arbitrated_ports = [self.requests, self.dram_resp]
        self.start_arbitration()

    def now_cycle(self) -> int:
        return self.now

    def emit(self, port: str, cycle: int, msg: Any) -> None:
        self.send_at(self.out[port], cycle, msg)

    def on_track(self, request: Any, tag: Any, answered: bool) -> None:
        if answered:
            self.requests_tracker.answer(tag)
        else:
            self.requests_tracker.register(request, tag=tag)

    def on_access(self, port: int, ready: int, start: int, end: int) -> None:
        reservations = self.ports[port].reservations
        reservations.reserve(start, end)
        if start > ready:
            reservations.waited(ready, start, Cause.BANK_CONFLICT)


class FastScratchpad(ScratchpadLogic):
    """The scratchpad's logic for the fast path (hooks from a `FastEngine`).

    A stage's DRAM answer, and then its broadcast, are taken at once, without a message, when
    their batch would be the next to run (`take_answer`, `FastEngine.claim_next`): the answer
    only when the scratchpad handles it; the broadcast only when the interconnect (a
    `FastInterconnect` with ``take_broadcast``) would.
    """

    fast_engine: Any
    fast_name: str

    def __init__(self, config: ScratchpadConfig) -> None:
        self._init_logic(config)

    def take_answer(self, tag: Any, cycle: int) -> bool:
        """The DRAM's answer to read `tag`, delivered at `cycle` as the DRAM batch's last act:
        handled at once if its batch would run next (True), else left to a `DramResponse`."""
        engine = self.fast_engine
        if not engine.claim_next(cycle, self):
            return False
        stage, end = self._staged(tag, cycle)
        interconnect, latency, function = engine.target(self.fast_name, "broadcast")
        at = end + latency
        if (
            not function
            and hasattr(interconnect, "take_broadcast")
            and engine.claim_next(at, interconnect)
        ):
            interconnect.take_broadcast(at)
        else:
            self._broadcast(stage, end)
        return True


def scratchpad_cycles(sizes: list[int], config: ScratchpadConfig, ready: int = 0) -> list[int]:
    """Fast path: finish cycle of each same-cycle access (bytes each), in order."""
    logic = FastScratchpad(config)
    return [logic.reserve(ready, size)[1] for size in sizes]


__all__ = [
    "FastScratchpad",
    "Scratchpad",
    "ScratchpadAccess",
    "ScratchpadConfig",
    "ScratchpadData",
    "ScratchpadLogic",
    "ScratchpadPort",
    "ScratchpadStage",
    "scratchpad_cycles",
]
