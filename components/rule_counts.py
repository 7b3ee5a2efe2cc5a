"""The count array the compiled rules keep: one int64 array, its slots named here.

The AFU's, ray buffer's and interconnect's numba rules (`components.interconnect.book_route`,
`components.fast_pricing`'s chains) count their activities into one array rather than into
each block's dict, so that compiled code can count without leaving numba. `COUNT_NAMES`
gives each slot's block and counter name; the hosts add the array into the blocks' own
counts (`InterconnectLogic.counted`, `GroupPricer.merge_counts`).

Past the counts, an array made by `count_array` with ``hops > 0`` keeps a hop log: the
(ready, slot) cycles of every hop of the route `book_route` booked last, which the detailed
interconnect reads for its per-mux timelines.
"""

from __future__ import annotations

from typing import Any

import numpy as np

# AFU
A_COMPUTED, A_RECEIVED, A_BANK_REQUESTS = 0, 1, 2
# ray buffer
R_HITS, R_BANK_ACCESSES, R_COPIES, R_CONFLICT = 3, 4, 5, 6
# interconnect
I_MUX, I_CONFLICT, I_OPERANDS, I_RESULTS, I_ADDRESSES, I_MULTI_HOP = 7, 8, 9, 10, 11, 12
#: Bookings that may have aliased a calendar entry (a run with any fails).
OVERFLOW = 13
#: The latest mux slot booked so far (to clear a ring for reuse).
LAST_SLOT = 14
#: Count slots; the hop log (if any) starts here, two slots (ready, slot) per hop.
COUNT_SLOTS = 15
HOP_LOG = COUNT_SLOTS

#: (block, counter, index) of every count the rules keep.
COUNT_NAMES: tuple[tuple[str, str, int], ...] = (
    ("afu", "address_computations", A_COMPUTED),
    ("afu", "addresses_received", A_RECEIVED),
    ("afu", "bank_requests", A_BANK_REQUESTS),
    ("ray_buffer", "hits", R_HITS),
    ("ray_buffer", "bank_accesses", R_BANK_ACCESSES),
    ("ray_buffer", "bank_copies", R_COPIES),
    ("ray_buffer", "conflict_wait_cycles", R_CONFLICT),
    ("interconnect", "mux_transfers", I_MUX),
    ("interconnect", "conflict_wait_cycles", I_CONFLICT),
    ("interconnect", "operands", I_OPERANDS),
    ("interconnect", "results", I_RESULTS),
    ("interconnect", "addresses", I_ADDRESSES),
    ("interconnect", "multi_hop_transfers", I_MULTI_HOP),
)


def count_array(hops: int = 0) -> Any:
    """A zeroed count array, with a hop log of `hops` hops (0: none)."""
    return np.zeros(COUNT_SLOTS + 2 * hops, dtype=np.int64)


__all__ = [
    "A_BANK_REQUESTS",
    "A_COMPUTED",
    "A_RECEIVED",
    "COUNT_NAMES",
    "COUNT_SLOTS",
    "HOP_LOG",
    "I_ADDRESSES",
    "I_CONFLICT",
    "I_MULTI_HOP",
    "I_MUX",
    "I_OPERANDS",
    "I_RESULTS",
    "LAST_SLOT",
    "OVERFLOW",
    "R_BANK_ACCESSES",
    "R_CONFLICT",
    "R_COPIES",
    "R_HITS",
    "count_array",
]
