"""The fast path's memory side as production runs it for gathers and lane addresses: the
`GroupPricer` on the fast AFU, ray buffer and interconnect, with a kernel control that only
records the operand arrivals the pricer tells it."""

from __future__ import annotations

from typing import Any

import numpy as np

from components.afu import AfuConfig, FastAfu
from components.fast_pricing import GroupPricer
from components.interconnect import CAUSE_NAMES, FastInterconnect, InterconnectConfig
from components.ray_buffer import FastRayBuffer, RayBufferConfig
from streamray_des.kernel.fast_engine import FastEngine
from streamray_des.machine.replay import LANE_RESULT_BYTES
from streamray_des.machine.topology import LinkConfig

#: The default links' latencies (the builder passes the config's `links`).
LINKS = LinkConfig()


class RecordingCompute:
    """Kernel control as the pricer sees it: the step's slots, and per group its operand
    record [arrived, latest arrival at the lane, lowest lane arriving then, cause code]."""

    def __init__(self) -> None:
        self.step_slots: dict[int, Any] = {}
        self.operand_bytes: dict[int, int] = {}
        self.records: dict[int, Any] = {}

    def use_pricer(self, pricer: Any) -> None:
        self.pricer = pricer

    def eager_operands(self, step: int, records: Any) -> None:
        self.records[step] = records.copy()


def pricer_side(
    afu: AfuConfig, ray_buffer: RayBufferConfig, interconnect: InterconnectConfig
) -> tuple[GroupPricer, RecordingCompute]:
    """A `GroupPricer` over fresh fast logics of these configs, on a `FastEngine`."""
    engine = FastEngine()
    logics = (FastAfu(afu), FastRayBuffer(ray_buffer), FastInterconnect(interconnect))
    for logic, name in zip(logics, ("afu", "ray_buffer", "interconnect"), strict=True):
        engine.add(logic, name)
        logic.fast_engine = engine  # type: ignore[attr-defined]
    compute = RecordingCompute()
    pricer = GroupPricer(
        *logics,
        compute,
        LANE_RESULT_BYTES,
        links=LINKS,
    )
    pricer.fast_engine = engine
    return pricer, compute


def gather_records(
    pricer: GroupPricer,
    compute: RecordingCompute,
    slots: list[int],
    accepted: int,
    address_sends: list[int] | None = None,
    step: int = 0,
) -> list[tuple[int, int, str]]:
    """Per SIMD group of a step's gathers of `slots` (stream order), accepted by the AFU at
    `accepted`: (operands arrived, the cycle the last reaches its lane, its cause). With the
    filter engine's AGUs, group g's lanes send their addresses at ``address_sends[g]``."""
    pricer.take_gathers(step, np.asarray(slots, dtype=np.int64), 0, 32, accepted)
    if address_sends is None:
        rows = compute.records[step].tolist()
    else:
        lanes = pricer.lanes
        rows = []
        for group, begin in enumerate(address_sends):
            elements = min(lanes, len(slots) - group * lanes)
            rows.append(pricer.addresses(step, group, elements, (0,), begin))
    return [(int(n), int(latest), CAUSE_NAMES[int(code)]) for n, latest, _lane, code in rows]
