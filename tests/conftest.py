"""Test-wide guards and the test tiers (docs/development.md, "Test tiers").

DDS must never leave this machine: before anything can import rclpy, force localhost-only
discovery, a ROS domain of this process's own and a log directory inside the run's temporary
directory. Every subprocess a test starts inherits this environment (use ``ros_env``).

The domain: ``$SPINRIG_DOMAIN_ID`` (else one derived from the run) plus the pytest-xdist worker's
index, wrapped into 1..101, so the workers of one run never share a domain.

Markers set here, from what a test uses (its code, its fixtures' and the test-side helpers
they call, transitively): ``ros`` for a test that starts a ROS node (in a subprocess or
in-process), ``process`` for one that starts a subprocess. The fast tier is ``not ros and not
process and not slow``. Tests that share a module-scoped fixture (or an ``xdist_group``) form one
xdist group (the fixture then runs once, on one worker); the longest modules are scheduled first.
"""

from __future__ import annotations

import datetime
import functools
import inspect
import os
import shutil
import tempfile
import types
import zlib
from pathlib import Path

import pytest

TESTS_DIR = Path(__file__).resolve().parent
DOMAINS = 101
"""ROS domains the runs use: 1..DOMAINS."""
ROS_NAMES = frozenset({"RosProbe", "NodeProcess", "rclpy"})
"""Names whose use means the test runs a ROS node (a probe, a node subprocess, rclpy itself)."""
PROCESS_NAMES = frozenset({"subprocess", "Popen", "NodeProcess", "saving_viewer", "local_cluster"})
"""Names whose use means the test starts a subprocess (local_cluster: Dask worker processes)."""
SUBPROCESS_FIXTURES = frozenset({"ros_env"})
"""Fixtures that exist to start subprocesses (ROS nodes or programs that start them)."""
FIRST = ("test_damage.py", "test_colcon.py", "test_paper.py", "test_json_output.py", "test_signals.py",
         "test_examples.py", "test_first_start.py", "test_lint.py", "test_analysis_node.py", "test_inputs.py",
         "test_rig_node.py", "test_calibration.py")
"""Modules scheduled before the others, those with the longest tests or groups first (measured
with --junitxml on 4 workers), so that no long one starts last and holds up the run's end."""


def _worker_index() -> int:
    """pytest-xdist's worker number (``gw3`` -> 3); 0 outside xdist."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    return int(worker[2:]) if worker.startswith("gw") and worker[2:].isdigit() else 0


def _base_domain() -> int:
    """``$SPINRIG_DOMAIN_ID``; else one per run: from xdist's run id (the same in every worker),
    or this process's id."""
    given = os.environ.get("SPINRIG_DOMAIN_ID")
    if given:
        return int(given)
    run = os.environ.get("PYTEST_XDIST_TESTRUNUID")
    return (zlib.crc32(run.encode()) if run else os.getpid()) % DOMAINS + 1


def worker_domain(base: int, worker: int) -> int:
    """Domain of worker ``worker`` of a run based at ``base``: distinct for up to DOMAINS workers."""
    return (base - 1 + worker) % DOMAINS + 1


_RUN_DIR = Path(tempfile.mkdtemp(prefix="spinrig-tests-", dir=os.environ.get("SPINRIG_TEST_RUN_DIR")))
"""This process's run directory; an xdist worker's lies inside the controller's."""
os.environ.setdefault("SPINRIG_TEST_RUN_DIR", str(_RUN_DIR))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ["ROS_DOMAIN_ID"] = str(worker_domain(_base_domain(), _worker_index()))
os.environ["ROS_LOG_DIR"] = str(_RUN_DIR / "ros-log")
os.environ.setdefault("SPINRIG_SIGNAL_SEED", datetime.datetime.now(datetime.UTC).strftime("%Y%m%d"))
"""tests/test_signals.py's sample of moments: a new one each day unless given (printed in the header)."""


@pytest.fixture(scope="session")
def run_dir() -> Path:
    """Temporary directory of this test process (ROS logs live here too); removed at the end
    unless a test failed."""
    return _RUN_DIR


@pytest.fixture(scope="session")
def ros_env() -> dict[str, str]:
    """Environment for subprocesses: the full current one (the rclpy wheels need LD_LIBRARY_PATH)
    with the DDS guard re-asserted."""
    env = dict(os.environ)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    return env


