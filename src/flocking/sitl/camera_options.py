"""``flocking sitl --camera`` and its settings: the options, their check, and the
:class:`~flocking.sitl.video.SimVideo` they make (:mod:`flocking.perception` is imported only
when ``--camera`` is given)."""

from __future__ import annotations

import argparse

from flocking.base.cli_args import integer, number

MAX_CAMERA_PX = 4096  # [px] a side of the simulated camera
MAX_CAMERA_FPS = 1000.0  # [Hz]
MAX_CAMERA_NOISE = 255.0  # [gray levels]


def add_camera_options(p: argparse.ArgumentParser) -> None:
    """``--camera`` and its settings (:mod:`flocking.sitl.video`)."""
    p.add_argument(
        "--camera",
        action="store_true",
        help="a camera on every vehicle (pinhole on the body's +x, in the paper room with "
        "the spheres of --world): its 8-bit gray frames, rendered at --camera-fps of "
        "simulated time and stamped with the vehicle's time_boot_ms, go on a UDP port of "
        "their own (--video-to), for a station whose mission says [perception] camera = "
        '"on"',
    )
    p.add_argument(
        "--video-to",
        default="127.0.0.1:15600",
        metavar="HOST:PORT",
        help="where vehicle i sends its video: PORT + i (the last port must be <= 65535; "
        "default 127.0.0.1:15600)",
    )
    p.add_argument(
        "--world",
        metavar="SCENARIO",
        help="the spheres the cameras see: the [[obstacles.spheres]] of a formation scenario "
        "(a built-in name, e.g. formation-camera, or a .toml file: a scenario or a station "
        "mission; a regular file of at most 16 MB); default none",
    )
    p.add_argument(
        "--camera-size",
        type=_size,
        default=(160, 120),
        metavar="WxH",
        help=f"[px] frame width x height, each 1..{MAX_CAMERA_PX} (default 160x120)",
    )
    p.add_argument(
        "--camera-fov",
        type=number(0.0, 180.0, lo_open=True, hi_open=True),
        default=90.0,
        metavar="DEG",
        help="[deg] horizontal field of view, in (0, 180) (default 90)",
    )
    p.add_argument(
        "--camera-fps",
        type=number(0.0, MAX_CAMERA_FPS, lo_open=True),
        default=30.0,
        metavar="HZ",
        help=f"frames per simulated second, in (0, {MAX_CAMERA_FPS:g}] (default 30)",
    )
    p.add_argument(
        "--camera-noise",
        type=number(0.0, MAX_CAMERA_NOISE),
        default=2.0,
        metavar="SIGMA",
        help=f"[gray levels] additive Gaussian noise, in [0, {MAX_CAMERA_NOISE:g}] (default 2)",
    )
    p.add_argument(
        "--camera-seed",
        type=integer(0, 2**63 - 1),
        default=0,
        help="seed of the cameras' noise, >= 0 (default 0)",
    )


def _size(text: str) -> tuple[int, int]:
    w, sep, h = text.lower().partition("x")
    try:
        size = (int(w, 10), int(h, 10))
    except ValueError:
        size = (0, 0)
    if not sep or not all(1 <= v <= MAX_CAMERA_PX for v in size):
        raise argparse.ArgumentTypeError(
            f"WxH, each a whole number of pixels in 1..{MAX_CAMERA_PX}, got {text!r}"
        )
    return size


def camera_video(args, sysids: list[int]):
    """The ``--camera`` options as a :class:`~flocking.sitl.video.SimVideo` (None without
    ``--camera``); a bad combination raises a one-line UsageError.

    Raises
    ------
    UsageError
    """
    from flocking.base.errors import UsageError
    from flocking.mavlink.video import parse_address

    if not args.camera:
        for flag in ("world", "video_to", "camera_size", "camera_fov", "camera_fps",
                     "camera_noise", "camera_seed"):  # fmt: skip
            opt = "--" + flag.replace("_", "-")
            if getattr(args, flag) != CAMERA_DEFAULTS[flag]:
                raise UsageError(opt, "needs --camera")
        return None
    import numpy as np

    from flocking.perception.camera import CameraSpec
    from flocking.perception.scene import Scene
    from flocking.sitl.video import SimVideo, world_spheres

    host, port = parse_address(args.video_to, "--video-to")
    if port + len(sysids) - 1 > 65535:
        raise UsageError(
            "--video-to",
            f"ports {port}..{port + len(sysids) - 1} pass 65535 (lower the port or --count)",
        )
    spheres = [] if args.world is None else world_spheres(args.world, "--world")
    w, h = args.camera_size
    spec = CameraSpec(w, h, args.camera_fov, args.camera_fps, args.camera_noise)
    targets = [(host, port + i) for i in range(len(sysids))]
    rng = np.random.default_rng(args.camera_seed)
    return SimVideo(spec, Scene.room(spheres=spheres), targets, sysids, rng)


CAMERA_DEFAULTS = {"world": None, "video_to": "127.0.0.1:15600", "camera_size": (160, 120),
                   "camera_fov": 90.0, "camera_fps": 30.0, "camera_noise": 2.0,
                   "camera_seed": 0}  # fmt: skip


def camera_words(video) -> str:
    """The start-up line's words on the cameras (empty without ``--camera``)."""
    if video is None:
        return ""
    from flocking.mavlink.video import byte_rate

    s = video.spec
    first, last = video.targets[0], video.targets[-1]
    ports = f"{first[0]}:{first[1]}" + (f"..{last[1]}" if len(video.targets) > 1 else "")
    rate = byte_rate(s.width, s.height, s.fps)
    return (
        f"camera {s.width}x{s.height} {s.hfov_deg:g} deg {s.fps:g} fps "
        f"({rate:.0f} B/s each) to {ports}, "
    )
