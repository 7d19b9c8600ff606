"""Cameras on a fleet: all frames rendered at once, the video delay, the merged obstacles, and
the closed loop's perception figures."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flocking.model.obstacles import Obstacles
from flocking.perception import CameraSpec, Renderer, Scene
from flocking.perception.fleet import PerceptionLog
from flocking.perception.loop_metrics import perception_metrics
from flocking.quad import rotation


def test_rendering_many_cameras_at_once_is_rendering_each():
    spec = CameraSpec(width=40, height=30)
    r = Renderer(spec, Scene.room(spheres=[((4.0, 4.0, 1.5), 0.5), ((3.0, 2.0, 1.0), 0.3)]))
    rng = np.random.default_rng(2)
    pos = np.c_[rng.uniform(1, 2, 4), rng.uniform(2, 6, 4), rng.uniform(1, 2, 4)]
    att = rotation.normalize(np.c_[np.ones(4), rng.normal(0, 0.1, (4, 3))])
    many = r.render_many(0.5, pos, att, None)
    for i, fr in enumerate(many):
        one = r.render(0.5, pos[i], att[i], None)
        np.testing.assert_array_equal(fr.image, one.image)
        np.testing.assert_array_equal(fr.ids, one.ids)
        np.testing.assert_allclose(fr.depth, one.depth)


def test_a_frame_reaches_its_detector_after_the_video_delay():
    pytest.importorskip("cv2")
    from flocking.perception.fleet import CameraFleet

    spec = CameraSpec(width=40, height=30, fps=30.0)
    cams = CameraFleet(spec, Scene.room(), 2, np.random.default_rng(0), delay=0.1)
    q = np.array([[1.0, 3.0, 1.5], [1.0, 5.0, 1.5]])
    att = np.tile([1.0, 0.0, 0.0, 0.0], (2, 1))
    done = []
    for k in range(6):
        t = k / spec.fps
        cams.capture(t, q, att, q, np.zeros((2, 3)), np.zeros((2, 3)))
        done.append(cams.log.frames[0])
    # frame k (taken at k / 30 s) is processed at the first capture at or after k/30 + 0.1 s
    assert done == [0, 0, 0, 1, 2, 3]
    with pytest.raises(ValueError, match="delay"):
        CameraFleet(spec, Scene.room(), 1, np.random.default_rng(0), delay=-1.0)


def _log(rows):
    lg = PerceptionLog(frames=[50, 50])
    for t, v, ident, c, r, q, p in rows:
        lg.t.append(t)
        lg.t_seen.append(t)
        lg.vehicle.append(v)
        lg.ident.append(ident)
        lg.center.append(np.array(c, float))
        lg.radius.append(r)
        lg.sigma.append(0.1)
        lg.q_true.append(np.array(q, float))
        lg.p_true.append(np.array(p, float))
    return lg


def test_perception_figures_match_tracks_to_the_true_spheres():
    truth = Obstacles.from_lists(3, [([5.0, 0.0, 2.0], 0.5), ([5.0, 4.0, 2.0], 0.5)])
    lg = _log([
        (1.0, 0, 0, [5.1, 0.0, 2.0], 0.6, [2.0, 0.0, 2.0], [1.0, 0.0, 0.0]),  # sphere 0
        (1.1, 0, 0, [5.0, 0.1, 2.0], 0.55, [2.1, 0.0, 2.0], [1.0, 0.0, 0.0]),  # again
        (2.0, 1, 7, [1.0, 7.0, 0.2], 0.4, [0.0, 7.0, 2.0], [1.0, 0.0, 0.0]),  # nothing there
        (2.1, 1, 7, [1.0, 7.1, 0.2], 0.4, [0.1, 7.0, 2.0], [1.0, 0.0, 0.0]),  # still confirmed
    ])  # fmt: skip
    lg.merged.append((1.0, np.array([[5.1, 0.0, 2.0]]), np.array([0.7])))
    m = perception_metrics(lg, truth, t0=0.5)
    assert m["perception_frames"] == 100
    # one false obstacle, confirmed over two frames
    assert m["perception_false_alarm_rows"] == 2 and m["perception_false_alarm_tracks"] == 1
    assert m["perception_false_alarms_per_100_frames"] == pytest.approx(2.0)
    assert m["perception_false_alarm_tracks_per_100_frames"] == pytest.approx(1.0)
    assert m["perception_spheres_detected"] == 1
    assert m["perception_sphere_known_at"] == [pytest.approx(0.5), None]
    # first confirmation of sphere 0 by vehicle 0: surface 2.5 m ahead, closing at 1 m/s
    assert m["perception_warning_pairs"] == 1
    assert m["perception_warning_range_min"] == pytest.approx(2.5)
    assert m["perception_warning_time_min"] == pytest.approx(2.5)
    assert m["perception_centre_error_median"] == pytest.approx(0.1)
    assert m["perception_radius_error_median"] == pytest.approx(0.075)


def test_no_confirmed_track_gives_empty_figures_not_errors():
    truth = Obstacles.from_lists(3, [([5.0, 0.0, 2.0], 0.5)])
    m = perception_metrics(_log([]), truth)
    assert m["perception_spheres_detected"] == 0
    assert m["perception_warning_time_min"] is None
    assert m["perception_centre_error_median"] is None
    assert math.isfinite(m["perception_false_alarms_per_100_frames"])
