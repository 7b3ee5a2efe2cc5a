"""Scalar kernels: agreement with the vectorised/numba kernels and independent references,
traced runs equal plain runs, hand-counted op mixes, and the catalogue's outcome accounting."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from components import kernel_catalogue as kc
from workloads import scalar_kernels as sk
from workloads.op_counting import KernelMemory, Trace

coordinate = st.floats(-10.0, 10.0, allow_nan=False)
vec3 = st.tuples(coordinate, coordinate, coordinate)


def _ray_memory(origin, direction, t_min, t_max, **extra):
    direction = np.asarray(direction, dtype=float)
    with np.errstate(divide="ignore", over="ignore"):
        inv = 1.0 / direction
    arrays = {
        "stream.ray_id": np.array([0]),
        "ray.origin": np.array([origin], dtype=float),
        "ray.direction": direction.reshape(1, 3),
        "ray.inv_direction": inv.reshape(1, 3),
        "ray.t_min": np.array([t_min]),
        "ray.hit": np.array([[t_max, -1.0, 0.0, 0.0]]),
    }
    arrays.update(extra)
    return arrays


def _numpy_slab(box, origin, direction, t_min, t_max):
    """Independent slab test: entry t or inf (min/max formulation, no NaN cases)."""
    lo, hi = np.asarray(box[:3]), np.asarray(box[3:])
    inv = 1.0 / np.asarray(direction)
    t0, t1 = (lo - origin) * inv, (hi - origin) * inv
    enter = max(t_min, *np.minimum(t0, t1))
    leave = min(t_max, *np.maximum(t0, t1))
    return enter if enter <= leave else math.inf


@settings(derandomize=True, max_examples=300, deadline=None)
@given(vec3, vec3, vec3, vec3, st.floats(0.0, 1.0), st.floats(1.0, 50.0))
def test_box_test_matches_numba_kernel_and_numpy_reference(o, d, c0, c1, t_min, t_max):
    from workloads.ray_queries import ray_box_entry

    assume(all(abs(x) > 1e-3 for x in d))
    box = [min(a, b) for a, b in zip(c0, c1, strict=True)] + [
        max(a, b) for a, b in zip(c0, c1, strict=True)
    ]
    arrays = _ray_memory(o, d, t_min, t_max, **{"node.box": np.array([box])})
    mem = KernelMemory(arrays)
    outcome = sk.box_test(mem, 0, 0)
    inv = 1.0 / np.asarray(d)
    nodes = np.zeros((1, 8))
    nodes[0, :6] = box
    numba_entry = ray_box_entry(nodes, 0, *o, *inv, t_min, t_max)
    assert (outcome == "hit") == (numba_entry != math.inf)
    assert mem.results["entry_t"] == numba_entry  # same arithmetic: bit-identical
    reference = _numpy_slab(box, np.asarray(o), d, t_min, t_max)
    if reference != math.inf and numba_entry != math.inf:
        assert numba_entry == pytest.approx(reference, rel=1e-12, abs=1e-12)
    elif (reference == math.inf) != (numba_entry == math.inf):
        # Only the conservative exit scaling (1 + 2 gamma(3)) may turn a graze into a hit.
        t0 = (np.asarray(box[:3]) - o) * inv
        t1 = (np.asarray(box[3:]) - o) * inv
        enter = max(t_min, *np.minimum(t0, t1))
        leave = min(t_max, *np.maximum(t0, t1))
        assert enter - leave <= 1e-12 * max(1.0, abs(enter))


def _moller_trumbore(v0, v1, v2, o, d):
    """Independent reference: (t, u, v) of the ray's plane hit, or None if outside/parallel."""
    e1, e2 = v1 - v0, v2 - v0
    p = np.cross(d, e2)
    det = e1 @ p
    if abs(det) < 1e-14:
        return None
    s = o - v0
    u = (s @ p) / det
    q = np.cross(s, e1)
    v = (d @ q) / det
    if u < 0 or v < 0 or u + v > 1:
        return None
    return (e2 @ q) / det, u, v


