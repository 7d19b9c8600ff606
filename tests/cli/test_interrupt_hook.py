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


MASKED = """
import argparse, os, signal, sys, time
from flocking import cli
signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal (see above)

def command(args):
    if args.interrupt:
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(5)
        except KeyboardInterrupt:
            pass  # a library caught it (matplotlib's C converters do) ...
    raise ValueError("Invalid bounding box")  # ... and raised its own error instead

parser = argparse.ArgumentParser()
parser.add_argument("--interrupt", action="store_true")
parser.set_defaults(func=command)
cli.build_parser = lambda command_name: parser
sys.exit(cli.main(sys.argv[1:]))
"""


def test_an_interrupt_a_library_turned_into_its_own_error_is_still_an_interrupt():
    res = subprocess.run([sys.executable, "-c", MASKED, "--interrupt"], capture_output=True,
                         text=True, timeout=120)  # fmt: skip
    assert res.returncode == 130, res.stderr
    assert res.stderr.strip() == "flocking: interrupted"
    # without the interrupt the same error is an internal error
    res = subprocess.run([sys.executable, "-c", MASKED], capture_output=True, text=True,
                         timeout=120)  # fmt: skip
    assert res.returncode == 1 and "internal error: ValueError" in res.stderr, res.stderr
