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


def _confirmed_at(trk, c, pos, att=LEVEL, r=0.5, frames=3):
    for k in range(frames):
        trk.update(k / 30, [_est(c, r=r)], pos, att)
    assert len(trk.confirmed()) == 1
    return frames


def test_a_track_seen_in_view_and_no_longer_there_is_dropped():
    spec = CameraSpec()
    prm = TrackerParams(drop_after=4)
    trk = SphereTracker(spec, prm)
    pos = np.array([0.0, 0.0, 2.0])
    k0 = _confirmed_at(trk, [4.0, 0.0, 2.0], pos)
    for k in range(k0, k0 + prm.drop_after - 1):
        trk.update(k / 30, [], pos, LEVEL)
    assert len(trk.confirmed()) == 1
    trk.update((k0 + prm.drop_after) / 30, [], pos, LEVEL)
    assert trk.confirmed() == []


def test_tracks_out_of_view_are_remembered_for_memory_seconds():
    spec = CameraSpec()
    prm = TrackerParams(drop_after=4, memory=1.0)
    trk = SphereTracker(spec, prm)
    c = np.array([4.0, 0.0, 2.0])
    k0 = _confirmed_at(trk, c, np.array([0.0, 0.0, 2.0]))
    behind = np.array([6.0, 0.0, 2.0])
    assert project(spec, behind, LEVEL, c[None])[1][0] <= 0
    t = k0 / 30
    while t < (k0 - 1) / 30 + 0.95 * prm.memory:
        trk.update(t, [], behind, LEVEL)
        t += 1 / 30
    assert len(trk.confirmed()) == 1
    trk.update((k0 - 1) / 30 + 1.05 * prm.memory, [], behind, LEVEL)
    assert trk.confirmed() == []


def test_a_sphere_cut_by_the_image_edge_is_not_missed():
    """Issue 19, seed 8: the spheres' silhouettes left the image through its bottom edge at
    2 m, the detector saw no whole blob, and every vehicle's tracker counted misses with the
    centre still in the image, dropped the sphere, and a vehicle flew into it."""
    spec = CameraSpec()
    prm = TrackerParams(drop_after=4, established=10)
    trk = SphereTracker(spec, prm)
    c, r = np.array([4.0, 0.0, 2.0]), 0.6
    k0 = _confirmed_at(trk, c, np.array([0.0, 0.0, 2.0]), r=r, frames=prm.established)
    # 1.8 m short and 0.9 m above: the centre 40 px below the image's middle, the lower
    # part of the silhouette beyond the image's bottom edge
    pos = np.array([2.2, 0.0, 2.9])
    uv, _ = project(spec, pos, LEVEL, c[None])
    r_px = spec.focal * math.tan(math.asin(r / np.linalg.norm(c - pos)))
    assert 0 <= uv[0, 1] < spec.height < uv[0, 1] + r_px  # the centre in, the bottom out
    for k in range(k0, k0 + 5 * prm.drop_after):
        trk.update(k / 30, [], pos, LEVEL)
    assert len(trk.confirmed()) == 1
    # 4 m short at the same height, all of it in the image: the misses count
    far = np.array([0.0, 0.0, 2.9])
    for k in range(k0 + 5 * prm.drop_after, k0 + 6 * prm.drop_after):
        trk.update(k / 30, [], far, LEVEL)
    assert trk.confirmed() == []


def test_a_sphere_is_visible_when_its_whole_silhouette_is_in_the_image_and_in_range():
    spec = CameraSpec()
    trk = SphereTracker(spec, TrackerParams(max_range=6.0, border=2.0))
    c, r = np.array([4.0, 0.0, 2.0]), 0.5
    assert trk.visible(c, r, np.array([0.0, 0.0, 2.0]), LEVEL)
    assert not trk.visible(c, r, np.array([-2.5, 0.0, 2.0]), LEVEL)  # beyond max_range
    assert not trk.visible(c, r, np.array([3.3, 0.0, 2.0]), LEVEL)  # wider than the image
    assert not trk.visible(c, r, np.array([4.0, 0.0, 2.0]), LEVEL)  # inside it
    # towards the right edge: in while the silhouette's edge is 2 px inside the image
    f, (cx, _) = spec.focal, spec.principal
    for y, inside in ((1.2, True), (1.5, False)):
        pos = np.array([2.0, y, 2.0])  # the sphere to the right (image u grows to -y)
        rel = c - pos
        edge = math.atan2(-rel[1], rel[0]) + math.asin(r / np.linalg.norm(rel))
        assert (cx + f * math.tan(edge) <= spec.width - 3) == inside
        assert trk.visible(c, r, pos, LEVEL) == inside


def test_a_young_track_cut_by_the_image_edge_is_missed():
    """A track matched in fewer than ``established`` frames (a phantom is mostly a few frames
    of spurious flow) gets no benefit of the doubt: its centre in the image and no estimate
    is a miss."""
    spec = CameraSpec()
    prm = TrackerParams(drop_after=4, established=10)
    trk = SphereTracker(spec, prm)
    c, r = np.array([4.0, 0.0, 2.0]), 0.6
    k0 = _confirmed_at(trk, c, np.array([0.0, 0.0, 2.0]), r=r, frames=3)
    pos = np.array([2.2, 0.0, 2.9])  # the silhouette cut by the bottom edge, as above
    assert not trk.visible(c, r, pos, LEVEL)
    for k in range(k0, k0 + prm.drop_after):
        trk.update(k / 30, [], pos, LEVEL)
    assert trk.confirmed() == []


