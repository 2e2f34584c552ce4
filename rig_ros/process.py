"""The one owner of a process's stop signals: SIGINT, SIGTERM and SIGHUP only set a flag.

Python's default SIGINT handler raises KeyboardInterrupt wherever the main thread happens to be
(inside an executor's callback, an import, an MCAP write), and rclpy's handler also shuts the
context down under the running callbacks; a SIGHUP (the terminal closed) or a SIGTERM kills a
plain Python program on the spot. :class:`Shutdown` replaces all three: a signal records its
number and returns (no exception, no lock, no I/O: a Python handler runs between two bytecodes of
the main thread, which may hold any lock). The process's loop checks :attr:`Shutdown.requested`
at least every ``POLL_S``, lets the work in hand finish, then tears down in a fixed order: threads
joined with a bound, files finalized once, ROS entities destroyed, the context shut down. Further
signals are counted and ignored, so finalization is never cut short (SIGKILL remains for a
process that hangs).

Who uses it: both nodes (with ``rclpy.init(..., signal_handler_options=SignalHandlerOptions.NO)``;
their console scripts take the signals before the nodes' imports, see :mod:`rig_sim.ros`),
``spinrig pipeline`` (which forwards what it receives to its nodes) and ``spinrig view``.
Standard library only: the CLI loads it before any ROS import. Child processes get
:func:`die_with_parent` as ``preexec_fn``.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import fcntl
import os
import re
import signal
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from types import FrameType, TracebackType
from typing import Any, NoReturn

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
"""Signals that ask a process to stop cleanly."""
POLL_S = 0.1
"""Longest time between two checks of the flag in a waiting loop [s]: the delay between a signal
and the start of the shutdown."""
PR_SET_PDEATHSIG = 1
"""prctl option from <linux/prctl.h>: the signal the child receives when its parent dies."""
FINALIZING_MARK = "finalizing the files (further stop signals are ignored)"
"""Logged, after the signal's name, when a stop signal has ended a node's spin."""
EXIT_INTERRUPTED = 130
"""Exit code of a command cut short by a signal (128 + SIGINT, the shells' convention)."""

SHM_DIR = Path("/dev/shm")
FASTDDS_SEGMENT_LOCK = re.compile(r"fastrtps_[0-9a-z]{16}_el")
"""The lock file of a Fast DDS shared-memory segment: ``fastrtps_<16 random characters>`` (the
segment, ~0.5 MB) and ``..._el``, which its process holds an exclusive flock on while it lives."""
FASTDDS_PORT = re.compile(r"fastrtps_port([0-9]+)")
"""A Fast DDS shared-memory port ``fastrtps_port<N>`` (a participant's receive queue, ~50 kB),
named after the RTPS port number N of its participant. A port outlives its participant and is
reused by the next one of that number, so ports do not pile up; but one whose creator was killed
before it finished (empty, or sized with boost's segment header still not "initialized") stays
so, and Fast DDS's open of it spins until it is (eProsima/Fast-DDS#3878): the next participant
to take that number would hang in ``rclpy.init`` for good, deaf to SIGINT and SIGTERM."""
SEGMENT_INITIALIZED = 2
"""boost.interprocess's state of a finished segment, the little-endian uint32 at offset 0 of the
file (0 uninitialized, 1 initializing, 2 initialized, 3 corrupted)."""
RTPS_PORT_BASE, RTPS_DOMAIN_GAIN, RTPS_PARTICIPANT_GAIN, RTPS_DISCOVERY_OFFSET = 7400, 250, 2, 10
"""RTPS port mapping (spec 2.2, 9.6.1.1): participant p of domain d receives discovery traffic on
UDP port BASE + DOMAIN_GAIN d + DISCOVERY_OFFSET + PARTICIPANT_GAIN p, user traffic on the next
one; a participant binds its discovery port before it creates its shared-memory port."""
PROC_NET_UDP = (Path("/proc/net/udp"), Path("/proc/net/udp6"))
FILE_TIME_MARGIN_S = 0.1
"""An unfinished port younger than this [s] is left alone even if no socket holds its participant's
discovery port: file times come from the kernel's coarse clock (up to a tick, 4-10 ms, behind
``time.time()``), and the sockets are read after the clock."""
DEAD_SEGMENT_MIN_AGE_S = 5.0
"""A segment counts as dead only if its lock file is at least this old [s]: a process creates the
lock file and locks it at once, so an unlocked one that old belongs to no process."""
CLEAN_SHM_ENV = "SPINRIG_CLEAN_SHM"
"""Environment variable by which a user asks the nodes to run :func:`remove_dead_segments` before
``rclpy.init`` (``1``, ``true``, ``yes`` or ``on``); unset, no node deletes any file in /dev/shm."""

_prctl = ctypes.CDLL(None, use_errno=True).prctl if sys.platform.startswith("linux") else None
"""Looked up here, in the parent: a child between fork and exec must not load libraries."""


class Shutdown:
    """The stop request of this process: the first stop signal received, and how many came.

    Use :meth:`install` once per process (a context manager restores the previous handlers), then
    test :attr:`requested` in the main loop; :meth:`sleep` waits in steps of ``POLL_S``."""

    def __init__(self) -> None:
        self.signum: int | None = None
        """The first stop signal received (None: none yet)."""
        self.count = 0
        """Stop signals received in all."""
        self._previous: dict[int, Any] = {}
        """Handler of each owned signal before :meth:`install` (what ``signal.signal`` returned)."""

    @classmethod
    def install(cls, signals: tuple[int, ...] = STOP_SIGNALS) -> Shutdown:
        """A Shutdown owning ``signals`` from now on (call from the main thread)."""
        shutdown = cls()
        for signum in signals:
            shutdown._previous[signum] = signal.signal(signum, shutdown._on_signal)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, signals)  # held by die_with_parent(hold_stop_signals=True)
        return shutdown

    def _on_signal(self, signum: int, _frame: FrameType | None) -> None:
        if self.signum is None:
            self.signum = signum
        self.count += 1

    def request(self, signum: int = signal.SIGTERM) -> None:
        """Ask for the stop from within the process (as that signal would)."""
        self._on_signal(signum, None)

    @property
    def requested(self) -> bool:
        return self.signum is not None

    @property
    def name(self) -> str | None:
        """``SIGINT``, ``SIGTERM``, ... of the first signal; None before one came."""
        return None if self.signum is None else signal.Signals(self.signum).name

    def sleep(self, seconds: float) -> bool:
        """Wait ``seconds`` or until a stop is requested (within ``POLL_S``); True if it was."""
        deadline = time.monotonic() + seconds
        while not self.requested:
            left = deadline - time.monotonic()
            if left <= 0.0:
                return False
            time.sleep(min(left, POLL_S))
        return True

    def ignore_from_now(self) -> None:
        """Ignore the owned signals for the rest of the process, its exit included: the interpreter,
        as it finalizes, gives each signal with a Python handler its default action back (a Ctrl-C
        then kills it), but leaves an ignored one ignored."""
        for signum in self._previous:
            signal.signal(signum, signal.SIG_IGN)

    def restore(self) -> None:
        """Give the signals back to the handlers they had before :meth:`install`."""
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()

    def __enter__(self) -> Shutdown:
        return self

    def __exit__(self, _type: type[BaseException] | None, _value: BaseException | None,
                 _traceback: TracebackType | None) -> None:
        self.restore()