def _woop(tri, o, d, t_min, t_max):
    from workloads.ray_queries import watertight_hit, watertight_setup

    kx, ky, kz, sx, sy, sz = watertight_setup(*d)
    return watertight_hit(
        tri.reshape(1, 3, 3), 0, o[kx], o[ky], o[kz], kx, ky, kz, sx, sy, sz, t_min, t_max
    )


@settings(derandomize=True, max_examples=300, deadline=None)
@given(vec3, vec3, vec3, vec3, vec3, st.floats(0.0, 0.5), st.floats(0.5, 100.0))
def test_triangle_test_matches_numba_watertight_and_moller_trumbore(o, d, a, b, c, t_min, t_max):
    o, d = np.asarray(o), np.asarray(d)
    assume(np.linalg.norm(d) > 1e-2)
    tri = np.array([a, b, c], dtype=float)
    assume(np.linalg.norm(np.cross(tri[1] - tri[0], tri[2] - tri[0])) > 1e-3)
    arrays = _ray_memory(o, d, t_min, t_max, **{"tri.vertices": tri.reshape(1, 9)})
    outcome = sk.triangle_test(KernelMemory(arrays), 0, 0, 7)
    t_numba, u_numba, v_numba = _woop(tri, o, d, t_min, t_max)
    t_scalar, prim, u, v = arrays["ray.hit"][0]
    t_found = t_scalar if outcome == "hit" else t_numba
    # The scaled test (before the division) and numba's test (after it) round differently
    # only for a t at the interval's ends.
    near_limit = t_found != math.inf and min(abs(t_found - t_min), abs(t_found - t_max)) < 1e-9
    if not near_limit:
        assert (outcome == "hit") == (t_numba != math.inf)
    if outcome == "hit" and t_numba != math.inf:
        assert prim == 7.0
        assert t_scalar == pytest.approx(t_numba, rel=1e-12, abs=1e-12)
        assert (u, v) == pytest.approx((u_numba, v_numba), rel=1e-12, abs=1e-12)
    if outcome == "miss":
        assert tuple(arrays["ray.hit"][0]) == (t_max, -1.0, 0.0, 0.0)  # nothing scattered
    reference = _moller_trumbore(tri[0], tri[1], tri[2], o, d)
    if reference is not None:
        t_ref, u_ref, v_ref = reference
        clear = (
            min(u_ref, v_ref, 1 - u_ref - v_ref) > 1e-6
            and min(abs(t_ref - t_min), abs(t_ref - t_max)) > 1e-6
        )
        if clear:
            assert (outcome == "hit") == (t_min <= t_ref <= t_max)
            if outcome == "hit":
                assert t_scalar == pytest.approx(t_ref, rel=1e-7, abs=1e-9)
                assert (u, v) == pytest.approx((u_ref, v_ref), abs=1e-7)


def test_triangle_hand_example():
    # Ray down -z from (0.25, 0.25, 1) onto the unit right triangle in z = 0: t = 1,
    # barycentrics u = v = 0.25.
    tri = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    arrays = _ray_memory(
        (0.25, 0.25, 1.0), (0.0, 0.0, -1.0), 0.0, 10.0, **{"tri.vertices": tri.reshape(1, 9)}
    )
    assert sk.triangle_test(KernelMemory(arrays), 0, 0, 3) == "hit"
    assert tuple(arrays["ray.hit"][0]) == pytest.approx((1.0, 3.0, 0.25, 0.25))
    # A t_max shorter than the hit leaves the record alone.
    arrays = _ray_memory(
        (0.25, 0.25, 1.0), (0.0, 0.0, -1.0), 0.0, 0.5, **{"tri.vertices": tri.reshape(1, 9)}
    )
    assert sk.triangle_test(KernelMemory(arrays), 0, 0, 3) == "miss"


