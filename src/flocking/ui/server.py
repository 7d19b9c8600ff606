"""The page's server: aiohttp in a thread of its own, on a socket bound before it starts.

Routes: ``/`` (the page), ``/static/*`` (its modules), ``/api/session`` (what is shown: runs
or the live flight), ``/api/run/K/chunk/C`` (frames of run K, streamed chunk by chunk),
``/ws`` (the live frames, latest first: a slow client skips frames) and ``POST /api/command``.
Every request passes :mod:`flocking.ui.security` first; each refusal is logged.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import json
import socket
import sys
import threading
from collections.abc import Callable
from importlib import resources
from typing import Any

from flocking.base.errors import UsageError
from flocking.ui import security
from flocking.ui.runs import CHUNK

STATIC = "static"


def bind(host: str, port: int, port_flag: str = "--port") -> socket.socket:
    """A listening TCP socket on ``host:port`` (0: a free port).

    Raises
    ------
    UsageError
        The port is out of range or in use, or the address is not this machine's.
    """
    if not 0 <= port <= 65535:
        raise UsageError(port_flag, f"must be from 0 to 65535, got {port}")
    family = socket.AF_INET6 if ":" in host.strip("[]") else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    try:
        sock.bind((host.strip("[]"), port))
        sock.listen(64)
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise UsageError(
                port_flag, f"port {port} on {host} is in use; pick another, or 0 for a free one"
            ) from None
        raise UsageError(port_flag, f"cannot listen on {host}:{port}: {exc.strerror}") from None
    except (socket.gaierror, UnicodeError) as exc:
        sock.close()
        raise UsageError(port_flag, f"cannot listen on {host}:{port}: {exc}") from None
    return sock


def _static_text(name: str) -> bytes:
    return resources.files("flocking.ui").joinpath(STATIC, name).read_bytes()


class UiServer:
    """Serve the page for recorded ``runs`` or a ``live`` flight.

    Parameters
    ----------
    sock : socket.socket
        Bound and listening (see :func:`bind`).
    host : str
        The address it is bound to (for the URL and the ``Host`` check).
    token : str or None
        Required of every request when given.
    runs : list of RunSource, optional
    live : object, optional
        ``hello() -> dict`` (the first message of a live page) and
        ``command(name, sysid) -> str`` (raises ``ValueError`` for a refused command).
    log : callable(str), optional
        Where refusals and commands are logged (stderr when None).
    """

    def __init__(self, sock, host: str, token: str | None, runs=None, live=None, log=None):
        self.sock = sock
        self.host = host
        self.port = sock.getsockname()[1]
        self.token = token
        self.runs = list(runs or [])
        self.live = live
        self.log: Callable[[str], None] = log or (
            lambda m: print(f"flocking ui: {m}", file=sys.stderr, flush=True)
        )
        self.refusals: list[str] = []
        self.dropped = 0  # live frames a slow client never got (it got a later one)
        self._clients: set[asyncio.Queue] = set()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._started = threading.Event()
        self._runner = None

    @property
    def url(self) -> str:
        """The page's address, with the token when there is one."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/" + (f"?token={self.token}" if self.token else "")

    # ---------------------------------------------------------------- life
    def start(self) -> UiServer:
        """Serve in a daemon thread; returns when the server accepts connections."""
        self._thread = threading.Thread(target=self._serve, name="ui server", daemon=True)
        self._thread.start()
        self._started.wait(30.0)
        return self

    def stop(self) -> None:
        """Close every connection and stop the thread."""
        loop = self._loop
        if loop is not None and not loop.is_closed():
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(loop.stop)
        if self._thread is not None:
            self._thread.join(10.0)
        for r in self.runs:
            r.close()

    def publish(self, message: str) -> None:
        """Hand a live frame (JSON text) to every client; never waits (called from the
        station's side: a closed or slow page drops frames, the caller goes on)."""
        loop = self._loop
        if loop is None or not self._clients:
            return
        with contextlib.suppress(RuntimeError):  # the loop is closing
            loop.call_soon_threadsafe(self._fan_out, message)

    def _fan_out(self, message: str) -> None:
        for q in self._clients:
            if q.full():
                q.get_nowait()
                self.dropped += 1
            q.put_nowait(message)

    def _serve(self) -> None:
        from aiohttp import web

        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        self._loop = loop
        app = web.Application(middlewares=[self._guard])
        app.router.add_get("/", self._index)
        app.router.add_get("/static/{name}", self._static)
        app.router.add_get("/api/session", self._session)
        app.router.add_get("/api/run/{k}/chunk/{c}", self._chunk)
        app.router.add_get("/ws", self._ws)
        app.router.add_route("*", "/api/command", self._command)
        runner = web.AppRunner(app, access_log=None, handle_signals=False)
        loop.run_until_complete(runner.setup())
        loop.run_until_complete(web.SockSite(runner, self.sock).start())
        self._started.set()
        try:
            loop.run_forever()
        finally:
            loop.run_until_complete(self._close_clients())
            loop.run_until_complete(runner.cleanup())
            loop.close()

    async def _close_clients(self) -> None:
        for q in list(self._clients):
            q.put_nowait(None)
        await asyncio.sleep(0)

    # ---------------------------------------------------------------- guard
    def refuse(self, request, why: str, status: int = 403):
        """Log a refusal and answer it (``status``)."""
        from aiohttp import web

        line = f"refused {request.method} {request.path} from {request.remote}: {why}"
        self.refusals.append(line)
        self.log(line)
        return web.json_response({"ok": False, "error": why}, status=status)

    def _given_token(self, request) -> str | None:
        return (
            request.query.get("token")
            or request.headers.get(security.HEADER)
            or request.cookies.get(security.COOKIE)
        )

    async def _guard_impl(self, request, handler):
        host = request.headers.get("Host")
        if not security.host_ok(host, self.host, self.port, self.token):
            return self.refuse(request, f"Host {host!r} is not this server")
        if not security.token_ok(self.token, self._given_token(request)):
            return self.refuse(request, "no valid token", 401)
        return await handler(request)

    @property
    def _guard(self):
        from aiohttp import web

        @web.middleware
        async def guard(request, handler):
            return await self._guard_impl(request, handler)

        return guard

    # ---------------------------------------------------------------- routes
    async def _index(self, request):
        from aiohttp import web

        resp = web.Response(body=_static_text("index.html"), content_type="text/html")
        resp.headers["Cache-Control"] = "no-store"
        resp.headers["Content-Security-Policy"] = (
            "default-src 'self'; connect-src 'self' ws: wss:; img-src 'self' data:"
        )
        if self.token:
            resp.set_cookie(security.COOKIE, self.token, httponly=True, samesite="Strict")
        return resp

    async def _static(self, request):
        from aiohttp import web

        name = request.match_info["name"]
        kinds = {".js": "text/javascript", ".css": "text/css"}
        suffix = name[name.rfind(".") :] if "." in name else ""
        if "/" in name or ".." in name or suffix not in kinds:
            raise web.HTTPNotFound()
        try:
            body = _static_text(name)
        except (FileNotFoundError, IsADirectoryError):
            raise web.HTTPNotFound() from None
        return web.Response(body=body, content_type=kinds[suffix])

    async def _session(self, request):
        from aiohttp import web

        if self.live is not None:
            return web.json_response({"mode": "live", **self.live.hello()})
        return web.json_response({"mode": "replay", "runs": [r.describe() for r in self.runs]})

    async def _chunk(self, request):
        from aiohttp import web

        try:
            run = self.runs[int(request.match_info["k"])]
            c = int(request.match_info["c"])
        except (ValueError, IndexError):
            raise web.HTTPNotFound() from None
        if not 0 <= c * CHUNK < max(len(run.t), 1):
            raise web.HTTPNotFound()
        data = await asyncio.get_running_loop().run_in_executor(None, run.chunk_bytes, c)
        return web.Response(body=data, content_type="application/octet-stream")

    async def _ws(self, request):
        from aiohttp import WSMsgType, web

        if self.live is None:
            raise web.HTTPNotFound()
        if not security.origin_ok(request.headers.get("Origin"), request.headers.get("Host")):
            return self.refuse(request, f"Origin {request.headers.get('Origin')!r}")
        ws = web.WebSocketResponse(heartbeat=10.0)
        await ws.prepare(request)
        q: asyncio.Queue = asyncio.Queue(maxsize=1)
        self._clients.add(q)

        async def drain():  # the client says nothing; read to see it close
            async for msg in ws:
                if msg.type in (WSMsgType.CLOSE, WSMsgType.ERROR):
                    break
            q.put_nowait(None) if not q.full() else None

        reader = asyncio.ensure_future(drain())
        try:
            while not ws.closed:
                message = await q.get()
                if message is None:
                    break
                await ws.send_str(message)
        except (ConnectionError, RuntimeError):
            pass
        finally:
            self._clients.discard(q)
            reader.cancel()
            await ws.close()
        return ws

    async def _command(self, request):
        from aiohttp import web

        if request.method != "POST":
            return self.refuse(request, "commands are POST only", 405)
        origin = request.headers.get("Origin")
        if not security.origin_ok(origin, request.headers.get("Host")):
            return self.refuse(request, f"Origin {origin!r} is not this page's")
        if self.live is None:
            return self.refuse(request, "nothing to command (a recorded run)", 404)
        try:
            body: dict[str, Any] = await request.json()
            name = str(body["command"])
            sysid = body.get("sysid")
            sysid = None if sysid is None else int(sysid)
        except (ValueError, KeyError, TypeError):
            return self.refuse(request, "a command is JSON {command, sysid}", 400)
        try:
            said = await asyncio.get_running_loop().run_in_executor(
                None, self.live.command, name, sysid
            )
        except ValueError as exc:
            return self.refuse(request, str(exc), 400)
        self.log(f"command from the page: {said}")
        return web.json_response({"ok": True, "said": said})


def dumps(obj: Any) -> str:
    """Strict JSON (NaN and infinities as null)."""
    from flocking.runs.io import jsonable

    return json.dumps(jsonable(obj), allow_nan=False, separators=(",", ":"))