def exit_now(code: int) -> NoReturn:
    """End the process with exit ``code`` once its files are finalized and ROS is torn down: the
    atexit handlers run and stdout and stderr are flushed, but the interpreter's teardown of its
    modules is skipped (``os._exit``). That teardown was most of a node's exit (measured after the
    last atexit handler on a loaded 2-core machine: 0.3 s for rclpy alone, 0.9-2.0 s for the
    analysis node's rclpy, NumPy, SciPy, Numba and Rerun; all of ROS's own teardown, executor,
    node and context, took under 0.1 s), and it grows with the load. The nodes' console scripts
    end so; their threads are daemons and hold nothing that must be released."""
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):  # closed, or a broken pipe: nothing more to say
            stream.flush()
    os._exit(code)


def die_with_parent(signum: int = signal.SIGTERM, hold_stop_signals: bool = False) -> Callable[[], None]:
    """A ``preexec_fn`` for a child process (Linux): the child gets ``signum`` when this process
    dies, however it dies (SIGKILL included); a child whose parent is gone already gets it at once.
    Call it in the parent (it notes the parent's id).

    ``hold_stop_signals``: the child starts with the stop signals blocked (the mask survives
    ``exec``); for a child that calls :meth:`Shutdown.install`, which unblocks them: a stop sent
    while its interpreter starts up is delivered once its handler is in place, never to Python's
    default one (a KeyboardInterrupt traceback)."""
    parent = os.getpid()

    def in_child() -> None:
        if hold_stop_signals:
            signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
        if _prctl is None:
            return
        _prctl(PR_SET_PDEATHSIG, signum)
        if os.getppid() != parent:  # the parent died before the prctl: nobody would send it
            os.kill(os.getpid(), signum)

    return in_child


