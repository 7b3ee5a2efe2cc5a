"""Binned-SAH bounding volume hierarchy over a triangle soup, as flat arrays.

The BVH is a binary tree stored in flat arrays indexed by node number (root = node 0). The node
array is the hardware's 32-byte node record, so compiled code (the ray queries here, the
stream-filtering tracer) reads each node, bounds and links, from one place in memory:

- ``nodes``: (N, 8) float32, one 32-byte record per node: columns 0-2 the box's lower corner
  xyz, columns 3-5 its upper corner, columns 6-7 two int32 words (read them through
  ``node_words = nodes.view(np.int32)``): word 6 is the offset, word 7 the count, below.
  The bounds are rounded outward from the float64 triangle bounds and widened by
  ``bounds_margin`` (one float32 ulp at the scene's largest coordinate), so a box never culls a
  ray that the float64 watertight triangle test finds on the box's boundary (a shared edge on a
  face of the box).
- ``node_lo``, ``node_hi``: (N, 3) float32 views of the bounds columns.
- ``node_offset``: (N,) int32 view of word 6. Interior node: the index of its left child; the
  right child is ``node_offset + 1`` (siblings are adjacent, so one fetch brings both boxes).
  Leaf: the first triangle *slot* of the leaf.
- ``node_count``: (N,) int32 view of word 7. 0 for an interior node; the leaf's triangle count
  (>= 1) for a leaf.
- ``node_axis``: (N,) int8. The split axis (0 = x, 1 = y, 2 = z) of an interior node; -1 for a
  leaf. The left child holds the smaller centroids along that axis, so a traversal visits the
  left child first when the ray's direction along the axis is positive.
- ``prim_order``: (P,) int64. Slot -> the triangle's index in the scene (file order). A leaf's
  triangles occupy slots ``node_offset .. node_offset + node_count - 1``.
- ``triangles``: (P, 3, 3) float64. The vertices of slot ``s`` (scene triangle ``prim_order[s]``),
  stored in slot order so that a leaf's triangles are contiguous in memory.

Degenerate triangles (a non-finite vertex, or twice the area no more than
``DEGENERATE_RELATIVE_AREA`` times the squared longest edge: a line or a point) are left out of
the tree, so no query can ever hit them; P is the number of non-degenerate triangles.

The build is top-down binned SAH (surface area heuristic) with an explicit work stack, compiled
with numba (cached on disk). A node becomes a leaf when it holds one triangle, or when it holds at
most ``max_leaf_size`` triangles and intersecting them all costs no more than the best split;
a node with more than ``max_leaf_size`` triangles is always split (by the object median when all
its centroids coincide), so every leaf holds at most ``max_leaf_size`` triangles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from streamray_des.kernel.limits import DEFAULT_LEAF_SIZE

#: Twice-area / (longest edge)^2 at or below which a triangle is a line or a point. Rounding of a
#: truly collinear triangle in float64 leaves ~1e-16; 1e-12 catches those with a wide margin,
#: and a real triangle thinner than this is a sliver that no renderer needs.
DEGENERATE_RELATIVE_AREA = 1e-12

#: Word (int32 column) of a node record holding the child / first-slot offset, and the count.
NODE_OFFSET_WORD = 6
NODE_COUNT_WORD = 7


def degenerate_triangles(triangles: np.ndarray) -> np.ndarray:
    """(T,) bool: which triangles of a (T, 3, 3) array are degenerate (never hit)."""
    v0, v1, v2 = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    with np.errstate(invalid="ignore", over="ignore"):
        edge1 = v1 - v0
        edge2 = v2 - v0
        edge3 = v2 - v1
        twice_area = np.linalg.norm(np.cross(edge1, edge2), axis=1)
        longest_sq = np.maximum(
            np.maximum((edge1 * edge1).sum(axis=1), (edge2 * edge2).sum(axis=1)),
            (edge3 * edge3).sum(axis=1),
        )
        finite = np.isfinite(triangles.reshape(-1, 9)).all(axis=1)
        thin = ~(twice_area > DEGENERATE_RELATIVE_AREA * longest_sq)
    return ~finite | thin


@njit(cache=True, inline="always")
def _surface_area(lx: float, ly: float, lz: float, hx: float, hy: float, hz: float) -> float:
    dx = hx - lx
    dy = hy - ly
    dz = hz - lz
    if dx < 0.0 or dy < 0.0 or dz < 0.0:
        return 0.0
    return 2.0 * (dx * dy + dy * dz + dz * dx)


@njit(cache=True)
def _build_kernel(
    tri_lo: np.ndarray,
    tri_hi: np.ndarray,
    centroid: np.ndarray,
    prims: np.ndarray,
    max_leaf_size: int,
    bin_count: int,
    traversal_cost: float,
    intersection_cost: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, int]:
    """Top-down binned SAH build; reorders ``prims`` in place into slot order.

    Returns (node_lo, node_hi, node_offset, node_count, node_axis, node_total, depth) where the
    node arrays have room for 2P - 1 nodes and the first ``node_total`` are used.
    """
    prim_total = prims.shape[0]
    max_nodes = 2 * prim_total - 1
    node_lo = np.empty((max_nodes, 3), np.float64)
    node_hi = np.empty((max_nodes, 3), np.float64)
    node_offset = np.zeros(max_nodes, np.int32)
    node_count = np.zeros(max_nodes, np.int32)
    node_axis = np.full(max_nodes, -1, np.int8)

    stack_node = np.empty(prim_total + 1, np.int64)
    stack_start = np.empty(prim_total + 1, np.int64)
    stack_end = np.empty(prim_total + 1, np.int64)
    stack_depth = np.empty(prim_total + 1, np.int64)

    bin_n = np.zeros((3, bin_count), np.int64)
    bin_lo = np.empty((3, bin_count, 3), np.float64)
    bin_hi = np.empty((3, bin_count, 3), np.float64)
    right_area = np.empty(bin_count, np.float64)
    right_n = np.empty(bin_count, np.int64)
    bin_scale = np.zeros(3, np.float64)
    inf = np.inf

    node_total = 1
    max_depth = 0
    sp = 0
    stack_node[0] = 0
    stack_start[0] = 0
    stack_end[0] = prim_total
    stack_depth[0] = 0
    sp = 1
    while sp > 0:
        sp -= 1
        node = stack_node[sp]
        start = stack_start[sp]
        end = stack_end[sp]
        depth = stack_depth[sp]
        if depth > max_depth:
            max_depth = depth
        count = end - start

        # Bounds of the triangles and of their centroids.
        lx = ly = lz = inf
        hx = hy = hz = -inf
        clx = cly = clz = inf
        chx = chy = chz = -inf
        for i in range(start, end):
            p = prims[i]
            lx = min(lx, tri_lo[p, 0])
            ly = min(ly, tri_lo[p, 1])
            lz = min(lz, tri_lo[p, 2])
            hx = max(hx, tri_hi[p, 0])
            hy = max(hy, tri_hi[p, 1])
            hz = max(hz, tri_hi[p, 2])
            cx = centroid[p, 0]
            cy = centroid[p, 1]
            cz = centroid[p, 2]
            clx = min(clx, cx)
            cly = min(cly, cy)
            clz = min(clz, cz)
            chx = max(chx, cx)
            chy = max(chy, cy)
            chz = max(chz, cz)
        node_lo[node, 0] = lx
        node_lo[node, 1] = ly
        node_lo[node, 2] = lz
        node_hi[node, 0] = hx
        node_hi[node, 1] = hy
        node_hi[node, 2] = hz

        if count == 1:
            node_offset[node] = start
            node_count[node] = 1
            continue

        # Bin the centroids along all three axes in one pass.
        c_lo = (clx, cly, clz)
        extent = (chx - clx, chy - cly, chz - clz)
        any_extent = False
        for a in range(3):
            if extent[a] > 0.0:
                bin_scale[a] = bin_count / extent[a]
                any_extent = True
            else:
                bin_scale[a] = 0.0
            for b in range(bin_count):
                bin_n[a, b] = 0
                for k in range(3):
                    bin_lo[a, b, k] = inf
                    bin_hi[a, b, k] = -inf

        best_cost = inf
        best_axis = -1
        best_bin = -1
        if any_extent:
            for i in range(start, end):
                p = prims[i]
                for a in range(3):
                    if bin_scale[a] == 0.0:
                        continue
                    b = int((centroid[p, a] - c_lo[a]) * bin_scale[a])
                    if b >= bin_count:
                        b = bin_count - 1
                    bin_n[a, b] += 1
                    for k in range(3):
                        if tri_lo[p, k] < bin_lo[a, b, k]:
                            bin_lo[a, b, k] = tri_lo[p, k]
                        if tri_hi[p, k] > bin_hi[a, b, k]:
                            bin_hi[a, b, k] = tri_hi[p, k]

            node_area = _surface_area(lx, ly, lz, hx, hy, hz)
            for a in range(3):
                if bin_scale[a] == 0.0:
                    continue
                # Sweep from the right: area and count of bins b .. bin_count-1.
                rlx = rly = rlz = inf
                rhx = rhy = rhz = -inf
                n_acc = 0
                for b in range(bin_count - 1, 0, -1):
                    if bin_n[a, b] > 0:
                        n_acc += bin_n[a, b]
                        rlx = min(rlx, bin_lo[a, b, 0])
                        rly = min(rly, bin_lo[a, b, 1])
                        rlz = min(rlz, bin_lo[a, b, 2])
                        rhx = max(rhx, bin_hi[a, b, 0])
                        rhy = max(rhy, bin_hi[a, b, 1])
                        rhz = max(rhz, bin_hi[a, b, 2])
                    right_n[b] = n_acc
                    right_area[b] = _surface_area(rlx, rly, rlz, rhx, rhy, rhz)
                # Sweep from the left: split between bin b and b + 1.
                llx = lly = llz = inf
                lhx = lhy = lhz = -inf
                n_acc = 0
                for b in range(bin_count - 1):
                    if bin_n[a, b] > 0:
                        n_acc += bin_n[a, b]
                        llx = min(llx, bin_lo[a, b, 0])
                        lly = min(lly, bin_lo[a, b, 1])
                        llz = min(llz, bin_lo[a, b, 2])
                        lhx = max(lhx, bin_hi[a, b, 0])
                        lhy = max(lhy, bin_hi[a, b, 1])
                        lhz = max(lhz, bin_hi[a, b, 2])
                    n_right = right_n[b + 1]
                    if n_acc == 0 or n_right == 0:
                        continue
                    left_area = _surface_area(llx, lly, llz, lhx, lhy, lhz)
                    cost = n_acc * left_area + n_right * right_area[b + 1]
                    if cost < best_cost:
                        best_cost = cost
                        best_axis = a
                        best_bin = b
            if best_axis >= 0:
                if node_area > 0.0:
                    best_cost = traversal_cost + intersection_cost * best_cost / node_area
                else:
                    best_cost = traversal_cost + intersection_cost * count

        leaf_cost = intersection_cost * count
        if count <= max_leaf_size and (best_axis < 0 or leaf_cost <= best_cost):
            node_offset[node] = start
            node_count[node] = count
            continue

        if best_axis >= 0:
            # Partition the slots: centroids in bins <= best_bin to the left.
            a = best_axis
            i = start
            j = end - 1
            while i <= j:
                b = int((centroid[prims[i], a] - c_lo[a]) * bin_scale[a])
                if b >= bin_count:
                    b = bin_count - 1
                if b <= best_bin:
                    i += 1
                else:
                    tmp = prims[i]
                    prims[i] = prims[j]
                    prims[j] = tmp
                    j -= 1
            mid = i
            split_axis = a
        else:
            # All centroids coincide: split by the object median.
            mid = start + count // 2
            split_axis = 0

        left = node_total
        node_total += 2
        node_offset[node] = left
        node_count[node] = 0
        node_axis[node] = split_axis
        stack_node[sp] = left + 1
        stack_start[sp] = mid
        stack_end[sp] = end
        stack_depth[sp] = depth + 1
        sp += 1
        stack_node[sp] = left
        stack_start[sp] = start
        stack_end[sp] = mid
        stack_depth[sp] = depth + 1
        sp += 1

    return node_lo, node_hi, node_offset, node_count, node_axis, node_total, max_depth


@dataclass(frozen=True)
class BVHStats:
    """Summary of a built BVH (see `BVH.stats`)."""

    node_count: int
    interior_count: int
    leaf_count: int
    depth: int  # edges on the longest root-to-leaf path
    leaf_size_histogram: dict[int, int]  # triangles per leaf -> number of leaves
    sah_cost: float  # expected cost per ray, in units of one intersection test
    triangle_count: int  # triangles in the scene
    degenerate_count: int  # scene triangles left out of the tree


@dataclass(frozen=True, eq=False)
class BVH:
    """A built BVH: the flat arrays described in the module docstring, plus its parameters."""

    nodes: np.ndarray
    node_axis: np.ndarray
    prim_order: np.ndarray
    triangles: np.ndarray
    scene_triangle_count: int
    depth: int
    bounds_margin: float  # scene units each box was widened by
    max_leaf_size: int
    bin_count: int
    traversal_cost: float
    intersection_cost: float

    @property
    def node_words(self) -> np.ndarray:
        """(N, 8) int32 view of the node records (words 6 and 7 are offset and count)."""
        return self.nodes.view(np.int32)

    @property
    def node_lo(self) -> np.ndarray:
        return self.nodes[:, 0:3]

    @property
    def node_hi(self) -> np.ndarray:
        return self.nodes[:, 3:6]

    @property
    def node_offset(self) -> np.ndarray:
        return self.node_words[:, NODE_OFFSET_WORD]

    @property
    def node_count(self) -> np.ndarray:
        return self.node_words[:, NODE_COUNT_WORD]

    @property
    def node_total(self) -> int:
        return int(self.nodes.shape[0])

    @property
    def slot_count(self) -> int:
        """Triangles in the tree (non-degenerate scene triangles)."""
        return int(self.prim_order.shape[0])

    @property
    def stack_depth(self) -> int:
        """Entries a per-ray (or per-stream) traversal stack needs: a depth-first walk that
        pushes one sibling per level holds at most ``depth`` entries; one more is spare."""
        return self.depth + 1

    def stats(self) -> BVHStats:
        """Node count, depth, leaf-size histogram and SAH cost of the tree."""
        leaves = self.node_count > 0
        sizes, counts = np.unique(self.node_count[leaves], return_counts=True)
        return BVHStats(
            node_count=self.node_total,
            interior_count=int((~leaves).sum()),
            leaf_count=int(leaves.sum()),
            depth=self.depth,
            leaf_size_histogram={int(s): int(c) for s, c in zip(sizes, counts, strict=True)},
            sah_cost=self.sah_cost(),
            triangle_count=self.scene_triangle_count,
            degenerate_count=self.scene_triangle_count - self.slot_count,
        )

    def sah_cost(self) -> float:
        """Expected cost of a random ray: sum over nodes of area/root-area times node cost.

        Interior nodes cost ``traversal_cost``; leaves ``intersection_cost`` per triangle.
        """
        if self.node_total == 0:
            return 0.0
        extent = (self.node_hi.astype(np.float64) - self.node_lo.astype(np.float64)).clip(0.0)
        area = 2.0 * (
            extent[:, 0] * extent[:, 1] + extent[:, 1] * extent[:, 2] + extent[:, 2] * extent[:, 0]
        )
        if area[0] <= 0.0:
            return float(self.intersection_cost * self.slot_count)
        cost = np.where(
            self.node_count > 0,
            self.intersection_cost * self.node_count,
            self.traversal_cost,
        )
        return float((area * cost).sum() / area[0])


def _round_outward_float32(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo32 = lo.astype(np.float32)
    hi32 = hi.astype(np.float32)
    lo32 = np.where(lo32.astype(np.float64) > lo, np.nextafter(lo32, np.float32(-np.inf)), lo32)
    hi32 = np.where(hi32.astype(np.float64) < hi, np.nextafter(hi32, np.float32(np.inf)), hi32)
    return lo32, hi32


def _sibling_aligned_nodes(node_total: int) -> np.ndarray:
    """Zeroed (N, 8) float32 node records placed so that each sibling pair (2k+1, 2k+2) fills
    one 64-byte cache line (node 0 starts 32 bytes past a line boundary), as in the address map.
    """
    record_floats = 8
    line_floats = 16
    buffer = np.zeros((node_total + 2) * record_floats + line_floats, np.float32)
    misalignment = (buffer.ctypes.data + 32) % 64
    start = ((64 - misalignment) % 64) // 4
    flat = buffer[start : start + node_total * record_floats]
    return flat.reshape(node_total, record_floats)


def build_bvh(
    triangles: np.ndarray,
    max_leaf_size: int = DEFAULT_LEAF_SIZE,
    bin_count: int = 16,
    traversal_cost: float = 1.0,
    intersection_cost: float = 1.0,
) -> BVH:
    """Build a binned-SAH BVH over (T, 3, 3) float64 triangles (scene units).

    ``max_leaf_size``: most triangles in one leaf (>= 1). ``bin_count``: SAH bins per axis (>= 2).
    ``traversal_cost`` and ``intersection_cost``: SAH costs of one box test and one triangle test.
    """
    if max_leaf_size < 1:
        raise ValueError(f"max_leaf_size must be >= 1, got {max_leaf_size}")
    if bin_count < 2:
        raise ValueError(f"bin_count must be >= 2, got {bin_count}")
    if not (traversal_cost >= 0.0 and intersection_cost > 0.0):
        raise ValueError("traversal_cost must be >= 0 and intersection_cost > 0")
    triangles = np.ascontiguousarray(triangles, dtype=np.float64)
    if triangles.ndim != 3 or triangles.shape[1:] != (3, 3):
        raise ValueError(f"triangles must have shape (T, 3, 3), got {triangles.shape}")

    valid = np.flatnonzero(~degenerate_triangles(triangles)).astype(np.int64)
    tri_lo = triangles.min(axis=1)
    tri_hi = triangles.max(axis=1)
    centroid = 0.5 * (tri_lo + tri_hi)
    finite_coords = triangles[valid]
    largest = float(np.abs(finite_coords).max()) if valid.size else 0.0
    margin = float(np.spacing(np.float32(largest)))

    if valid.size == 0:
        node_lo = np.empty((0, 3), np.float32)
        node_hi = np.empty((0, 3), np.float32)
        offsets = np.empty(0, np.int32)
        counts = np.empty(0, np.int32)
        axes = np.empty(0, np.int8)
        depth = 0
    else:
        prims = valid.copy()
        lo64, hi64, offsets, counts, axes, node_total, depth = _build_kernel(
            tri_lo,
            tri_hi,
            centroid,
            prims,
            int(max_leaf_size),
            int(bin_count),
            float(traversal_cost),
            float(intersection_cost),
        )
        node_lo, node_hi = _round_outward_float32(
            lo64[:node_total] - margin, hi64[:node_total] + margin
        )
        offsets = offsets[:node_total].copy()
        counts = counts[:node_total].copy()
        axes = axes[:node_total].copy()
        valid = prims
    nodes = _sibling_aligned_nodes(node_lo.shape[0])
    nodes[:, 0:3] = node_lo
    nodes[:, 3:6] = node_hi
    words = nodes.view(np.int32)
    words[:, NODE_OFFSET_WORD] = offsets
    words[:, NODE_COUNT_WORD] = counts
    return BVH(
        nodes=nodes,
        node_axis=axes,
        prim_order=valid,
        triangles=np.ascontiguousarray(triangles[valid]),
        scene_triangle_count=int(triangles.shape[0]),
        depth=int(depth),
        bounds_margin=margin,
        max_leaf_size=int(max_leaf_size),
        bin_count=int(bin_count),
        traversal_cost=float(traversal_cost),
        intersection_cost=float(intersection_cost),
    )


__all__ = [
    "BVH",
    "DEGENERATE_RELATIVE_AREA",
    "NODE_COUNT_WORD",
    "NODE_OFFSET_WORD",
    "BVHStats",
    "build_bvh",
    "degenerate_triangles",
]
