"""Triangle-soup geometry: transforms, areas and tessellated primitive shapes.

Every function returns float64 triangles of shape (T, 3, 3) (triangle, vertex, xyz) whose
geometric normal ``cross(v1 - v0, v2 - v0)`` points outward (counter-clockwise seen from outside),
unless its docstring says otherwise. Everything is whole-array numpy and deterministic.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

ArrayLike3 = Sequence[float] | np.ndarray


#: Largest coordinate magnitude in a scene. The BVH keeps its boxes as float32 (largest
#: 3.4e38) and squares extents for surface areas, so 1e18 keeps every square finite.
MAX_COORDINATE = 1e18


def coordinate_problem(triangles: np.ndarray) -> str | None:
    """None if every vertex is finite and within `MAX_COORDINATE`, else the reason."""
    if triangles.size == 0:
        return None
    if not np.isfinite(triangles).all():
        return "a vertex coordinate overflows to infinity or NaN"
    largest = float(np.abs(triangles).max())
    if largest > MAX_COORDINATE:
        return (
            f"a vertex coordinate is {largest:.3g}, beyond +-{MAX_COORDINATE:g} (the BVH's "
            "float32 boxes square their extents)"
        )
    return None


def as_vec3(value: ArrayLike3) -> np.ndarray:
    """A float64 3-vector from any 3-sequence."""
    vector = np.asarray(value, dtype=np.float64).reshape(3)
    return vector


def rotation_matrix_deg(rotate_deg: ArrayLike3) -> np.ndarray:
    """Rotation about X, then Y, then Z (angles in degrees, right-handed): ``Rz @ Ry @ Rx``."""
    ax, ay, az = np.radians(as_vec3(rotate_deg))
    cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
    ry = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    return rz @ ry @ rx


def transform_triangles(
    triangles: np.ndarray,
    scale: float | ArrayLike3 = 1.0,
    rotate_deg: ArrayLike3 = (0.0, 0.0, 0.0),
    translate: ArrayLike3 = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """Scale (about the origin), then rotate X, Y, Z (degrees), then translate.

    Positive scales only, so winding (and hence which side is the front) is preserved.
    """
    scale_vector = np.broadcast_to(np.asarray(scale, dtype=np.float64), (3,))
    matrix = rotation_matrix_deg(rotate_deg) * scale_vector[np.newaxis, :]
    moved = triangles @ matrix.T + as_vec3(translate)
    return np.ascontiguousarray(moved, dtype=np.float64)


def triangle_normals(triangles: np.ndarray) -> np.ndarray:
    """Unnormalised geometric normals ``cross(v1 - v0, v2 - v0)``, shape (T, 3)."""
    return np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])


def triangle_areas(triangles: np.ndarray) -> np.ndarray:
    """Area of each triangle (scene units squared), shape (T,); zero for degenerate ones."""
    return 0.5 * np.linalg.norm(triangle_normals(triangles), axis=1)


def quad_triangles(corner: ArrayLike3, edge_u: ArrayLike3, edge_v: ArrayLike3) -> np.ndarray:
    """The parallelogram ``corner + a*edge_u + b*edge_v`` (a, b in [0, 1]) as 2 triangles.

    Both geometric normals point along ``cross(edge_u, edge_v)``.
    """
    p0 = as_vec3(corner)
    u, v = as_vec3(edge_u), as_vec3(edge_v)
    p1, p2, p3 = p0 + u, p0 + u + v, p0 + v
    return np.array([[p0, p1, p2], [p0, p2, p3]], dtype=np.float64)


def box_triangles(lo: ArrayLike3, hi: ArrayLike3) -> np.ndarray:
    """The axis-aligned box [lo, hi] as 12 outward-facing triangles (2 per face)."""
    lo3, hi3 = as_vec3(lo), as_vec3(hi)
    dx, dy, dz = np.diag(hi3 - lo3)
    faces = [
        quad_triangles(lo3, dy, dx),  # z = lo (normal -z)
        quad_triangles(lo3 + dz, dx, dy),  # z = hi (normal +z)
        quad_triangles(lo3, dz, dy),  # x = lo (normal -x)
        quad_triangles(lo3 + dx, dy, dz),  # x = hi (normal +x)
        quad_triangles(lo3, dx, dz),  # y = lo (normal -y)
        quad_triangles(lo3 + dy, dz, dx),  # y = hi (normal +y)
    ]
    return np.concatenate(faces)


def grid_triangles(points: np.ndarray, wrap_u: bool = False) -> np.ndarray:
    """Triangulate a parametric grid ``points[i, j]`` (shape (nu, nv, 3)) into quads, 2 each.

    Quad (i, j) is split into (P[i,j], P[i+1,j], P[i+1,j+1]) and (P[i,j], P[i+1,j+1], P[i,j+1]),
    so the normal points along ``dP/du x dP/dv``. With ``wrap_u`` the last row joins the first
    (closed surfaces of revolution). Quads are emitted row by row (i outer, j inner).
    """
    if wrap_u:
        points = np.concatenate([points, points[:1]], axis=0)
    a = points[:-1, :-1]
    b = points[1:, :-1]
    c = points[1:, 1:]
    d = points[:-1, 1:]
    first = np.stack([a, b, c], axis=-2)
    second = np.stack([a, c, d], axis=-2)
    pair = np.stack([first, second], axis=2)  # (nu-1, nv-1, 2, 3, 3)
    return np.ascontiguousarray(pair.reshape(-1, 3, 3), dtype=np.float64)


def revolve_points(radius: np.ndarray, height: np.ndarray, segments: int) -> np.ndarray:
    """Grid of a surface of revolution about +y: ``points[k, j]`` at angle k and profile point j.

    The angle runs clockwise seen from +y (x towards -z), so a profile listed bottom to top
    gives outward normals with `grid_triangles(..., wrap_u=True)`. Radius may be (J,) or
    (segments, J) (for a carved, angle-dependent surface).
    """
    theta = np.arange(segments) * (2.0 * np.pi / segments)
    radius_grid = np.broadcast_to(radius, (segments, np.shape(height)[-1]))
    height_grid = np.broadcast_to(height, (segments, np.shape(height)[-1]))
    x = radius_grid * np.cos(theta)[:, np.newaxis]
    z = -radius_grid * np.sin(theta)[:, np.newaxis]
    return np.stack([x, height_grid, z], axis=-1)


def lathe_triangles(radius: np.ndarray, height: np.ndarray, segments: int) -> np.ndarray:
    """A surface of revolution about +y from a profile listed bottom to top (outward normals).

    ``2 * segments * (len(profile) - 1)`` triangles; a zero radius gives degenerate triangles at
    the pole, which are kept on purpose (real meshes have them).
    """
    return grid_triangles(revolve_points(radius, height, segments), wrap_u=True)


def disk_triangles(center: ArrayLike3, radius: float, segments: int, facing_up: bool) -> np.ndarray:
    """A horizontal disk (normal +y if ``facing_up`` else -y) as a fan of ``segments`` triangles."""
    c = as_vec3(center)
    theta = np.arange(segments + 1) * (2.0 * np.pi / segments)
    rim = np.stack([radius * np.cos(theta), np.zeros_like(theta), -radius * np.sin(theta)], -1)
    rim = rim + c
    hub = np.broadcast_to(c, (segments, 3))
    if facing_up:
        return np.stack([hub, rim[:-1], rim[1:]], axis=1).astype(np.float64)
    return np.stack([hub, rim[1:], rim[:-1]], axis=1).astype(np.float64)


def cylinder_triangles(radius: float, y0: float, y1: float, segments: int) -> np.ndarray:
    """A closed cylinder about +y from y0 to y1: side, then bottom and top caps (4*segments)."""
    side = lathe_triangles(np.array([radius, radius]), np.array([y0, y1]), segments)
    bottom = disk_triangles((0.0, y0, 0.0), radius, segments, facing_up=False)
    top = disk_triangles((0.0, y1, 0.0), radius, segments, facing_up=True)
    return np.concatenate([side, bottom, top])


def icosphere_mesh(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    """A unit icosphere: (vertices (V, 3), faces (20 * 4**subdivisions, 3)), outward CCW faces.

    Each subdivision splits every triangle into four at its edge midpoints, shared between
    neighbours (so the sphere is watertight), and projects the new vertices onto the sphere.
    """
    t = (1.0 + 5.0**0.5) / 2.0
    vertices = np.array(
        [
            [-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0],
            [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
            [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1],
        ],
        dtype=np.float64,
    )  # fmt: skip
    faces = np.array(
        [
            [0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
            [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
            [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
            [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1],
        ],
        dtype=np.int64,
    )  # fmt: skip
    vertices /= np.linalg.norm(vertices, axis=1, keepdims=True)
    for _ in range(subdivisions):
        edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
        edges.sort(axis=1)
        unique_edges, inverse = np.unique(edges, axis=0, return_inverse=True)
        midpoints = vertices[unique_edges].mean(axis=1)
        midpoints /= np.linalg.norm(midpoints, axis=1, keepdims=True)
        mid = inverse.reshape(3, -1) + len(vertices)  # (3, F): ids of edges 01, 12, 20
        vertices = np.concatenate([vertices, midpoints])
        a, b, c = faces[:, 0], faces[:, 1], faces[:, 2]
        m01, m12, m20 = mid
        faces = np.stack(
            [
                np.stack([a, m01, m20], axis=1),
                np.stack([m01, b, m12], axis=1),
                np.stack([m20, m12, c], axis=1),
                np.stack([m01, m12, m20], axis=1),
            ],
            axis=1,
        ).reshape(-1, 3)
    return vertices, faces


def sphere_triangles(center: ArrayLike3, radius: float, subdivisions: int) -> np.ndarray:
    """A tessellated sphere: ``20 * 4**subdivisions`` outward-facing triangles."""
    vertices, faces = icosphere_mesh(subdivisions)
    return np.ascontiguousarray(vertices[faces] * radius + as_vec3(center))


def _strip_triangles(
    bottom_start: np.ndarray, bottom_end: np.ndarray, top_start: np.ndarray, top_end: np.ndarray,
    bottom_points: int, top_points: int,
) -> np.ndarray:  # fmt: skip
    """Tile the quad between two parallel segments with ``bottom_points + top_points - 2``
    triangles, zipping the two rows of evenly spaced points in order of their position."""
    bottom_s = np.linspace(0.0, 1.0, bottom_points)
    top_s = np.linspace(0.0, 1.0, top_points)
    bottom = bottom_start + bottom_s[:, np.newaxis] * (bottom_end - bottom_start)
    top = top_start + top_s[:, np.newaxis] * (top_end - top_start)
    # Merge the interior advances of both rows by position; each advance makes one triangle.
    advances = np.concatenate([bottom_s[1:], top_s[1:]])
    is_bottom = np.concatenate([np.ones(bottom_points - 1, bool), np.zeros(top_points - 1, bool)])
    order = np.lexsort((~is_bottom, advances))
    is_bottom = is_bottom[order]
    bottom_index = np.concatenate([[0], np.cumsum(is_bottom)])
    top_index = np.concatenate([[0], np.cumsum(~is_bottom)])
    triangles = np.empty((len(is_bottom), 3, 3))
    i0, j0 = bottom_index[:-1], top_index[:-1]
    i1, j1 = bottom_index[1:], top_index[1:]
    # bottom advance: (b[i], b[i+1], t[j]); top advance: (b[i], t[j+1], t[j]).
    triangles[:, 0] = bottom[i0]
    triangles[:, 1] = np.where(is_bottom[:, np.newaxis], bottom[i1], top[j1])
    triangles[:, 2] = top[j0]
    return triangles


def tessellated_parallelogram(
    corner: ArrayLike3, edge_u: ArrayLike3, edge_v: ArrayLike3, triangle_count: int
) -> np.ndarray:
    """The parallelogram of `quad_triangles` tiled by exactly ``triangle_count`` (>= 2)
    triangles in nearly square cells, all facing ``cross(edge_u, edge_v)``.

    Used where a scene needs a surface of a given tessellation density (a floor, a rug).
    """
    if triangle_count < 2:
        raise ValueError(f"triangle_count must be >= 2, got {triangle_count}")
    p0, u, v = as_vec3(corner), as_vec3(edge_u), as_vec3(edge_v)
    aspect = float(np.linalg.norm(v)) / max(float(np.linalg.norm(u)), 1e-300)
    rows = int(max(1, min(triangle_count // 2, round((triangle_count / 2 * aspect) ** 0.5))))
    per_row = np.full(rows, triangle_count // rows)
    per_row[: triangle_count % rows] += 1
    strips = []
    for row, count in enumerate(per_row):
        bottom_points = (int(count) + 2) // 2
        top_points = int(count) + 2 - bottom_points
        lo, hi = row / rows, (row + 1) / rows
        strips.append(
            _strip_triangles(
                p0 + lo * v, p0 + lo * v + u, p0 + hi * v, p0 + hi * v + u,
                bottom_points, top_points,
            )
        )  # fmt: skip
    return np.ascontiguousarray(np.concatenate(strips), dtype=np.float64)
