"""A node's process ends once its files are finalized (issue 21, item 4): the console scripts end
with ``rig_ros.process.exit_now``, which runs the atexit handlers and flushes stdio but skips the
interpreter's teardown of its modules. That teardown was most of a node's exit: 1.8 s of the
analysis node's 1.9 s from SIGINT to exit (files finalized at 0.1 s), measured at load 4-7 on 2
cores; 0.1-0.3 s with exit_now (docs/performance.md, Stopping)."""

import subprocess
import sys

SCRIPT = """
import atexit, sys
from rig_ros.process import exit_now

class Teardown:
    def __del__(self):
        print("module teardown ran", flush=True)

kept = Teardown()  # a module global: deleted by the interpreter's teardown
atexit.register(lambda: print("atexit ran"))
sys.stdout.write("buffered, no newline")
exit_now(3)
"""


def test_exit_now_runs_the_atexit_handlers_flushes_and_skips_the_module_teardown():
    proc = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 3, proc.stderr
    assert "buffered, no newline" in proc.stdout and "atexit ran" in proc.stdout
    assert "module teardown ran" not in proc.stdout


def test_without_it_the_teardown_runs():
    """The check above can fail: the same script ended by sys.exit runs the teardown."""
    script = SCRIPT.replace("exit_now(3)", "sys.exit(3)")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 3 and "module teardown ran" in proc.stdout, proc.stdout + proc.stderr