def test_box_and_triangle_op_counts_by_hand():
    """Per-element counts, worked by hand from the kernels' code (setup phase excluded)."""
    box = kc.op_mix_by_outcome("box_test")["hit"]
    # Per axis: 1 compare (sign of 1/d), 2 selects, 2 sub, 3 mul (near, far, exit scale),
    # max and min (compare + select each); then 1 compare for the hit. Loads: ray id; gathers:
    # origin 3, 1/d 3, t_min, t_max. The partition stores the ray id into the output list.
    assert box == {
        "load": 1,
        "store": 1,
        "add_sub": 6,
        "mul": 9,
        "reciprocal": 0,
        "sqrt": 0,
        "compare": 10,
        "bitmask": 12,
        "scatter_gather": 8,
        "partition": 1,
    }
    assert kc.setup_ops("box_test")["load"] == 6
    tri = kc.op_mix_by_outcome("triangle_test")["hit"]
    # bitmask: |d| 3, kz masks 3, permute d 6 + swap 2, permute A B C 3 x 8, edge-sign ors 4,
    # inside and/not 2, xor sign 1, |det| 1, range and 1, hit ands 2 = 49.
    # compare: kz 3, swap 1, edge signs 6, det != 0 1, range 2 = 13. reciprocal: 1/d_kz, 1/det.
    # add_sub: A B C - o 9, shear 6, edges 3, det 2, T 2 = 22. mul: shear consts 2, shear 6,
    # edges 6, T 4, range 2, t u v 3 = 23. scatter_gather: gathers 8 + scatter t prim u v 4.
    assert tri == {
        "load": 1,
        "store": 1,
        "add_sub": 22,
        "mul": 23,
        "reciprocal": 2,
        "sqrt": 0,
        "compare": 13,
        "bitmask": 49,
        "scatter_gather": 12,
        "partition": 1,
    }
    assert kc.op_mix_by_outcome("triangle_test")["miss"] == tri  # masked scatter still issues


# -- shading sub-stages against the vectorised materials ----------------------------------------


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


unit_vec = (
    st.tuples(coordinate, coordinate, coordinate)
    .filter(lambda v: np.linalg.norm(v) > 1e-2)
    .map(_unit)
)
uniform = st.floats(0.0, 1.0, exclude_max=True)


@settings(derandomize=True, max_examples=200, deadline=None)
@given(unit_vec, unit_vec, uniform, uniform)
def test_lambert_sample_matches_materials(wo, n, u0, u1):
    from workloads.materials import lambert

    albedo = (0.7, 0.5, 0.3)
    wi, weight = sk.lambert_sample(tuple(wo), tuple(n), u0, u1, albedo)
    ref = lambert.sample(wo[None], n[None], np.array([0.5]), np.array([[u0, u1]]), albedo)
    assert wi == pytest.approx(tuple(ref.wi[0]), abs=1e-9)
    assert weight == pytest.approx(tuple(ref.weight[0]))


@settings(derandomize=True, max_examples=200, deadline=None)
@given(unit_vec, unit_vec, uniform, st.floats(1.05, 2.5))
def test_dielectric_sample_matches_materials(wo, n, u_lobe, ior):
    from workloads.materials import dielectric

    assume(abs(wo @ n) > 1e-6)
    wi, weight, reflected = sk.dielectric_sample(tuple(wo), tuple(n), u_lobe, ior, 1.0 / ior)
    ref = dielectric.sample(wo[None], n[None], np.array([u_lobe]), np.zeros((1, 2)), ior)
    fresnel = dielectric.reflect_probability(wo[None], n[None], ior)[0]
    assume(abs(u_lobe - fresnel) > 1e-9)  # the lobe choice itself is not at a rounding edge
    assert reflected == bool(ref.lobe[0] & 1)
    assert wi == pytest.approx(tuple(ref.wi[0]), abs=1e-12)
    assert weight == pytest.approx(ref.weight[0, 0], rel=1e-12)


