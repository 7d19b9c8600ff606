"""A MAVLink connection and the one thread that may touch it.

pymavlink connections are not thread-safe (a concurrent recv and write raise "Set changed
size during iteration"), so each connection gets one I/O thread: it reads and parses, hands
every message to ``on_message``, calls ``on_tick`` between reads, and is the only caller of
``send``. Other threads queue messages with :meth:`MavEndpoint.post`.

The loop is paced by a :class:`~flocking.base.clock.Clock`'s I/O pacer: on a wall clock it
waits up to ``poll`` for input; on a lockstep clock it polls without waiting and then waits
in the clock for the next change (so mission time moves only once every message sent has
been read and handled).
"""

from __future__ import annotations

import contextlib
import logging
import queue
import threading
import time
from collections.abc import Callable

from flocking.base.clock import INF, Clock, WallClock
from flocking.mavlink import mav

log = logging.getLogger(__name__)


class MavEndpoint:
    """One pymavlink connection served by one I/O thread.

    Parameters
    ----------
    url : str
        pymavlink connection string (``udpin:``, ``udpout:``, ``tcp:``, ``tcpin:``, serial).
    source_system, source_component : int
        This end's ids.
    on_message : callable(endpoint, msg)
        Called in the I/O thread for every decoded message (bad data is counted, not passed).
    on_tick : callable(endpoint) -> float or None, or None
        Called in the I/O thread after every read (at least every ``poll`` seconds); returns
        the mission time [s] by which it must run again (None: after the next input).
    on_sent : callable(endpoint, msg) or None
        Called in the I/O thread after every message written (for logs such as the .tlog).
    poll : float, [s] wall
        Longest wait for input before ``on_tick`` runs (wall clock).
    clock : Clock or None
        Mission time (a wall clock when None).
    on_fault : callable(thread name, exception) or None
        Told of an unexpected exception that stops the I/O thread (from that thread), instead
        of its being logged; the exception is kept in :attr:`error` either way.
    """

    def __init__(
        self,
        url: str,
        source_system: int,
        source_component: int,
        on_message: Callable,
        on_tick: Callable | None = None,
        on_sent: Callable | None = None,
        poll: float = 0.005,
        baud: int = 57600,
        name: str = "mavlink",
        clock: Clock | None = None,
        on_fault: Callable[[str, BaseException], object] | None = None,
    ):
        self.url = url
        self.conn = mav.connect(url, source_system, source_component, baud=baud)
        self.on_message = on_message
        self.on_tick = on_tick
        self.on_sent = on_sent
        self.poll = poll
        self.name = name
        self.clock = clock if clock is not None else WallClock()
        self._io = None
        self.bad_data = 0
        self.bytes_in = 0
        self.received = 0
        self.sent = 0
        self._outbox: queue.SimpleQueue = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"{name} I/O", daemon=True)
        self.error: BaseException | None = None
        self.on_fault = on_fault

    @property
    def mav(self):
        """The connection's MAVLink codec (ids, sequence numbers, signing state)."""
        return self.conn.mav

    def start(self) -> MavEndpoint:
        """Start the I/O thread; returns the endpoint, for chaining."""
        self._io = self.clock.io(f"{self.name} I/O", self.poll)
        self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the I/O thread and close the connection."""
        self._stop.set()
        if self._io is not None:
            self._io.close()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout)
        with contextlib.suppress(OSError):
            self.conn.close()

    @property
    def alive(self) -> bool:
        """Whether the I/O thread is running."""
        return self._thread.is_alive()

    def post(self, msg) -> None:
        """Queue a message for the I/O thread to send (safe from any thread)."""
        self._outbox.put(msg)
        if self._io is not None:
            self._io.kick()

    def call(self, fn, timeout: float = 5.0) -> None:
        """Run ``fn(endpoint)`` in the I/O thread and wait for it (e.g. to change signing)."""
        done = threading.Event()
        result: list = []

        def run(ep):
            try:
                fn(ep)
            except Exception as exc:
                result.append(exc)
            done.set()

        self.post(run)
        if not done.wait(timeout):
            raise TimeoutError(f"{self.name}: the I/O thread did not run the call")
        if result:
            raise result[0]

    def send(self, msg) -> None:
        """Write a message now. Only from the I/O thread (inside on_message / on_tick)."""
        self.conn.mav.send(msg)
        self.sent += 1
        if self.on_sent is not None:
            self.on_sent(self, msg)

    def _read(self, timeout: float) -> list | None:
        """Messages read (waiting up to ``timeout`` [s wall]); None after a socket error."""
        try:
            if not self.conn.select(timeout):
                return []
            data = self.conn.recv(65536)
        except OSError:
            if timeout > 0:
                time.sleep(timeout)
            return None
        if not data:
            return []
        if isinstance(data, str):
            data = data.encode("latin-1")
        self.bytes_in += len(data)
        msgs = []
        try:
            m = self.conn.mav.parse_char(data)
            while m is not None:
                msgs.append(m)
                m = self.conn.mav.parse_char(b"")
        except mav.mavlink.MAVError:
            self.bad_data += 1
        return msgs

    def _run(self) -> None:
        io = self._io
        try:
            while not self._stop.is_set():
                token = io.begin()
                before = (self.bytes_in, self.sent)
                msgs = self._read(io.read_timeout)
                busy = msgs is None  # a socket error: look again before calling it idle
                for msg in msgs or ():
                    if msg.get_type() == "BAD_DATA":
                        self.bad_data += 1
                        continue
                    self.received += 1
                    self.on_message(self, msg)
                while True:
                    try:
                        out = self._outbox.get_nowait()
                    except queue.Empty:
                        break
                    busy = True
                    if callable(out):
                        out(self)
                    else:
                        self.send(out)
                wake = None
                if self.on_tick is not None:
                    wake = self.on_tick(self)
                busy = busy or before != (self.bytes_in, self.sent)
                io.end(token, busy, INF if wake is None else wake)
        except Exception as exc:  # the thread must not die silently
            self.error = exc
            if self.on_fault is not None:
                self.on_fault(f"{self.name} I/O", exc)
            else:
                log.exception("%s I/O thread stopped", self.name)
        finally:
            io.close()
