"""``flocking view RUN_DIR...``: the page for recorded runs; and the ``--ui`` options of
``flocking gcs`` (added to its parser here: the station's floor does not import this one).

aiohttp is imported only when a page is served.
"""

from __future__ import annotations

import argparse
import sys
import threading


def add_server_args(p: argparse.ArgumentParser, prefix: str = "") -> None:
    """``--PREFIXport``, ``--PREFIXhost``, ``--PREFIXtoken`` (see :mod:`flocking.ui.security`)."""
    p.add_argument(
        f"--{prefix}port", type=int, default=0, metavar="PORT",
        help="port of the page (default 0: a free one, printed)",
    )  # fmt: skip
    p.add_argument(
        f"--{prefix}host", default="127.0.0.1", metavar="ADDRESS",
        help="address to serve on (default 127.0.0.1, this machine only; any other needs "
        f"--{prefix}token)",
    )  # fmt: skip
    p.add_argument(
        f"--{prefix}token", default=None, metavar="TOKEN",
        help="a token every request must carry (at least 16 bytes), or 'random' for a new one",
    )  # fmt: skip


def add_parser(subparsers) -> None:
    """Add ``flocking view``, and ``--ui`` to ``flocking gcs`` when it is registered."""
    p = subparsers.add_parser(
        "view",
        help="replay run folders in the browser (flocking run, formation, gcs flights)",
        description=(
            "Serve a page that plays recorded runs side by side: play, pause, scrub, speed; "
            "agents coloured by FMOA case or by vehicle; obstacles; the metrics. Runs of more "
            "than 10,000 agents draw a random sample of them. Stop with Ctrl-C."
        ),
    )
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR", help="run folders (complete ones)")
    add_server_args(p)
    p.set_defaults(func=view_command, out_kind=None)
    gcs = subparsers.choices.get("gcs")
    if gcs is not None:
        add_gcs_ui(gcs)
    formation = subparsers.choices.get("formation")
    if formation is not None:
        add_formation_ui(formation)


def add_gcs_ui(p: argparse.ArgumentParser) -> None:
    """``--ui`` and its server options on ``flocking gcs``; wraps its command."""
    p.add_argument(
        "--ui", action="store_true",
        help="serve a live page of the flight (map, altitude, links, log; Land all, Hold)",
    )  # fmt: skip
    add_server_args(p, "ui-")
    fly = p.get_default("func")
    p.set_defaults(func=lambda args: gcs_with_ui(args, fly))


def check_port(port: int, flag: str) -> None:
    """Refuse a page port outside 0..65535 (0: a free one)."""
    if not 0 <= port <= 65535:
        from flocking.base.errors import UsageError

        raise UsageError(flag, f"must be from 0 to 65535, got {port}")


def add_formation_ui(p: argparse.ArgumentParser) -> None:
    """``--ui``, ``--ui-speed`` and the server options on ``flocking formation``; wraps its
    command."""
    p.add_argument(
        "--ui", action="store_true",
        help="serve a live page of the simulated formation (the flight's page, no commands)",
    )  # fmt: skip
    p.add_argument(
        "--ui-speed", type=float, default=1.0, metavar="X",
        help="with --ui: simulated seconds per wall second (default 1; 0: as fast as it runs)",
    )  # fmt: skip
    add_server_args(p, "ui-")
    fly = p.get_default("func")
    p.set_defaults(func=lambda args: formation_with_ui(args, fly))


def formation_with_ui(args, fly) -> int:
    """``flocking formation ... --ui``: the simulation streamed to the live page (see
    :mod:`flocking.ui.sim_live`)."""
    if not args.ui:
        return fly(args)
    import math

    from flocking.base.errors import UsageError
    from flocking.ui.sim_live import SimFeed

    speed = args.ui_speed
    if not (math.isfinite(speed) and speed >= 0):
        raise UsageError("--ui-speed", f"must be a finite number >= 0, got {speed}")
    feed = SimFeed(speed=speed if speed > 0 else None)
    return fly_with_page(args, fly, feed, "formation", "formation_observer")


def serve(
    host: str,
    port: int,
    token: str | None,
    host_flag: str,
    port_flag: str,
    token_flag: str,
    runs=None,
    live=None,
):
    """Check the flags, bind, start the server; returns it (its URL printed on stderr)."""  # noqa: D401
    from flocking.ui.security import check_access

    token = check_access(host, token, host_flag, token_flag)
    try:
        import aiohttp  # noqa: F401
    except ImportError as exc:
        from flocking.base.errors import UsageError

        raise UsageError(
            port_flag, f"the page needs aiohttp (pip install 'flocking[ui]'): {exc}"
        ) from None
    from flocking.ui.server import UiServer, bind

    sock = bind(host, port, port_flag)
    return UiServer(sock, host, token, runs=runs, live=live).start()


def view_command(args) -> int:
    """Run ``flocking view``: open every folder (a bad one: exit 2), serve until Ctrl-C."""
    from flocking.ui.runs import open_runs
    from flocking.ui.security import check_access

    # the flags first (cheap, and a refusal names them), then the folders
    check_port(args.port, "--port")
    check_access(args.host, args.token, "--host", "--token")
    runs = open_runs(args.run_dirs)
    server = serve(args.host, args.port, args.token, "--host", "--port", "--token", runs=runs)
    print(f"flocking view: {server.url}", file=sys.stderr, flush=True)
    try:
        threading.Event().wait()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    return 0


def gcs_with_ui(args, fly) -> int:
    """``flocking gcs ... --ui``: the flight with its live page (see :mod:`flocking.ui.live`)."""
    if not args.ui:
        return fly(args)
    from flocking.ui.live import LiveFeed

    return fly_with_page(args, fly, LiveFeed(), "gcs", "station_observer")


def fly_with_page(args, fly, feed, command: str, observer_attr: str) -> int:
    """Serve the live page of ``feed`` (``--ui-host``, ``--ui-port``, ``--ui-token``), hand the
    feed to the command as ``args.<observer_attr>``, run ``fly(args)``, stop both after."""
    server = serve(
        args.ui_host, args.ui_port, args.ui_token, "--ui-host", "--ui-port", "--ui-token",
        live=feed,
    )  # fmt: skip
    feed.attach_server(server)
    print(f"flocking {command}: live page {server.url}", file=sys.stderr, flush=True)
    setattr(args, observer_attr, feed)
    try:
        return fly(args)
    finally:
        feed.close()
        server.stop()