@settings(derandomize=True, max_examples=200, deadline=None)
@given(unit_vec, unit_vec, uniform, uniform, uniform, st.sampled_from([1.0, 10.0, 100.0]))
def test_coupled_sample_matches_materials(wo, n, u_lobe, u0, u1, exponent):
    from workloads.materials import coupled

    diffuse, specular = (0.4, 0.3, 0.2), (0.3, 0.3, 0.35)
    # Away from grazing wo, where 1/cos θo amplifies the polynomial sin/cos error (~1e-11)
    # (and where materials.coupled.sample divides by zero).
    assume(abs(wo @ n) > 1e-3)
    k = sk.coupled_constants(diffuse, specular, exponent)
    wi, weight, _, valid = sk.coupled_sample(tuple(wo), tuple(n), u_lobe, u0, u1, k)
    ref = coupled.sample(
        wo[None], n[None], np.array([u_lobe]), np.array([[u0, u1]]), diffuse, specular, exponent
    )
    p_spec = coupled.specular_probability(wo[None], n[None], diffuse, specular)[0]
    assume(abs(u_lobe - p_spec) > 1e-9)
    ref_valid = ref.pdf[0] > 0.0
    cos_i = float(np.asarray(wi, dtype=float) @ n)
    assume(abs(cos_i) > 1e-6)  # validity (wi above the surface) not at a rounding edge
    assert valid == ref_valid
    if valid:
        assert wi == pytest.approx(tuple(ref.wi[0]), abs=1e-7)
        assert weight == pytest.approx(tuple(ref.weight[0]), rel=1e-6, abs=1e-9)


# -- whole kernels --------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(kc.KERNELS))
def test_traced_run_computes_what_the_plain_run_computes(name):
    spec = kc.kernel_spec(name)
    plain_arrays = kc.example_arrays(64, seed=3)
    traced_arrays = kc.example_arrays(64, seed=3)
    plain_outcomes = [spec.run(KernelMemory(plain_arrays), i) for i in range(64)]
    traced_outcomes = [spec.run(KernelMemory(traced_arrays, Trace()), i) for i in range(64)]
    assert plain_outcomes == traced_outcomes
    for key in plain_arrays:
        np.testing.assert_array_equal(plain_arrays[key], traced_arrays[key], err_msg=key)


EXPECTED_OUTCOMES = {
    "box_test": {"hit", "miss"},
    "triangle_test": {"hit", "miss"},
    "shadow": {"inactive", "occluded", "unoccluded"},
    "miss": {"inactive", "miss"},
    "light_hit": {"inactive", "seen", "not_seen"},
    "lambert_direct": {"inactive", "shadow_ray", "invalid"},
    "lambert_indirect": {"inactive", "continue"},
    "dielectric": {"inactive", "reflect", "refract"},
    "coupled": {"inactive", "specular", "diffuse", "specular_absorbed"},
}
#: Paths that exist but that the example inputs need not reach.
RARE_OUTCOMES = {"coupled": {"diffuse_absorbed"}}


@pytest.mark.parametrize("name", list(kc.KERNELS))
def test_every_outcome_occurs_and_ops_depend_only_on_the_path(name):
    # outcome_traces raises if two elements with one outcome recorded different traces.
    found = set(kc.outcomes(name))
    assert (
        EXPECTED_OUTCOMES[name] <= found <= EXPECTED_OUTCOMES[name] | RARE_OUTCOMES.get(name, set())
    )
    mixes = kc.op_mix_by_outcome(name)
    spec = kc.kernel_spec(name)
    # The filter test and partition are the same ops whatever happens afterwards.
    tests = {o: t.counts("test") for o, t in kc.outcome_traces(name).items()}
    assert len({tuple(c.values()) for c in tests.values()}) == 1
    for counts in mixes.values():
        assert counts["partition"] == 1
    if "shade" in spec.phases:
        assert sum(mixes["inactive"].values()) < min(
            sum(c.values()) for o, c in mixes.items() if o != "inactive"
        )