def test_frames_the_detector_did_not_measure_are_no_misses():
    spec = CameraSpec()
    prm = TrackerParams(drop_after=4)
    trk = SphereTracker(spec, prm)
    pos = np.array([0.0, 0.0, 2.0])
    k0 = _confirmed_at(trk, [4.0, 0.0, 2.0], pos)
    for k in range(k0, k0 + 5 * prm.drop_after):
        trk.update(k / 30, [], pos, LEVEL, measured=False)  # hovering: no parallax
    assert len(trk.confirmed()) == 1
    for k in range(k0 + 5 * prm.drop_after, k0 + 6 * prm.drop_after):
        trk.update(k / 30, [], pos, LEVEL, measured=True)
    assert trk.confirmed() == []


def test_a_hovering_camera_does_not_measure_and_a_moving_one_does():
    spec = CameraSpec()
    scene = Scene.room(spheres=[((6.0, 4.0, 2.0), 0.5)])
    ren, det = Renderer(spec, scene), SphereDetector(spec, scene.planes_only())
    rng = np.random.default_rng(3)
    p0 = np.array([2.0, 4.0, 2.0])
    for k in range(det.params.baseline + 5):
        t = k / spec.fps
        det.update(t, ren.render(t, p0, LEVEL, rng).image, p0, LEVEL, np.zeros(3))
        assert not det.measured
    v = np.array([1.0, 0.0, 0.0])
    moved = []
    t0 = t
    for k in range(1, det.params.baseline + 5):
        t = t0 + k / spec.fps
        p = p0 + v * (t - t0)
        det.update(t, ren.render(t, p, LEVEL, rng).image, p, LEVEL, v)
        moved.append(det.measured)
    assert moved[-1] and not moved[0]
    det.reset()
    assert not det.measured


def test_an_estimate_of_a_cut_silhouette_moves_its_track_by_little():
    """A track whose silhouette the image's edge cuts fuses an estimate with its centre sigma
    at least ``cut_sigma`` times the radius (the blob may be any part of the disc); in view,
    the same estimate is fused at its own sigma."""
    spec = CameraSpec()
    c, r = np.array([4.0, 0.0, 2.0]), 0.6
    off = np.array([0.0, 0.0, -0.3])  # a biased estimate, 0.3 m below
    cut_pos = np.array([2.2, 0.0, 2.9])  # the silhouette cut by the bottom edge (above)
    moved = {}
    for name, pos, cut_sigma in (("cut", cut_pos, 1.0), ("face value", cut_pos, 0.0),
                                 ("in view", np.array([0.0, 0.0, 2.9]), 1.0)):  # fmt: skip
        trk = SphereTracker(spec, TrackerParams(cut_sigma=cut_sigma, floor=0.05))
        k0 = _confirmed_at(trk, c, np.array([0.0, 0.0, 2.0]), r=r, frames=10)
        (tr,) = trk.confirmed()
        assert trk.visible(tr.center, tr.radius, pos, LEVEL) == (name == "in view")
        trk.update(k0 / 30, [_est(c + off, s=0.05, r=r)], pos, LEVEL)
        moved[name] = float(np.linalg.norm(trk.confirmed()[0].center - c))
    # at face value (or in view) the two sigmas are equal: half way; cut: (0.05 / 0.6)^2 of it
    assert moved["face value"] == pytest.approx(0.15, abs=0.01)
    assert moved["in view"] == pytest.approx(0.15, abs=0.01)
    w = (1 / 0.6**2) / (1 / 0.05**2 + 1 / 0.6**2)
    assert moved["cut"] == pytest.approx(0.3 * w, abs=0.003)


def test_close_up_the_detector_compares_with_a_nearer_frame():
    """With a sphere estimated ``s`` away in the last measured frame, the next frame compares
    with the newest frame ``near_share * s`` back (at least ``min_shift``), so the flow of its
    near side stays within what Farneback measures; with none, ``shift`` back."""
    spec = CameraSpec()
    scene = Scene.room(spheres=[((4.0, 4.0, 2.0), 0.5)])
    ren, det = Renderer(spec, scene), SphereDetector(spec, scene.planes_only())
    prm = det.params
    rng = np.random.default_rng(5)
    v = np.array([1.0, 0.0, 0.0])
    start = np.array([0.5, 4.0, 2.0])
    step = 1.0 / spec.fps  # [m] travelled per frame at 1 m/s
    near, far = [], []
    for k in range(int(2.4 * spec.fps)):
        t = k / spec.fps
        p = start + v * t
        before = det.near
        det.update(t, ren.render(t, p, LEVEL, rng).image, p, LEVEL, v)
        if det.measured:
            want = (
                prm.shift
                if before is None
                else max(prm.min_shift, min(prm.shift, prm.near_share * before))
            )
            assert want - 1e-9 <= det.last_shift < want + step + 1e-9
            (far if before is None else near).append((before, det.last_shift))
    assert far and near
    close = [shift for s, shift in near if s < 2.0]
    assert close and max(close) < 0.25 < prm.shift  # close up, a shorter baseline
