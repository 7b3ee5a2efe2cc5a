"""DRAM model speed: requests per second on a random and a streaming trace.

Run: ``.venv/bin/python benchmarks/dram.py [--requests N]``. Prints, per trace, the replay
rate of the bare engine (DRAMsim3 trace-CPU semantics) and of the SimPy block driven through
its direct `submit` API, with the figures DRAMsim3 would report, so runs can be compared.
"""

from __future__ import annotations

import argparse
import random
import time
from typing import Any

from components.dram import Dram, dram_config
from components.dram_trace import TraceRequest, replay
from streamray_des.kernel.block import Simulation


def random_trace(n: int, seed: int = 1) -> list[TraceRequest]:
    """Uniform addresses over 8 GB, 30% writes, 0-8 DRAM cycles between requests."""
    rng = random.Random(seed)
    cycle = 0
    out = []
    for _ in range(n):
        cycle += rng.randint(0, 8)
        out.append(TraceRequest(rng.randrange(0, 1 << 33) & ~63, rng.random() < 0.3, cycle))
    return out


def streaming_trace(n: int) -> list[TraceRequest]:
    """Consecutive 64-byte lines, one request every 4 DRAM cycles (the peak burst rate),
    three reads then one write."""
    return [TraceRequest(i * 64, i % 4 == 3, 4 * i) for i in range(n)]


def block_rate(trace: list[TraceRequest], limit: int) -> float:
    """Requests/s through the SimPy block, one requester process per 64 requests in flight."""
    sim = Simulation()
    dram = Dram(sim, "dram", dram_config())
    requests = trace[:limit]
    # DRAM cycle -> core cycle (500 MHz core, 1.25 ns tCK): cycle * 1.25 / 2.
    chunks = [requests[i::64] for i in range(64)]

    def requester(chunk: list[TraceRequest]) -> Any:
        for request in chunk:
            at = request.cycle * 5 // 8
            if at > sim.env.now:
                yield sim.env.timeout(at - sim.env.now)
            yield dram.submit(request.address, request.is_write, 64)

    for chunk in chunks:
        sim.env.process(requester(chunk))
    start = time.perf_counter()
    sim.run(1 << 40)
    return len(requests) / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--requests", type=int, default=100_000)
    parser.add_argument("--block-requests", type=int, default=20_000)
    args = parser.parse_args()
    config = dram_config()
    for name, trace in (
        ("random", random_trace(args.requests)),
        ("streaming", streaming_trace(args.requests)),
    ):
        start = time.perf_counter()
        run = replay(trace, config)
        seconds = time.perf_counter() - start
        r = run.result
        print(
            f"{name:9s} engine: {len(trace) / seconds:9.0f} requests/s "
            f"({1e6 * seconds / len(trace):5.1f} us/request, {len(trace)} requests, "
            f"{r.cycles} DRAM cycles)"
        )
        print(
            f"{'':9s}   latency {r.average_read_latency_cycles:7.1f} cycles, "
            f"read/write row hits {r.read_row_hit_rate:.3f}/{r.write_row_hit_rate:.3f}, "
            f"{r.bandwidth_gbps:.2f} GB/s, {r.energy_pj / 1e6:.1f} uJ"
        )
        rate = block_rate(trace, args.block_requests)
        print(f"{name:9s} block : {rate:9.0f} requests/s (SimPy, {args.block_requests} requests)")


if __name__ == "__main__":
    main()