def test_union_dag_keeps_the_common_prefix_once():
    # One path: the union is that path.
    for name in kc.KERNELS:
        first = kc.outcomes(name)[0]
        assert len(kc.union_dag(name, [first])) == len(kc.kernel_dag(name, first))
    # Reflect and refract share everything up to the lobe choice.
    reflect = kc.kernel_dag("dielectric", "reflect")
    refract = kc.kernel_dag("dielectric", "refract")
    union = kc.union_dag("dielectric", ["reflect", "refract"])
    assert max(len(reflect), len(refract)) < len(union) < len(reflect) + len(refract)
    ids = {n.id for n in union}
    assert all(p in ids and p < n.id for n in union for p in (*n.preds, *n.address_preds))
    # The inactive path is a prefix of every active one: it adds nothing.
    assert len(kc.union_dag("shadow")) == len(kc.kernel_dag("shadow", "unoccluded"))


def test_step_cycles_count_groups_per_phase():
    one = kc.step_cycles("box_test", 12, 5, 12)
    two = kc.step_cycles("box_test", 24, 5, 12)
    schedule = kc.union_schedule("box_test")
    assert (
        two - one
        == schedule.phase("test").initiation_interval
        + schedule.phase("partition").initiation_interval
    )
    assert kc.step_cycles("box_test", 0, 0, 12) == 0
    with pytest.raises(ValueError):
        kc.step_cycles("box_test", 3, 4, 12)
    # More active rays, more shading groups.
    assert kc.step_cycles("dielectric", 48, 48, 12) > kc.step_cycles("dielectric", 48, 12, 12)


def test_step_op_counts():
    box = kc.step_op_counts("box_test", 100, 30)
    per_element = kc.op_mix_by_outcome("box_test")["hit"]
    for category, count in per_element.items():
        assert box[category] == 100 * count + kc.setup_ops("box_test")[category]
    # A shading step: test and partition for every element, shade for the active ones.
    useful = kc.step_op_counts("dielectric", 10, 4, {"reflect": 1, "refract": 3})
    inactive = kc.op_mix_by_outcome("dielectric")["inactive"]
    reflect = kc.op_mix_by_outcome("dielectric")["reflect"]
    refract = kc.op_mix_by_outcome("dielectric")["refract"]
    setup = kc.setup_ops("dielectric")
    for c in useful:
        shade_reflect = reflect[c] - inactive[c]
        shade_refract = refract[c] - inactive[c]
        expected = setup[c] + 10 * inactive[c] + 4 * (0.25 * shade_reflect + 0.75 * shade_refract)
        assert useful[c] == pytest.approx(expected)
    masked = kc.step_op_counts("dielectric", 10, 4)  # every path issued
    assert sum(masked.values()) > sum(useful.values())
    assert kc.step_op_counts("miss", 0, 0) == dict.fromkeys(kc.CATEGORIES, 0.0)


def test_op_mix_weights_outcomes_and_spreads_setup():
    hit = kc.op_mix_by_outcome("shadow")["unoccluded"]
    blocked = kc.op_mix_by_outcome("shadow")["occluded"]
    mix = kc.op_mix("shadow", {"unoccluded": 3, "occluded": 1})
    for c in hit:
        assert mix[c] == pytest.approx(0.75 * hit[c] + 0.25 * blocked[c])
    with_setup = kc.op_mix("box_test", {"hit": 1.0}, elements_per_step=12)
    assert with_setup["load"] == pytest.approx(1 + 6 / 12)
    with pytest.raises(ValueError):
        kc.op_mix("shadow")  # several outcomes: fractions required
    with pytest.raises(KeyError):
        kc.op_mix("shadow", {"bogus": 1.0})
    with pytest.raises(KeyError):
        kc.kernel_spec("bogus")


def test_shading_kernels_do_what_they_say():
    arrays = kc.example_arrays(128, seed=1)
    before = arrays["frame.radiance"].copy()
    mem = KernelMemory(arrays)
    for i in range(128):
        ray = arrays["stream.ray_id"][i]
        pixel = arrays["ray.pixel"][ray]
        start = arrays["frame.radiance"][pixel].copy()
        outcome = sk.miss(mem, i, i)
        if outcome == "miss":
            added = arrays["frame.radiance"][pixel] - start
            expected = arrays["ray.throughput"][ray] * arrays["scene.background"][0]
            np.testing.assert_allclose(added, expected, rtol=1e-12)
    assert not np.array_equal(before, arrays["frame.radiance"])
    # New rays: unit directions with matching inverse directions.
    for i in range(128):
        if sk.dielectric(mem, i, i, kc.DIELECTRIC, i) in ("reflect", "refract"):
            d = arrays["out.direction"][i]
            assert np.linalg.norm(d) == pytest.approx(1.0, abs=1e-9)
            np.testing.assert_allclose(arrays["out.inv_direction"][i], 1.0 / d)


