"""The detector's pieces (de-rotation, inverse depth, entropy), a head-on flight, the tracker."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("cv2")

from flocking.perception import CameraSpec, Renderer, Scene, camera_to_world, project  # noqa: E402
from flocking.perception.detector import SphereDetector, SphereEstimate  # noqa: E402
from flocking.perception.entropy import local_entropy  # noqa: E402
from flocking.perception.flow import (  # noqa: E402
    derotation,
    inverse_depth,
    parallax_basis,
    translational_flow,
)
from flocking.perception.tracker import SphereTracker, TrackerParams  # noqa: E402
from flocking.quad import rotation  # noqa: E402

LEVEL = np.array([1.0, 0.0, 0.0, 0.0])


def test_the_infinite_homography_maps_a_direction_to_its_pixel_after_a_rotation():
    spec = CameraSpec()
    pos = np.zeros(3)
    att_a = rotation.normalize(np.array([1.0, -0.03, 0.01, 0.2]))
    att_b = rotation.normalize(np.array([1.0, 0.02, 0.04, 0.05]))
    rng = np.random.default_rng(5)
    dirs = camera_to_world(att_a) @ np.c_[rng.uniform(-0.5, 0.5, (20, 2)), np.ones(20)].T
    pts = 1e3 * dirs.T  # far away: only the rotation matters
    ua, _ = project(spec, pos, att_a, pts)
    ub, _ = project(spec, pos, att_b, pts)
    h = derotation(spec, att_a, att_b)
    m = np.c_[ua, np.ones(20)] @ h.T
    np.testing.assert_allclose(m[:, :2] / m[:, 2:], ub, atol=1e-6)


def test_warping_by_the_homography_matches_the_rotated_image():
    import cv2

    spec = CameraSpec()
    r = Renderer(spec, Scene.room())
    pos = np.array([2.0, 4.0, 1.5])
    att_b = rotation.normalize(np.array([1.0, 0.02, 0.04, 0.05]))
    a = r.render(0.0, pos, LEVEL, None).image
    b = r.render(0.0, pos, att_b, None).image
    size = (spec.width, spec.height)
    inner = (slice(20, -20), slice(25, -25))
    h = derotation(spec, LEVEL, att_b)
    after = np.median(np.abs(cv2.warpPerspective(a, h, size)[inner].astype(int) - b[inner]))
    wrong = np.median(np.abs(cv2.warpPerspective(a, np.linalg.inv(h), size)[inner].astype(int)
                             - b[inner]))  # fmt: skip
    # what is left is the texture resampled within a pixel
    assert after < 0.5 * wrong


def test_flow_gives_the_inverse_depth_of_the_room():
    spec = CameraSpec()
    r = Renderer(spec, Scene.room())
    v = np.array([1.0, 0.1, 0.0])
    dt = 0.15
    p0 = np.array([2.0, 4.0, 1.5])
    att1 = rotation.normalize(np.array([1.0, 0.01, -0.02, 0.03]))
    rng = np.random.default_rng(0)
    f0 = r.render(0.0, p0, LEVEL, rng)
    f1 = r.render(dt, p0 + v * dt, att1, rng)
    flow = translational_flow(spec, f0.image, f1.image, LEVEL, att1)
    a = parallax_basis(spec, camera_to_world(att1).T @ (v * dt))
    rho, aa = inverse_depth(flow, a)
    good = aa > 25.0  # parallax of at least 5 px per unit inverse depth
    rel = (rho[good] - 1.0 / f1.depth[good]) * f1.depth[good]
    assert np.median(np.abs(rel)) < 0.1
    # the sign and scale are right: a wrong translation gives a worse fit
    a_wrong = parallax_basis(spec, camera_to_world(att1).T @ (-v * dt))
    rho_w, _ = inverse_depth(flow, a_wrong)
    assert np.median(np.abs((rho_w[good] - 1.0 / f1.depth[good]) * f1.depth[good])) > 0.5


def test_local_entropy_of_flat_and_of_evenly_spread_gray_levels():
    flat = np.full((40, 40), 77, dtype=np.uint8)
    np.testing.assert_allclose(local_entropy(flat, 9, 16), 0.0, atol=1e-5)
    # four levels in distinct bins, each on a quarter of every 8 x 8 window (2 x 2 tiles)
    tile = np.array([[0, 64], [128, 192]], dtype=np.uint8)
    img = np.tile(np.kron(tile, np.ones((1, 1), dtype=np.uint8)), (20, 20))
    h = local_entropy(img, 8 + 1, 16)[10:-10, 10:-10]
    assert np.all(np.abs(h - 2.0) < 0.05)


def _fly(spec, scene, start, v, seconds, seed=1):
    ren = Renderer(spec, scene)
    det = SphereDetector(spec, scene)
    trk = SphereTracker(spec)
    rng = np.random.default_rng(seed)
    for k in range(int(seconds * spec.fps)):
        t = k / spec.fps
        p = start + v * t
        fr = ren.render(t, p, LEVEL, rng)
        conf = trk.update(t, det.update(t, fr.image, p, LEVEL, v), p, LEVEL)
    return p, conf


def test_a_sphere_ahead_is_confirmed_near_its_place_before_contact():
    spec = CameraSpec()
    c, r = np.array([7.0, 4.0, 2.0]), 0.5
    scene = Scene.room(spheres=[(tuple(c), r)])
    # 1 m/s head-on from 5 m: stop at 2.0 s of time to contact
    p, conf = _fly(spec, scene, np.array([2.0, 4.0, 2.0]), np.array([1.0, 0.0, 0.0]), 2.5)
    assert np.linalg.norm(c - p) - r == pytest.approx(2.0, abs=0.05)
    errs = [np.linalg.norm(tr.center - c) for tr in conf]
    assert errs and min(errs) < 0.5
    best = conf[int(np.argmin(errs))]
    assert abs(best.radius - r) < 0.3
    assert 0.5 * 2.0 < best.ttc < 2.0 * 2.0


def _est(c, s=0.1, r=0.5):
    return SphereEstimate(np.asarray(c, float), r, s, 0.05, 2.0, 2.0, np.zeros(2), 10.0, 50, 3.0)


def test_tracks_are_confirmed_on_3_of_5_frames_and_not_on_2():
    spec = CameraSpec()
    pos, att = np.array([0.0, 0.0, 2.0]), LEVEL
    trk = SphereTracker(spec, TrackerParams(confirm=3, window=5))
    seen = [True, False, True, False]
    for k, s in enumerate(seen):
        trk.update(k / 30, [_est([4.0, 0.0, 2.0])] if s else [], pos, att)
    assert trk.confirmed() == []
    trk.update(4 / 30, [_est([4.05, 0.0, 2.0])], pos, att)
    (tr,) = trk.confirmed()
    assert tr.center[0] == pytest.approx(4.0, abs=0.05)
    assert trk.obstacles().n_spheres == 1


def test_tracks_unseen_in_view_are_dropped_and_out_of_view_remembered():
    spec = CameraSpec()
    att = LEVEL
    prm = TrackerParams(drop_after=4, memory=1.0)
    trk = SphereTracker(spec, prm)
    for k in range(3):
        trk.update(k / 30, [_est([4.0, 0.0, 2.0])], np.array([0.0, 0.0, 2.0]), att)
    assert len(trk.confirmed()) == 1
    # in view and not seen: dropped after drop_after frames
    for k in range(3, 3 + prm.drop_after):
        trk.update(k / 30, [], np.array([0.0, 0.0, 2.0]), att)
    assert trk.confirmed() == []
    # behind the camera (out of view): kept for `memory` seconds
    trk = SphereTracker(spec, prm)
    for k in range(3):
        trk.update(k / 30, [_est([4.0, 0.0, 2.0])], np.array([0.0, 0.0, 2.0]), att)
    behind = np.array([6.0, 0.0, 2.0])
    for k in range(3, 3 + 20):
        trk.update(k / 30, [], behind, att)
    assert len(trk.confirmed()) == 1
    trk.update(3 / 30 + 2 * prm.memory, [], behind, att)
    assert trk.confirmed() == []
    assert math.isfinite(prm.memory)
