"""Auxiliary figures: what a stream will cost, known from its workload without simulating it.

Two-phase sampling (`frame_estimate`) traces many streams cheaply (the first phase), and
simulates a few of them (the second). The traced streams' *auxiliary* figures, computed here,
carry the second phase's ratios out to the whole first phase: a stream's steady cycles are
nearly proportional to its `work`, so the frame's cycles are estimated as (Σ simulated
cycles / Σ their work) × the first phase's work, far tighter than from cycles alone.

A stream is first reduced to its `StepProfile`: its distinct (kernel, stage, secondary,
rays in, rays active) steps and how many of each. A machine's `CostModel` gives, per kernel,

- **useful lane-cycles** of a step = u_setup · min(n_in, N) + u_in · n_in + u_active ·
  n_active, the figure `frame_estimate.measure_stream` takes from kernel control's plan for
  secondary rays. With the ray engine's AGUs (`integer_units=ray_engine`, the paper machine)
  it is exact (every busy group's lanes holding a ray × its initiation interval, a phase's
  groups holding n_in or n_active rays, the setup group's min(n_in, N) of its N lanes):
  a stream's useful lane-cycles are known exactly
  from its profile. With the filter engine's, the lanes' address prologue is sized by the
  first group, so steps smaller than N are only modelled;
- **issue cycles** of a step ≈ f + g · ⌈n_in / N⌉ + h · ⌈n_active / N⌉ (the partition's and
  the spill's issue depend on the mask's pattern, so this is a close model, not exact);
- **span** of a step ≈ F + g' · ⌈n_in / N⌉ + h' · ⌈n_active / N⌉ + D · [n_active > 0]: its
  issue cycles plus the pipeline drain at every phase barrier (the phase's longest latency;
  D is the drain of the phases that run on active rays only). Kernel control holds a step
  for about its span plus its stalls: the drain of a `coupled` step is ~1,000 cycles
  whatever its size, so the span, not the issue cycles, predicts where time goes.

Auxiliary figures of one stream (`auxiliary`, all at the machine's SIMD width N):

- ``work``: Σ (issue cycles + `overhead`) over every step (cycles). It leaves out operand
  delivery (hops, bank copies), which the ratio estimate carries: on a cornell 16x16 stream
  at N = 8 it is 1.7% below the steady cycles in place and 8.5% below with aligned assembly;
- ``issue``: Σ issue cycles over every step (cycles); ``steps``: the stream's steps;
  ``elements``: Σ rays in over every step (each one a lane's operand gathers; exact);
- ``useful.<stage>``: Σ useful lane-cycles over the stage's secondary-ray steps (exact);
- ``offered.<stage>``: N × Σ (issue cycles + `overhead`) over the stage's secondary-ray
  steps, for shading N × Σ (span + `STEP_GAP`) (below),
  and ``steps.<stage>`` their number; ``issue.<stage>``: N × Σ issue cycles over them (the
  paper utilisation's denominator but for the operand stalls);
- ``rays``, ``primary_rays``: the stream's traced and camera rays (exact).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from components.kernel_control import ComputeParams, plan_request, useful_lane_cycles
from components.stream_control import kernel_request
from streamray_des.machine.replay import StepJob, stream_ray_counts
from streamray_des.machine.system import microcode_for
from workloads.recorder import KERNEL_NAMES
from workloads.recorder import STAGE_NAMES as STAGES
from workloads.workload_format import FIRST_SECONDARY_GENERATION

#: Cycles per step beyond its issue cycles in ``work`` (phase drains, barriers, stream
#: control: a round figure; any value keeps the estimates consistent).
STEP_OVERHEAD = 40
#: Cycles per step beyond its span: the gap between kernel control finishing one step and
#: starting the next (2 on a conf 32x32 stream at N = 12, fast mode).
STEP_GAP = 2

# Which predicts better was measured on 16 conf 32x32 streams at N = 12 (coefficient of
# variation of simulated / auxiliary): steady cycles / work 1.2% with issue cycles + 40,
# 1.8% with the span; shading's offered lane-cycles 6.5% with issue + 40, 4.4% with the
# span (its `coupled` steps' ~1,000-cycle drains); traversal and intersection within 0.1%.
# On a cornell 128x128 census the span did worse for intersection (error 1.0% against 0.2%
# over 300 samples of 8 streams): so only shading's offered figure uses the span.


@dataclass(frozen=True)
class StepProfile:
    """One stream's steps as distinct (kernel, stage, secondary, n_in, n_active) rows with
    their multiplicity `count`; `rays` and `primary_rays` are the stream's traced and camera
    rays."""

    stream_id: int
    kernel: np.ndarray  # kernel index (`workloads.recorder.KERNEL_NAMES` order)
    stage: np.ndarray  # stage index (STAGES order)
    secondary: np.ndarray  # bool: generation >= 1
    n_in: np.ndarray  # rays in the step
    n_active: np.ndarray  # rays the step's mask keeps
    count: np.ndarray  # steps of this kind
    rays: int
    primary_rays: int

    @property
    def steps(self) -> int:
        return int(self.count.sum())


def step_profile(steps: Any) -> StepProfile:
    """The profile of a stream's `workloads.workload_format.StreamSteps`."""
    n_in = np.asarray(steps.n_in, np.int64)
    n_active = np.asarray(steps.n_active, np.int64)
    kernel = np.asarray(steps.kernel, np.int64)
    stage = np.asarray(steps.stage, np.int64)
    secondary = np.asarray(steps.generation, np.int64) >= FIRST_SECONDARY_GENERATION
    width = int(n_in.max(initial=0)) + 1
    key = (((kernel * len(STAGES) + stage) * 2 + secondary) * width + n_in) * width + n_active
    _, first, count = np.unique(key, return_index=True, return_counts=True)
    primary, traced = stream_ray_counts(steps)
    return StepProfile(
        int(steps.stream_id),
        kernel[first],
        stage[first],
        secondary[first],
        n_in[first],
        n_active[first],
        count.astype(np.int64),
        traced,
        primary,
    )