def test_lambert_direct_matches_lightset_for_a_one_triangle_light():
    from scenes.model import Camera, Light, Material, Scene
    from workloads.lights import LightSet

    # Wound so that cross(v1 - v0, v2 - v0) points down (-z), towards the shading points.
    light_tri = np.array([[[-1.0, -1.0, 4.0], [0.0, 1.2, 3.8], [1.5, -0.5, 4.2]]])
    floor = np.array([[[-5.0, -5.0, 0.0], [5.0, -5.0, 0.0], [5.0, 5.0, 0.0]]])
    triangles = np.concatenate([floor, light_tri])
    area = 0.5 * np.linalg.norm(
        np.cross(light_tri[0, 1] - light_tri[0, 0], light_tri[0, 2] - light_tri[0, 0])
    )
    emission = (3.0, 2.0, 1.0)
    scene = Scene(
        name="one-light",
        triangles=triangles,
        material_ids=np.zeros(2, dtype=np.int32),
        materials=(Material("white", "lambert", albedo=(0.5, 0.5, 0.5)),),
        lights=(Light(1, 1, emission, float(area)),),
        camera=Camera((0.0, 0.0, 5.0), (0.0, 0.0, 0.0)),
    )
    lights = LightSet(scene)
    arrays = kc.example_arrays(256, seed=5)
    arrays["light_tri.count"] = np.array([1.0])
    arrays["light_tri.alias"] = np.array([[1.0, 0.0]])
    arrays["light_tri.v0"] = lights.v0
    arrays["light_tri.edge1"] = lights.edge1
    arrays["light_tri.edge2"] = lights.edge2
    arrays["light_tri.normal"] = lights.unit_normal
    arrays["light_tri.emission"] = lights.emission
    arrays["light_tri.pdf_area"] = lights.pick_probability / lights.light_area
    mem = KernelMemory(arrays)
    checked = 0
    for i in range(256):
        if sk.lambert_direct(mem, i, i, kc.LAMBERT, i) != "shadow_ray":
            continue
        ray = arrays["stream.ray_id"][i]
        point = arrays["ray.origin"][ray] + arrays["ray.hit"][ray, 0] * arrays["ray.direction"][ray]
        _, _, u_a, u_b = arrays["sample.light"][i]
        ref = lights.sample(point[None], [0.0], [0.0], [[u_a, u_b]])
        assert ref.valid[0]
        np.testing.assert_allclose(arrays["out.direction"][i], ref.direction[0], rtol=1e-12)
        np.testing.assert_allclose(arrays["out.origin"][i], point, rtol=1e-12)
        assert arrays["out.hit"][i, 0] == pytest.approx(ref.distance[0] * sk.SHADOW_SHORTEN)
        normal = arrays["prim.normal"][int(arrays["ray.hit"][ray, 1])]
        wo = -arrays["ray.direction"][ray]
        n_front = normal if normal @ wo >= 0 else -normal
        cos_s = ref.direction[0] @ n_front
        albedo_over_pi = arrays["material.lambert"][kc.LAMBERT, 3:6]
        expected = (
            arrays["ray.throughput"][ray]
            * albedo_over_pi
            * ref.radiance[0]
            * cos_s
            / (ref.pdf[0] * sk.LAMBERT_DIRECT_PROBABILITY)
        )
        np.testing.assert_allclose(arrays["out.contribution"][i], expected, rtol=1e-10)
        assert arrays["out.flags"][i] == sk.FLAG_SHADOW
        checked += 1
    assert checked >= 8