def remove_dead_segments(log: Callable[[str], object] | None = None, shm_dir: Path = SHM_DIR,
                         min_age_s: float = DEAD_SEGMENT_MIN_AGE_S) -> list[str]:
    """Delete the Fast DDS shared-memory segments whose process is gone (killed by SIGKILL or
    crashed: a clean exit removes its own, Fast DDS never removes another's); the names removed,
    and with ``log`` one line saying how many, if any.

    Dead means: the segment's lock file is held by nobody (an exclusive ``flock`` succeeds) and is
    older than ``min_age_s``, the same test as Fast DDS's ``fastdds shm clean``; for a port
    (:data:`FASTDDS_PORT`): not initialized, and older than ``min_age_s`` or, if no socket holds its
    participant's discovery port (its creator is gone), than :data:`FILE_TIME_MARGIN_S`. Only
    when a user asks: the nodes before ``rclpy.init`` with :data:`CLEAN_SHM_ENV` set,
    ``spinrig play --clean-shm`` too, ``spinrig pipeline --clean-shm`` in its nodes (it sets the
    variable) and after they exit. The files may be another program's: ``fastdds shm clean`` is Fast DDS's
    own cleaner."""
    now = time.time()
    bound = _bound_udp_ports()
    removed = []
    for port in sorted(shm_dir.glob("fastrtps_port*")):
        match = FASTDDS_PORT.fullmatch(port.name)
        if match is None:
            continue
        creator_alive = _discovery_port(int(match[1])) in bound
        if _remove_if_unfinished(port, created_before=now - (min_age_s if creator_alive else FILE_TIME_MARGIN_S)):
            removed.append(port.name)
    for lock in sorted(shm_dir.glob("fastrtps_*_el")):
        if not FASTDDS_SEGMENT_LOCK.fullmatch(lock.name):
            continue
        try:
            if now - lock.stat().st_mtime < min_age_s or _locked(lock):
                continue
        except FileNotFoundError:  # removed meanwhile by its process or another cleaner
            continue
        segment = lock.with_name(lock.name.removesuffix("_el"))
        with contextlib.suppress(FileNotFoundError):
            segment.unlink()
        with contextlib.suppress(FileNotFoundError):
            lock.unlink()
        removed.append(segment.name)
    if removed and log is not None:
        log(f"removed {len(removed)} Fast DDS shared-memory segments left by dead processes in {shm_dir}")
    return removed


def clean_shm_requested(environ: Mapping[str, str] = os.environ) -> bool:
    """Whether :data:`CLEAN_SHM_ENV` asks for :func:`remove_dead_segments`."""
    return environ.get(CLEAN_SHM_ENV, "").strip().lower() in {"1", "true", "yes", "on"}


def _remove_if_unfinished(port: Path, created_before: float) -> bool:
    """Delete ``port`` if its segment is not initialized (empty, or its header says otherwise) and
    its file older than ``created_before`` [s, epoch]."""
    try:
        if port.stat().st_mtime >= created_before:
            return False
        with open(port, "rb") as file:
            if int.from_bytes(file.read(4).ljust(4, b"\0"), "little") == SEGMENT_INITIALIZED:
                return False
        port.unlink()
    except FileNotFoundError:  # removed meanwhile by another cleaner
        return False
    return True


def _discovery_port(number: int) -> int:
    """The UDP discovery port of the participant that RTPS port ``number`` belongs to."""
    offset = (number - RTPS_PORT_BASE) % RTPS_DOMAIN_GAIN - RTPS_DISCOVERY_OFFSET
    return number - offset % RTPS_PARTICIPANT_GAIN


def _bound_udp_ports() -> set[int]:
    """Local port of every UDP socket of this network namespace (``/proc/net/udp``, ``udp6``)."""
    ports = set()
    for table in PROC_NET_UDP:
        with contextlib.suppress(OSError):
            for line in table.read_text().splitlines()[1:]:
                ports.add(int(line.split()[1].rsplit(":", 1)[1], 16))
    return ports


def _locked(path: Path) -> bool:
    """True if some process holds a flock on ``path`` (checked by trying an exclusive one)."""
    with open(path, "rb") as file:
        try:
            fcntl.flock(file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
    return False  # closing the file released the trial lock