def pytest_report_header(config: pytest.Config) -> str:
    return (f"ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']} (+ worker index under xdist); "
            f"signal moments: SPINRIG_SIGNAL_SEED={os.environ['SPINRIG_SIGNAL_SEED']} "
            f"SPINRIG_SIGNAL_SAMPLE={os.environ.get('SPINRIG_SIGNAL_SAMPLE', 'default')}")


# ---- markers and scheduling ------------------------------------------------------------------


def _test_side(obj: object) -> bool:
    """Whether a function or class is defined under tests/ (not pytest's, not the product's)."""
    try:
        return _under_tests(inspect.getfile(obj))  # type: ignore[arg-type]
    except (TypeError, OSError):
        return False


@functools.cache
def _under_tests(filename: str) -> bool:
    return Path(filename).resolve().is_relative_to(TESTS_DIR)


def _code_names(code: types.CodeType) -> set[str]:
    """Global and attribute names a code object uses, its nested functions and lambdas included."""
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _code_names(const)
    return names


def _functions_of(obj: object) -> list[types.FunctionType]:
    if isinstance(obj, types.FunctionType):
        return [obj]
    if isinstance(obj, type):
        found = []
        for member in vars(obj).values():
            member = getattr(member, "__func__", None) or getattr(member, "fget", None) or member
            if isinstance(member, types.FunctionType):
                found.append(member)
        return found
    return []


def used_names(function: types.FunctionType, seen: set[types.FunctionType] | None = None) -> set[str]:
    """Names ``function`` uses, with those of the test-side functions and classes it names,
    transitively."""
    seen = set() if seen is None else seen
    function = inspect.unwrap(function)
    if function in seen or not isinstance(function, types.FunctionType):
        return set()
    seen.add(function)
    names = _code_names(function.__code__)
    for name in list(names):
        target = function.__globals__.get(name)
        if target is not None and _test_side(target):
            for member in _functions_of(target):
                names |= used_names(member, seen)
    return names


def _test_names(item: pytest.Function) -> set[str]:
    names = used_names(item.function)
    seen: set[types.FunctionType] = set()
    for definitions in item._fixtureinfo.name2fixturedefs.values():
        func = definitions[-1].func
        if _test_side(func):
            names |= used_names(func, seen)  # type: ignore[arg-type]
    return names


def _groups(items: list[pytest.Function]) -> dict[pytest.Function, str]:
    """One xdist group per set of tests linked by a module-scoped fixture of their module or by
    an ``xdist_group`` of their own (the group's fixtures then run once, on one worker)."""
    parent: dict[str, str] = {}

    def root(key: str) -> str:
        while parent.setdefault(key, key) != key:
            key = parent[key]
        return key

    linked: dict[pytest.Function, list[str]] = {}
    for item in items:
        keys = [f"{item.module.__name__}:{name}" for name, definitions in item._fixtureinfo.name2fixturedefs.items()
                if definitions[-1].scope == "module"]
        keys += [str(mark.args[0] if mark.args else mark.kwargs.get("name", "default"))
                 for mark in item.iter_markers("xdist_group")]
        if keys:
            linked[item] = keys
            for key in keys[1:]:
                parent[root(key)] = root(keys[0])
    return {item: root(keys[0]) for item, keys in linked.items()}


def _schedule_rank(item: pytest.Item) -> int:
    name = item.path.name
    return FIRST.index(name) if name in FIRST else len(FIRST)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    functions = [item for item in items if isinstance(item, pytest.Function)]
    for item in functions:
        names = _test_names(item)
        subprocess_fixture = bool(SUBPROCESS_FIXTURES & set(item.fixturenames))
        if names & ROS_NAMES or subprocess_fixture:
            item.add_marker(pytest.mark.ros)
        if names & PROCESS_NAMES or subprocess_fixture:
            item.add_marker(pytest.mark.process)
    for item, group in _groups(functions).items():
        item.own_markers = [mark for mark in item.own_markers if mark.name != "xdist_group"]
        item.add_marker(pytest.mark.xdist_group(group))
    items.sort(key=_schedule_rank)  # stable: each module's own order stays


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Remove this process's run directory (the controller's holds its workers') unless a test
    failed: then the ROS logs stay, and the controller names the directory."""
    if session.testsfailed or exitstatus not in (pytest.ExitCode.OK, pytest.ExitCode.NO_TESTS_COLLECTED):
        print(f"\nspinrig: kept {_RUN_DIR} (ROS logs of this test process and its workers)")
    else:
        shutil.rmtree(_RUN_DIR, ignore_errors=True)
