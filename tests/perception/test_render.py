"""The simulated camera and its ray caster: geometry, ids, brightness constancy, pose."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flocking.perception.camera import CameraError, CameraSpec, camera_to_world, project
from flocking.perception.render import Renderer
from flocking.perception.scene import Scene
from flocking.quad import rotation

LEVEL = np.array([1.0, 0.0, 0.0, 0.0])


def _centre(frame):
    h, w = frame.depth.shape
    return frame.depth[h // 2 - 1 : h // 2 + 1, w // 2 - 1 : w // 2 + 1]


@pytest.mark.parametrize("dist", [1.2, 2.0, 3.7])
@pytest.mark.parametrize("size", [(160, 120), (321, 241)])
def test_depth_of_a_sphere_ahead_is_distance_minus_radius(dist, size):
    r = 0.5
    scene = Scene.room(spheres=[((3.0 + dist, 4.0, 2.0), r)])
    spec = CameraSpec(width=size[0], height=size[1])
    frame = Renderer(spec, scene).render(0.0, [3.0, 4.0, 2.0], LEVEL, None)
    # the central pixels' rays are within half a pixel of the axis
    ang = 1.0 / spec.focal
    want = dist - r
    np.testing.assert_allclose(_centre(frame), want, atol=want * ang**2 * 10 + 1e-9)
    assert (frame.ids[frame.depth.shape[0] // 2, :] == scene.sphere_id(0)).any()


def test_silhouette_radius_matches_the_angular_radius():
    dist, r = 2.5, 0.6
    scene = Scene.room(spheres=[((3.0 + dist, 4.0, 2.0), r)])
    spec = CameraSpec(width=320, height=240)
    frame = Renderer(spec, scene).render(0.0, [3.0, 4.0, 2.0], LEVEL, None)
    row = frame.ids[spec.height // 2 - 1 : spec.height // 2 + 1].max(axis=0)
    width_px = np.count_nonzero(row == scene.sphere_id(0))
    want = 2 * spec.focal * math.tan(math.asin(r / dist))
    assert abs(width_px - want) <= 2.0


def test_ids_name_the_surface_each_pixel_sees():
    scene = Scene.room(spheres=[((6.0, 4.0, 2.0), 0.5), ((6.0, 2.5, 2.0), 0.4)])
    spec = CameraSpec()
    r = Renderer(spec, scene)
    f = r.render(0.0, [3.0, 4.0, 2.0], LEVEL, None)
    seen = set(np.unique(f.ids).tolist())
    # floor, ceiling, far wall x = 10, side walls y = 0 and y = 8, both spheres; not the wall
    # behind (x = 0)
    assert seen == {1, 2, 4, 5, 6, scene.sphere_id(0), scene.sphere_id(1)}
    # every pixel's depth puts its point on the surface its id names
    d = spec.pixel_rays().reshape(-1, 3) @ camera_to_world(LEVEL).T
    pts = np.array([3.0, 4.0, 2.0]) + f.depth.reshape(-1, 1) * d
    ids = f.ids.reshape(-1)
    for k in range(scene.n_planes):
        m = ids == scene.plane_id(k)
        res = (pts[m] - scene.plane_points[k]) @ scene.plane_normals[k]
        np.testing.assert_allclose(res, 0.0, atol=1e-9)
    for k in range(scene.n_spheres):
        m = ids == scene.sphere_id(k)
        res = np.linalg.norm(pts[m] - scene.centers[k], axis=1) - scene.radii[k]
        np.testing.assert_allclose(res, 0.0, atol=1e-9)


def test_the_camera_looks_along_body_x_with_image_right_on_body_minus_y():
    spec = CameraSpec()
    # level, yawed 90 deg: body x is world north (ENU y)
    att = rotation.from_yaw(np.array([math.pi / 2]))[0]
    pos = np.array([5.0, 4.0, 2.0])
    pts = pos + np.array([[0.0, 3.0, 0.0], [0.3, 3.0, 0.0], [0.0, 3.0, -0.3]])
    uv, z = project(spec, pos, att, pts)
    cx, cy = spec.principal
    np.testing.assert_allclose(uv[0], [cx, cy], atol=1e-9)
    np.testing.assert_allclose(z, 3.0)
    assert uv[1, 0] > cx + 1  # east of a north-looking camera is image right (body -y)
    assert uv[2, 1] > cy + 1  # below is image down (body -z)


def test_a_pitched_down_camera_sees_the_floor_at_the_image_centre():
    # FLU body pitched nose-down by 90 deg: rotation about body y by +90 deg takes x to -z
    att = rotation.from_axis_angle(np.array([0.0, 1.0, 0.0]), np.array(math.pi / 2))
    scene = Scene.room()
    f = Renderer(CameraSpec(), scene).render(0.0, [5.0, 4.0, 1.7], att, None)
    np.testing.assert_allclose(_centre(f), 1.7, rtol=1e-9)
    assert (f.ids[55:65, 75:85] == scene.plane_id(0)).all()


def test_the_renderer_agrees_with_project():
    rng = np.random.default_rng(3)
    spec = CameraSpec(width=64, height=48)
    scene = Scene.room(spheres=[((6.0, 4.5, 1.8), 0.7)])
    r = Renderer(spec, scene)
    for _ in range(5):
        att = rotation.normalize(np.array([1.0, 0, 0, 0]) + 0.15 * rng.normal(size=4))
        pos = np.array([3.0, 4.0, 2.0]) + 0.3 * rng.normal(size=3)
        f = r.render(0.0, pos, att, None)
        uv, z = project(spec, pos, att, scene.centers)
        u, v = np.rint(uv[0]).astype(int)
        if 0 <= u < spec.width and 0 <= v < spec.height and z[0] > 0:
            assert f.ids[v, u] == scene.sphere_id(0)


def _look_at(pos, point):
    """Attitude whose body x axis (the optical axis) points from ``pos`` at ``point``."""
    d = np.asarray(point, float) - pos
    return rotation.between(np.array([1.0, 0.0, 0.0]), d / np.linalg.norm(d))


@settings(max_examples=25, deadline=None)
@given(
    shift=st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-0.5, 0.5)),
    pick=st.integers(0, 10_000),
)
def test_a_textured_point_keeps_its_gray_level_when_the_camera_moves(shift, pick):
    # a 1 x 1 camera sees exactly along its optical axis: aimed at the same surface point from
    # two places, it must see the same gray level (planes and a sphere, noise off)
    scene = Scene.room(spheres=[((6.0, 4.0, 2.0), 0.6)])
    wide = Renderer(CameraSpec(), scene)
    pos0 = np.array([3.0, 4.0, 2.0])
    f0 = wide.render(0.0, pos0, LEVEL, None)
    d0 = CameraSpec().pixel_rays() @ camera_to_world(LEVEL).T
    flat = pick % f0.depth.size
    point = pos0 + f0.depth.reshape(-1)[flat] * d0.reshape(-1, 3)[flat]
    one = Renderer(CameraSpec(width=1, height=1), scene)
    pos1 = pos0 + np.array(shift)
    g = []
    for pos in (pos0, pos1):
        f = one.render(0.0, pos, _look_at(pos, point), None)
        if abs(f.depth[0, 0] - np.linalg.norm(point - pos)) > 1e-6:
            return  # hidden from pos1 (or grazing): nothing to compare
        g.append(int(f.image[0, 0]))
    assert g[0] == g[1]
    assert int(f0.image.reshape(-1)[flat]) == g[0]


def test_the_texture_differs_between_points_and_objects():
    scene = Scene.room(spheres=[((6.0, 4.0, 2.0), 0.6)])
    f = Renderer(CameraSpec(), scene).render(0.0, [3.0, 4.0, 2.0], LEVEL, None)
    for oid in np.unique(f.ids):
        assert f.image[f.ids == oid].std() > 10  # textured: flow is measurable


def test_noise_is_seeded_and_has_its_sigma():
    scene = Scene.room()
    r = Renderer(CameraSpec(noise_sigma=2.0), scene)
    clean = r.render(0.0, [5.0, 4.0, 1.5], LEVEL, None).image.astype(float)
    a = r.render(0.0, [5.0, 4.0, 1.5], LEVEL, np.random.default_rng(7)).image
    b = r.render(0.0, [5.0, 4.0, 1.5], LEVEL, np.random.default_rng(7)).image
    np.testing.assert_array_equal(a, b)
    diff = a.astype(float) - clean
    assert 1.7 < diff.std() < 2.3
    assert abs(diff.mean()) < 0.1
    assert a.dtype == np.uint8 and a.shape == (120, 160)


@pytest.mark.parametrize(
    "kw",
    [
        {"width": 0}, {"height": -3}, {"width": 2.5}, {"hfov_deg": 180.0}, {"hfov_deg": 0.0},
        {"hfov_deg": float("nan")}, {"fps": 0.0}, {"fps": -1.0}, {"noise_sigma": -0.1},
    ],
)  # fmt: skip
def test_bad_camera_settings_are_refused_naming_the_setting(kw):
    with pytest.raises(CameraError, match=next(iter(kw))):
        CameraSpec(**kw)
