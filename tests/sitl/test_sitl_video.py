"""The simulated vehicles' cameras and video transmitters (flocking sitl --camera): frames at
the camera's rate in simulated time, posed by the true state, stamped with time_boot_ms, on a
UDP port per vehicle, readable with the wire's assembler."""

from __future__ import annotations

import argparse
import socket

import numpy as np
import pytest

from flocking.mavlink import video
from flocking.perception.camera import CameraSpec
from flocking.perception.render import Renderer
from flocking.perception.scene import Scene
from flocking.quad import rotation
from flocking.sitl import camera_options
from flocking.sitl import cli as sitl_cli
from flocking.sitl.quad_plant import euler_frd
from flocking.sitl.video import SimVideo, attitude_of, world_spheres


def _bound(n):
    socks = []
    for _ in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.settimeout(0.0)
        socks.append(s)
    return socks


def _drain(sock, sysid, rx=None, frames=None):
    rx = video.FrameAssembler(sysid) if rx is None else rx
    frames = [] if frames is None else frames
    while True:
        try:
            data = sock.recv(65536)
        except BlockingIOError:
            return rx, frames
        fr = rx.push(data)
        if fr is not None:
            frames.append(fr)


def test_attitude_of_inverts_the_readouts_euler_angles():
    rng = np.random.default_rng(0)
    q = rotation.normalize(rng.normal(size=(20, 4)))
    q[:, 0] = np.abs(q[:, 0])
    back = attitude_of(euler_frd(q))
    assert np.allclose(rotation.to_matrix(back), rotation.to_matrix(q), atol=1e-9)


def test_every_vehicle_sends_its_frames_at_the_camera_rate_to_its_own_port():
    socks = _bound(2)
    spec = CameraSpec()
    scene = Scene.room(spheres=[((5.0, 4.0, 2.0), 0.5)])
    cam = SimVideo(spec, scene, [s.getsockname() for s in socks], [4, 5],
                   np.random.default_rng(1))  # fmt: skip
    pos = np.array([[2.0, 4.0, 2.0], [2.0, 3.0, 1.5]])
    euler = np.array([[0.05, -0.1, 0.0], [0.0, 0.0, 0.3]])
    try:
        dt = 0.02  # the fleet's physics step: 50 steps, 1 s of simulated time
        got = [(video.FrameAssembler(4), []), (video.FrameAssembler(5), [])]
        sent_at = []
        for k in range(1, 51):
            if cam.tick(k * dt, pos, euler):
                sent_at.append(k * dt)
            for s, (rx, frames) in zip(socks, got, strict=True):  # (the socket buffers)
                _drain(s, rx.sysid, rx, frames)
        assert len(sent_at) == 30  # 30 fps
        assert np.diff(sent_at).max() <= 0.04 + 1e-9
        for i, (rx, frames) in enumerate(got):
            assert rx.counts.foreign == rx.counts.corrupt == 0
            assert [f.frame_id for f in frames] == list(range(30))
            assert [f.time_boot_ms for f in frames] == [int(t * 1000) for t in sent_at]
            truth = Renderer(spec, scene).render(0.0, pos[i], attitude_of(euler)[i], None)
            diff = np.abs(frames[0].image.astype(int) - truth.image.astype(int))
            assert np.median(diff) <= 3  # the same view, with sigma 2 gray noise
            assert cam.bytes_sent[i] == 30 * video.frame_bytes(160, 120)
    finally:
        cam.close()
        for s in socks:
            s.close()


def test_a_switched_off_transmitter_sends_nothing_and_its_gap_shows():
    socks = _bound(1)
    cam = SimVideo(CameraSpec(fps=10.0), Scene.room(), [socks[0].getsockname()], [1],
                   np.random.default_rng(2))  # fmt: skip
    try:
        rx, frames = video.FrameAssembler(1), []
        for k in range(10):
            cam.sending[0] = not 3 <= k < 6
            cam.tick(k * 0.1, np.array([[2.0, 4.0, 2.0]]), np.zeros((1, 3)))
            _drain(socks[0], 1, rx, frames)
        assert [f.frame_id for f in frames] == [0, 1, 2, 6, 7, 8, 9]
    finally:
        cam.close()
        socks[0].close()


def _parse(argv):
    parser = argparse.ArgumentParser(prog="flocking")
    sitl_cli.add_parser(parser.add_subparsers(dest="command"))
    return parser.parse_args(["sitl", *argv])


def test_camera_options_make_the_fleets_cameras():
    args = _parse(["--camera", "--count", "3", "--video-to", "127.0.0.1:16000",
                   "--world", "formation-camera", "--camera-size", "320x240",
                   "--camera-fov", "70", "--camera-fps", "15", "--camera-noise", "0"])  # fmt: skip
    cam = camera_options.camera_video(args, [1, 2, 3])
    try:
        assert cam.targets == [("127.0.0.1", 16000), ("127.0.0.1", 16001), ("127.0.0.1", 16002)]
        s = cam.spec
        assert (s.width, s.height, s.hfov_deg, s.fps, s.noise_sigma) == (320, 240, 70, 15, 0)
        assert cam.renderer.scene.n_spheres == 2
    finally:
        cam.close()
    assert camera_options.camera_video(_parse([]), [1]) is None


def test_world_spheres_from_a_mission_file(tmp_path):
    f = tmp_path / "m.toml"
    f.write_text('[[obstacles.spheres]]\ncenter = [1, 2, 3]\nradius = 0.5\n'
                 '[[vehicle]]\nsysid = 1\nurl = "udpin:127.0.0.1:14550"\n')  # fmt: skip
    assert world_spheres(str(f), "--world") == [((1.0, 2.0, 3.0), 0.5)]
    f.write_text("[obstacles]\nspheres = 3\n")
    from flocking.scenarios.schema import ScenarioError

    with pytest.raises(ScenarioError, match="--world: obstacles.spheres"):
        world_spheres(str(f), "--world")
