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


def add_gcs_ui(p: argparse.ArgumentParser) -> None:
    """``--ui`` and its server options on ``flocking gcs``; wraps its command."""
    p.add_argument(
        "--ui", action="store_true",
        help="serve a live page of the flight (map, altitude, links, log; Land all, Hold)",
    )  # fmt: skip
    add_server_args(p, "ui-")
    fly = p.get_default("func")
    p.set_defaults(func=lambda args: gcs_with_ui(args, fly))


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

    feed = LiveFeed()
    server = serve(
        args.ui_host, args.ui_port, args.ui_token, "--ui-host", "--ui-port", "--ui-token",
        live=feed,
    )  # fmt: skip
    feed.attach_server(server)
    print(f"flocking gcs: live page {server.url}", file=sys.stderr, flush=True)
    args.station_observer = feed
    try:
        return fly(args)
    finally:
        feed.close()
        server.stop()
