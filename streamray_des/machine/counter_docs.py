"""Units and descriptions of the fast path's counters (`streamray_des.machine.system.run_fast`).

The detailed machine declares each statistic with its unit and description (`stats`); the
fast path counts the same activities in plain dicts. Its rows take their unit and
description from the blocks' `COUNT_DOCS` where a block declares them, and from `OTHER_DOCS`
otherwise (the names the detailed blocks declare as counters of their own).
"""

from __future__ import annotations

from components import afu, interconnect, ray_buffer, scratchpad

#: block -> {count name: (unit, description)}, beyond the blocks' own `COUNT_DOCS`.
OTHER_DOCS: dict[str, dict[str, tuple[str, str]]] = {
    "kernel_control": {
        "requests": ("requests", "kernel requests completed"),
        "groups_issued": ("groups", "SIMD groups issued"),
        "microcode_reads": ("words", "horizontal micro-code words read (one per issue cycle)"),
        "operand_stall_cycles": ("cycles", "cycles groups waited for their operands"),
    },
    "stream_control": {
        "streams": ("streams", "streams completed"),
        "steps": ("steps", "filter steps completed"),
    },
    "filter_engine.lane": {
        "rf_reads": ("words", "register-file words read"),
        "rf_writes": ("words", "register-file words written"),
        "moves_active": ("elements", "elements moved to the active register file"),
        "moves_inactive": ("elements", "elements moved to the inactive register file"),
        "spill_records": ("records", "records spilled to the bank and read back"),
        "spill_bank_accesses": ("accesses", "bank-port accesses made by register-file spills"),
        "addresses_sent": ("addresses", "addresses sent to the AFU (filter_engine placement)"),
        "results_sent": ("messages", "partition verdicts sent towards the scatter"),
        "operands_received": ("messages", "operands received from the interconnect"),
    },
    "dram": {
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
    },
}

BLOCK_DOCS: dict[str, dict[str, tuple[str, str]]] = {
    "afu": afu.COUNT_DOCS,
    "interconnect": interconnect.COUNT_DOCS,
    "ray_buffer": ray_buffer.COUNT_DOCS,
    "scratchpad": scratchpad.COUNT_DOCS,
}


def counter_doc(block: str, key: str) -> tuple[str, str]:
    """(unit, description) of the fast path's count `key` of `block` (``filter_engine.lane``
    for any lane); KeyError for a count nobody described (a test keeps this complete)."""
    if block == "filter_engine.lane" and key.startswith("ops_"):
        return "ops", f"{key[4:]} operations executed"
    docs = BLOCK_DOCS.get(block) or OTHER_DOCS[block]
    return docs[key]


__all__ = ["BLOCK_DOCS", "OTHER_DOCS", "counter_doc"]
