"""A Ctrl-C swallowed by a C callback reaches the main thread, without a traceback."""

from __future__ import annotations

import subprocess
import sys

SCRIPT = """
import signal, sys, time
from flocking import cli
# Ctrl-C as in a terminal: a parent started in the background (`make test &` in a shell without
# job control) passes SIGINT on ignored, and then no interrupt reaches Python at all
signal.signal(signal.SIGINT, signal.default_int_handler)
cli.install_interrupt_delivery()

class Swallowed:
    def __del__(self):  # the interpreter hands this to sys.unraisablehook
        raise KeyboardInterrupt

try:
    for _ in range(20):  # a Ctrl-C swallowed in a C callback, as numba's compiler does
        Swallowed()
        time.sleep(0.01)
    while True:  # it arrives a moment later, however loaded the machine: no time window here
        time.sleep(0.01)
except KeyboardInterrupt:
    print("interrupted")
"""


def test_a_swallowed_ctrl_c_interrupts_the_main_thread_quietly():
    for _ in range(5):
        # the timeout only guards against a hang: an interrupt never delivered
        res = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                             timeout=120)  # fmt: skip
        assert res.stdout.strip() == "interrupted", res.stdout + res.stderr
        assert "Traceback" not in res.stderr and "Exception ignored" not in res.stderr, res.stderr