@dataclass(frozen=True)
class CostModel:
    """Per-kernel cost coefficients (rows in `KERNEL_NAMES` order) at `lanes` SIMD lanes."""

    lanes: int
    useful: np.ndarray  # [kernel, (per ray lane of setup, per ray in, per active ray)] lane-cycles
    issue: np.ndarray  # [kernel, (per step, per group in, per active group)] cycles
    span: np.ndarray  # [kernel, (per step, per group in, per active group, if any active)]


def cost_model(arch: Any) -> CostModel:
    """The cost model of `arch`'s kernel control and micro-code (cached per machine)."""
    return _cost_model(ComputeParams.from_arch(arch))


@functools.lru_cache(maxsize=64)
def _cost_model(params: ComputeParams) -> CostModel:
    microcode = microcode_for(params)
    lanes = params.simd_width

    def plan(kernel: str, n_in: int, n_active: int) -> tuple[int, int, int]:
        mask = (True,) * n_active + (False,) * (n_in - n_active)
        step = StepJob(0, kernel, 0, 1, tuple(range(n_in)), mask, 16)
        phases = plan_request(kernel_request(step), microcode[kernel], params)
        issue = sum(g.initiation_interval for phase in phases for g in phase.groups)
        drains = sum(max(g.latency_cycles for g in p.groups) for p in phases if p.groups)
        return useful_lane_cycles(phases, n_in), issue, issue + drains

    useful = np.zeros((len(KERNEL_NAMES), 3))
    issue = np.zeros((len(KERNEL_NAMES), 3))
    span = np.zeros((len(KERNEL_NAMES), 4))
    for k, kernel in enumerate(KERNEL_NAMES):
        (w1, c1, s1), (w2, c2, s2), (w3, c3, s3), (_, _, s4) = (
            plan(kernel, lanes, 0), plan(kernel, 2 * lanes, 0), plan(kernel, lanes, lanes),
            plan(kernel, 2 * lanes, 2 * lanes),
        )  # fmt: skip
        per_ray = (w2 - w1) / lanes
        useful[k] = ((w1 - per_ray * lanes) / lanes, per_ray, (w3 - w1) / lanes)
        per_group = c2 - c1
        issue[k] = (c1 - per_group, per_group, c3 - c1)
        per_group, per_active = s2 - s1, (s4 - s3) - (s2 - s1)
        span[k] = (s1 - per_group, per_group, per_active, s3 - s1 - per_active)
    return CostModel(lanes, useful, issue, span)


def step_costs(profile: StepProfile, model: CostModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(useful lane-cycles, issue cycles, span) of each profile row (one step of its kind)."""
    lanes = model.lanes
    k = profile.kernel
    n_in, n_active = profile.n_in, profile.n_active
    groups, active_groups = -(-n_in // lanes), -(-n_active // lanes)
    u, c, s = model.useful, model.issue, model.span
    useful = u[k, 0] * np.minimum(n_in, lanes) + u[k, 1] * n_in + u[k, 2] * n_active
    issue = c[k, 0] + c[k, 1] * groups + c[k, 2] * active_groups
    span = s[k, 0] + s[k, 1] * groups + s[k, 2] * active_groups + s[k, 3] * (n_active > 0)
    empty = n_in == 0
    return np.where(empty, 0.0, useful), np.where(empty, 0.0, issue), np.where(empty, 0.0, span)


def auxiliary(
    profile: StepProfile, model: CostModel, overhead: int = STEP_OVERHEAD
) -> dict[str, float]:
    """The stream's auxiliary figures (module docstring)."""
    useful, issue, span = step_costs(profile, model)
    count = profile.count
    work = issue + overhead
    held = span + STEP_GAP
    out = {
        "work": float(count @ work),
        "issue": float(count @ issue),
        "steps": float(count.sum()),
        "elements": float(count @ profile.n_in),
        "rays": float(profile.rays),
        "primary_rays": float(profile.primary_rays),
    }
    for s, stage in enumerate(STAGES):
        chosen = profile.secondary & (profile.stage == s)
        out[f"useful.{stage}"] = float(count[chosen] @ useful[chosen])
        per_step = held if stage == "shading" else work
        out[f"offered.{stage}"] = float(model.lanes * (count[chosen] @ per_step[chosen]))
        out[f"issue.{stage}"] = float(model.lanes * (count[chosen] @ issue[chosen]))
        out[f"steps.{stage}"] = float(count[chosen].sum())
    return out


__all__ = [
    "CostModel",
    "StepProfile",
    "auxiliary",
    "cost_model",
    "step_costs",
    "step_profile",
]
