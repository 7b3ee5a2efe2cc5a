"""Units and descriptions of the fast path's counters (`streamray_des.machine.system.run_fast`).

The detailed machine declares each statistic with its unit and description (`stats`); the
fast path counts the same activities in plain dicts. Both take each count's unit and
description from its block's one table, `COUNT_DOCS` (a filter lane's: `LANE_COUNT_DOCS`).
"""

from __future__ import annotations

from components import (
    afu,
    dram,
    filter_accelerator,
    interconnect,
    kernel_control,
    ray_buffer,
    scratchpad,
    stream_control,
)

#: block -> {count name: (unit, description)}: each block's own `COUNT_DOCS`.
BLOCK_DOCS: dict[str, dict[str, tuple[str, str]]] = {
    "afu": afu.COUNT_DOCS,
    "dram": dram.COUNT_DOCS,
    "filter_engine.lane": filter_accelerator.LANE_COUNT_DOCS,
    "interconnect": interconnect.COUNT_DOCS,
    "kernel_control": kernel_control.COUNT_DOCS,
    "ray_buffer": ray_buffer.COUNT_DOCS,
    "scratchpad": scratchpad.COUNT_DOCS,
    "stream_control": stream_control.COUNT_DOCS,
}


def counter_doc(block: str, key: str) -> tuple[str, str]:
    """(unit, description) of the fast path's count `key` of `block` (``filter_engine.lane``
    for any lane); KeyError for a count nobody described (a test keeps this complete)."""
    if block == "filter_engine.lane" and key.startswith("ops_"):
        return "ops", f"{key[4:]} operations executed"
    return BLOCK_DOCS[block][key]


__all__ = ["BLOCK_DOCS", "counter_doc"]
