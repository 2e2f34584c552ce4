"""Someone else's Rerun viewer, for the tests that send into one: rerun saving what it receives."""

from __future__ import annotations

import signal
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from rig_analysis import viewer

STOP_TIMEOUT_S = 120.0
"""Failure guard for the viewer to exit after its SIGINT [s]."""


def _default_sigint() -> None:
    """In the child before exec: SIGINT's default action (terminate). rerun installs no handler
    of its own and keeps an inherited disposition, and a test run started as a shell's background
    job inherits SIGINT ignored (POSIX), which would make the viewer deaf to its Ctrl-C."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@contextmanager
def saving_viewer(port: int, path: Path) -> Iterator[None]:
    """``rerun --bind 127.0.0.1 --port PORT --save PATH``, accepting connections on entry; on exit
    stopped with SIGINT, as its user would, and waited for (killed if it outlives the guard, so no
    viewer keeps its port after a failed test)."""
    server = subprocess.Popen([str(viewer.rerun_binary()), "--bind", viewer.HOST, "--port", str(port),
                               "--save", str(path)], stderr=subprocess.DEVNULL, preexec_fn=_default_sigint)
    try:
        viewer.Viewer(server, port, None).wait_ready()
        yield
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(STOP_TIMEOUT_S)
        finally:
            if server.poll() is None:
                server.kill()
                server.wait()
