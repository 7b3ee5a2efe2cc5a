"""Messages that cross from one side of the core to the other (the contract between blocks).

The memory side (stream control, AFU, ray buffers, interconnect, scratchpad, DRAM) and the
compute side (kernel control, filter accelerators) meet here. A message used only inside one
block's module lives in that module. Sizes are the bytes a message occupies on a link.
"""

from __future__ import annotations

from streamray_des.kernel.link import Message, message


@message
class KernelRequest(Message):
    """Stream control asks kernel control to run `kernel` over one filter step's elements."""

    step: int  # filter-step id (index in the workload)
    kernel: str  # kernel name from components.kernel_catalogue (box_test, triangle_test, ...)
    n_elements: int  # rays entering the step
    n_active: int  # rays the step's partition keeps active (from the workload record)


@message
class KernelDone(Message):
    """Kernel control tells stream control that a filter step has finished (after partition)."""

    step: int
    n_active: int


@message
class LaneOperand(Message):
    """One element's ray data delivered to an accelerator lane by the interconnect."""

    step: int
    group: int  # SIMD group index within the step
    lane: int  # destination accelerator lane
    ray_id: int
    size_bytes: int = 32  # one ray record's fields used by the kernel (set by the sender)


@message
class LaneResult(Message):
    """One element's result leaving an accelerator lane, to be scattered back to the buffer."""

    step: int
    group: int
    lane: int  # source accelerator lane
    ray_id: int
    active: bool  # the partition's verdict for this element
    size_bytes: int = 16


@message
class SceneBroadcast(Message):
    """Scene data (a BVH node or a triangle) broadcast to every lane for one filter step."""

    step: int
    address: int  # byte address in the scene-data region (workloads.memory_layout)
    size_bytes: int = 32


# -- appended by the compute side (kernel control, filter accelerators) ----------------------


@message
class MaskedKernelRequest(KernelRequest):
    """A `KernelRequest` carrying the step's partition verdicts, element by element.

    ``active_mask[e]`` is the verdict for the step's element ``e`` (stream order; lane
    ``e mod N``, group ``e // N``); its length is ``n_elements`` and it holds ``n_active``
    trues. Kernel control prices the partition from it (pointer updates per run of equal
    verdicts) and the register-file spill from its per-lane split. A plain `KernelRequest`
    is priced as if its first ``n_active`` elements were the active ones. ``feeds_next``:
    the step after this one takes this step's output
    (`components.kernel_control.feeds_next_step`); when false, kernel control may answer
    before the last phase drains (``kernel_control.step_overlap``).
    """

    active_mask: tuple[bool, ...] = ()
    feeds_next: bool = True


@message
class AddressToAfu(Message):
    """An address computed on a filter lane (``integer_units = "filter_engine"``), to the AFU.

    Sent over the interconnect from accelerator ``lane`` to its AGU lane, for access number
    ``access`` (the order of the phase's gather/scatter accesses in the kernel's micro-code) of
    the element that lane holds in SIMD ``group`` of ``phase``. ``kind`` says what it is for:

    - ``"operand"``: the element's operand gather (one per element of each operand-phase
      group): the memory side starts the access that brings the element's `LaneOperand`;
    - ``"gather"``: another field block the kernel reads (its data is within the operand's
      bytes): it costs its mux slot and AGU cycle and starts nothing;
    - ``"scatter"``: the address of a result write: likewise.

    The lanes send these only in the filter-engine placement; in the ray-engine placement the
    AGUs compute addresses themselves.
    """

    step: int
    phase: str
    group: int
    lane: int
    access: int
    kind: str = "operand"
    size_bytes: int = 4  # one 32-bit address


# -- appended by the memory side (stream control, AFU, ray buffers, interconnect) ------------


@message
class TimedLaneOperand(LaneOperand):
    """A `LaneOperand` that says why it was late: the largest stall on its way to the lane.

    ``cause`` is ``"bank_conflict"``, ``"interconnect_conflict"`` or ``"dram_wait"`` (the
    `streamray_des.kernel.trace.Cause` value of the biggest wait the element met), or ``""`` when it
    met none. The filter accelerators record their operand stall under it.
    """

    cause: str = ""
