"""The launch files (ros/<pkg>/launch/): what they describe, and that the nodes accept it (issue 12).

``launch`` and ``launch_ros`` are not on PyPI, so the XML files are read with ElementTree and the
Python files run against a minimal fake of the launch API that records what they build. Both are
reduced to one description (arguments, nodes with parameters and remappings, includes; launch
substitutions written in the XML syntax, ``$(var ns)``) and must agree. The nodes are then started
as ``launch_ros`` starts them (``-r __ns:=``, a parameters file, ``-r from:=to``) from the
executables ``ros2 run`` finds, and a probe checks their names, parameter values and types, topics
and remappings. ``ros2 launch`` itself was checked by hand (docs/ros2-workspace.md).
"""

from __future__ import annotations

import contextlib
import json
import re
import runpy
import signal
import sys
import types
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import parameter_value_to_python

from rig_analysis.log_clock import SIM
from rig_analysis.recording.mcap_metadata import CLOCK_METADATA
from rig_analysis.recording.mcap_reader import read_recording
from rig_analysis.recording.records import RecordingError
from rig_analysis.session import READY_MARK
from rig_ros.interface import DIAGNOSTIC_ARRAY, NAMESPACE_KEY, decode, decode_attitude
from rig_sim.ros.settings import NodeSettings

from ros_helpers import NodeProcess, RosProbe, ament_executable, wait_until

REPOSITORY = Path(__file__).resolve().parent.parent
LAUNCH_FILES = {
    "rig_sim": ["rig.launch"],
    "rig_analysis": ["analysis.launch", "pipeline.launch"],
}
"""Launch files of each package (each as .py and .xml), in ros/<pkg>/launch/."""
START_TIMEOUT_S = 60.0
"""A node's start-up on a loaded machine (a deadline; the test waits for the graph)."""
ROS_TYPES = {"float": ParameterType.PARAMETER_DOUBLE, "str": ParameterType.PARAMETER_STRING,
             "bool": ParameterType.PARAMETER_BOOL}


@dataclass
class LaunchNode:
    """A ``<node>`` / ``launch_ros.actions.Node``; values in launch substitution syntax."""

    package: str
    executable: str
    namespace: str
    parameters: dict[str, tuple[str, str]]
    """name: (value, type name)"""
    remappings: list[tuple[str, str]]
    output: str
    shutdown_on_exit: bool


@dataclass
class Description:
    arguments: dict[str, tuple[str, str]] = field(default_factory=dict)
    """name: (default, description)"""
    nodes: list[LaunchNode] = field(default_factory=list)
    includes: list[tuple[str, dict[str, str]]] = field(default_factory=list)
    """(file without its .py/.xml extension, arguments)"""


def launch_path(package: str, stem: str, kind: str) -> Path:
    return REPOSITORY / "ros" / package / "launch" / f"{stem}.{kind}"


# --- XML -----------------------------------------------------------------------------------------

def describe_xml(path: Path) -> Description:
    root = ET.parse(path).getroot()
    assert root.tag == "launch", path
    described = Description()
    for element in root:
        if element.tag == "arg":
            described.arguments[element.get("name")] = (element.get("default"), element.get("description"))
        elif element.tag == "node":
            described.nodes.append(LaunchNode(
                package=element.get("pkg"), executable=element.get("exec"), namespace=element.get("namespace", ""),
                parameters={p.get("name"): (p.get("value"), p.get("type")) for p in element.findall("param")},
                remappings=[(r.get("from"), r.get("to")) for r in element.findall("remap")],
                output=element.get("output"), shutdown_on_exit=element.get("on_exit") == "shutdown"))
        elif element.tag == "include":
            described.includes.append((_strip_kind(element.get("file"), "xml"),
                                       {a.get("name"): a.get("value") for a in element.findall("arg")}))
        else:
            raise AssertionError(f"{path}: unexpected <{element.tag}>")
    return described


def _strip_kind(file: str, kind: str) -> str:
    assert file.endswith(f".launch.{kind}"), f"a .{kind} launch file includes {file}"
    return file.removesuffix(f".{kind}")


# --- Python, with a fake launch API --------------------------------------------------------------

class _Substitution:
    def __init__(self, text: str) -> None:
        self.text = text


def text(value: Any) -> str:
    """A value or substitution (or a list of them, concatenated) in launch XML syntax."""
    if isinstance(value, str):
        return value
    if isinstance(value, _Substitution):
        return value.text
    if isinstance(value, (list, tuple)):
        return "".join(text(v) for v in value)
    raise AssertionError(f"unexpected launch value {value!r}")


class _Recorded:
    """A launch action or description: its constructor arguments, kept."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs = args, kwargs


class _ParameterValue:
    def __init__(self, value: Any, *, value_type: type) -> None:
        self.value, self.value_type = value, value_type


def fake_launch_modules() -> dict[str, types.ModuleType]:
    """The parts of launch / launch_ros that our launch files use, recording what they build."""
    classes = {
        "launch": {"LaunchDescription": type("LaunchDescription", (_Recorded,), {})},
        "launch.actions": {name: type(name, (_Recorded,), {})
                           for name in ("DeclareLaunchArgument", "IncludeLaunchDescription", "Shutdown")},
        "launch.launch_description_sources": {
            "PythonLaunchDescriptionSource": type("PythonLaunchDescriptionSource", (_Recorded,), {})},
        "launch.substitutions": {
            "LaunchConfiguration": lambda name: _Substitution(f"$(var {name})"),
            "PathJoinSubstitution": lambda parts: _Substitution("/".join(text(p) for p in parts)),
            "PythonExpression": lambda parts: _Substitution(f"$(eval '{text(parts)}')"),
        },
        "launch_ros": {},
        "launch_ros.actions": {"Node": type("Node", (_Recorded,), {})},
        "launch_ros.parameter_descriptions": {"ParameterValue": _ParameterValue},
        "launch_ros.substitutions": {"FindPackageShare": lambda package: _Substitution(f"$(find-pkg-share {package})")},
    }
    modules = {}
    for name, members in classes.items():
        module = types.ModuleType(name)
        module.__dict__.update(members)
        modules[name] = module
    return modules


def describe_python(path: Path, monkeypatch: pytest.MonkeyPatch) -> Description:
    for name, module in fake_launch_modules().items():
        monkeypatch.setitem(sys.modules, name, module)
    entities = runpy.run_path(str(path))["generate_launch_description"]().args[0]
    described = Description()
    for entity in entities:
        kind, args, kwargs = type(entity).__name__, entity.args, entity.kwargs
        if kind == "DeclareLaunchArgument":
            described.arguments[args[0]] = (text(kwargs["default_value"]), kwargs["description"])
        elif kind == "Node":
            parameters = {}
            for group in kwargs["parameters"]:
                parameters |= {name: (text(v.value), v.value_type.__name__) for name, v in group.items()}
            described.nodes.append(LaunchNode(
                package=kwargs["package"], executable=kwargs["executable"], namespace=text(kwargs["namespace"]),
                parameters=parameters, remappings=[(text(a), text(b)) for a, b in kwargs.get("remappings", [])],
                output=kwargs["output"], shutdown_on_exit=type(kwargs.get("on_exit")).__name__ == "Shutdown"))
        elif kind == "IncludeLaunchDescription":
            source = args[0]
            assert type(source).__name__ == "PythonLaunchDescriptionSource"
            described.includes.append((_strip_kind(text(source.args[0]), "py"),
                                       {k: text(v) for k, v in kwargs["launch_arguments"]}))
        else:
            raise AssertionError(f"{path}: unexpected {kind}")
    return described


# --- evaluation, as launch does it ---------------------------------------------------------------

def evaluate(value: str, arguments: dict[str, str]) -> str:
    """Resolve ``$(var name)``, then ``$(eval '...')`` (launch evaluates Python expressions)."""
    value = re.sub(r"\$\(var (\w+)\)", lambda m: arguments[m.group(1)], value)
    return re.sub(r"\$\(eval '([^']*)'\)", lambda m: str(eval(m.group(1), {})), value)


def launch_arguments(described: Description, overrides: dict[str, str]) -> dict[str, str]:
    """Defaults (which may refer to earlier arguments) with the command line's ``name:=value``."""
    values: dict[str, str] = {}
    for name, (default, _) in described.arguments.items():
        values[name] = overrides[name] if name in overrides else evaluate(default, values)
    return values


def typed(value: str, kind: str) -> Any:
    """A parameter value as ``ParameterValue(value_type=kind)`` makes it (bools the YAML way)."""
    if kind == "bool":
        assert value.lower() in ("true", "false"), value
        return value.lower() == "true"
    return {"float": float, "str": str}[kind](value)


def node_command(node: LaunchNode, arguments: dict[str, str], params_file: Path) -> tuple[list[str], dict[str, Any]]:
    """The command launch_ros runs for ``node`` (lib/<pkg>/<exe> --ros-args ...) and its parameters."""
    values = {name: typed(evaluate(value, arguments), kind) for name, (value, kind) in node.parameters.items()}
    params_file.write_text(json.dumps({"/**": {"ros__parameters": values}}))  # JSON is YAML
    command = [str(ament_executable(node.package, node.executable)), "--ros-args"]
    namespace = evaluate(node.namespace, arguments)
    if namespace:
        command += ["-r", f"__ns:={namespace}"]
    command += ["--params-file", str(params_file)]
    for source, target in node.remappings:
        command += ["-r", f"{evaluate(source, arguments)}:={evaluate(target, arguments)}"]
    return command, values


# --- tests ---------------------------------------------------------------------------------------

ALL = [(package, stem) for package, stems in LAUNCH_FILES.items() for stem in stems]


@pytest.mark.parametrize(("package", "stem"), ALL)
def test_python_and_xml_launch_files_describe_the_same(package, stem, monkeypatch):
    from_xml = describe_xml(launch_path(package, stem, "xml"))
    from_python = describe_python(launch_path(package, stem, "py"), monkeypatch)
    assert from_python == from_xml
    assert {"ns"} <= set(from_xml.arguments)
    assert all(description for _, description in from_xml.arguments.values())


@pytest.mark.parametrize(("package", "stem"), ALL)
def test_pip_installs_the_launch_files_under_share(package, stem):
    for kind in ("py", "xml"):
        installed = Path(sys.prefix) / "share" / package / "launch" / f"{stem}.{kind}"
        assert installed.read_text() == launch_path(package, stem, kind).read_text()


def test_rig_launch_starts_rig_node_with_its_own_parameters():
    described = describe_xml(launch_path("rig_sim", "rig.launch", "xml"))
    [rig] = described.nodes
    assert (rig.package, rig.executable, rig.namespace) == ("rig_sim", "rig_node", "$(var ns)")
    assert rig.parameters == {"preset": ("$(var preset)", "str"), "config_file": ("$(var config_file)", "str"),
                              "identification_file": ("$(var identification_file)", "str"),
                              "time_scale": ("$(var time_scale)", "float")}
    assert set(rig.parameters) <= {entry.key for entry in NodeSettings().entries()}
    assert {name: default for name, (default, _) in described.arguments.items()} == {
        "ns": "", "preset": "nominal", "config_file": "", "identification_file": "", "time_scale": "1.0"}
    assert rig.shutdown_on_exit  # a rig that dies (a bad identification_file) ends a pipeline launch too


def test_analysis_launch_records_to_out_dir_and_remaps_the_attitude():
    described = describe_xml(launch_path("rig_analysis", "analysis.launch", "xml"))
    [analysis] = described.nodes
    assert (analysis.package, analysis.executable, analysis.namespace) == ("rig_analysis", "analysis_node", "$(var ns)")
    arguments = launch_arguments(described, {"out_dir": "/data/run7", "run_name": "glycerin"})
    paths = {name: evaluate(analysis.parameters[name][0], arguments)
             for name in ("mcap_path", "rrd_path", "summary_path")}
    assert paths == {"mcap_path": "/data/run7/glycerin.mcap", "rrd_path": "/data/run7/glycerin.rrd",
                     "summary_path": "/data/run7/glycerin-summary.json"}
    assert analysis.remappings == [("rig/attitude", "$(var attitude_topic)"), ("/clock", "$(var clock_topic)")]
    assert described.arguments["attitude_topic"][0] == "rig/attitude"  # by default, no remapping
    assert described.arguments["clock_topic"][0] == "clock"  # the rig's clock in ns: /clock at the root
    assert analysis.shutdown_on_exit


def test_pipeline_launch_includes_both_in_one_namespace_with_sim_time_when_accelerated():
    described = describe_xml(launch_path("rig_analysis", "pipeline.launch", "xml"))
    assert described.nodes == []
    includes = dict(described.includes)
    analysis = includes["$(find-pkg-share rig_analysis)/launch/analysis.launch"]
    rig = includes["$(find-pkg-share rig_sim)/launch/rig.launch"]
    assert rig["ns"] == analysis["ns"] == "$(var ns)"
    passed = ("preset", "config_file", "identification_file", "time_scale")
    assert {k: rig[k] for k in passed} == {k: f"$(var {k})" for k in passed}
    for time_scale, sim_time in (("10.0", "True"), ("1.0", "False"), ("1", "False"), ("0.5", "True")):
        arguments = launch_arguments(described, {"time_scale": time_scale})
        assert evaluate(analysis["use_sim_time"], arguments) == sim_time
    arguments = launch_arguments(described, {"preset": "water"})
    assert arguments["run_name"] == "water" and arguments["exit_on_converged"] == "true"
    # every argument passed to an include is one that the included file declares
    for file, passed in described.includes:
        package, stem = re.fullmatch(r"\$\(find-pkg-share (\w+)\)/launch/(.+)", file).groups()
        assert set(passed) <= set(describe_xml(launch_path(package, stem, "xml")).arguments)


def _parameters(probe: RosProbe, node_name: str, names: list[str]) -> dict[str, tuple[int, Any]]:
    client = probe.parameter_client(node_name, START_TIMEOUT_S)
    values = probe._result(client.get_parameters(names), START_TIMEOUT_S).values  # the rig answers once it spins
    return {name: (v.type, parameter_value_to_python(v)) for name, v in zip(names, values, strict=True)}


def test_nodes_started_as_the_launch_files_say_take_their_names_parameters_and_remaps(tmp_path, ros_env):
    rig_launch = describe_xml(launch_path("rig_sim", "rig.launch", "xml"))
    analysis_launch = describe_xml(launch_path("rig_analysis", "analysis.launch", "xml"))
    rig_args = launch_arguments(rig_launch, {"ns": "/launch_test/rig_a", "time_scale": "5"})  # an int on purpose
    analysis_args = launch_arguments(analysis_launch, {"out_dir": str(tmp_path / "out"), "run_name": "t",
                                                       "attitude_topic": "/launch_test/camera/pose",
                                                       "attitude_type": "geometry_msgs/msg/PoseStamped"})
    rig_command, rig_values = node_command(rig_launch.nodes[0], rig_args, tmp_path / "rig.yaml")
    analysis_command, analysis_values = node_command(analysis_launch.nodes[0], analysis_args, tmp_path / "an.yaml")
    assert rig_values["time_scale"] == 5.0 and isinstance(rig_values["time_scale"], float)
    with (RosProbe("launch_probe") as probe,
          NodeProcess(rig_command, ros_env, tmp_path / "rig.log") as rig,
          NodeProcess(analysis_command, ros_env, tmp_path / "analysis.log") as analysis):
        graph = probe.node
        assert wait_until(lambda: ("rig_node", "/launch_test/rig_a") in graph.get_node_names_and_namespaces()
                          and ("analysis_node", "/") in graph.get_node_names_and_namespaces(),
                          START_TIMEOUT_S), rig.output() + analysis.output()
        for name, values in (("/launch_test/rig_a/rig_node", rig_values), ("/analysis_node", analysis_values)):
            got = _parameters(probe, name, list(values))
            assert got == {k: (ROS_TYPES[type(v).__name__], v) for k, v in values.items()}, name
        assert wait_until(lambda: graph.count_publishers("/launch_test/rig_a/rig/attitude") == 1, START_TIMEOUT_S)
        assert wait_until(lambda: graph.count_subscribers("/launch_test/camera/pose") == 1, START_TIMEOUT_S)
        assert not [s for s in graph.get_subscriptions_info_by_topic("/rig/attitude") if s.node_name == "analysis_node"]
        assert rig.stop(signal.SIGINT).returncode == 0
        assert analysis.stop(signal.SIGINT).returncode == 0
    assert (tmp_path / "out" / "t.mcap").is_file() and (tmp_path / "out" / "t-summary.json").is_file()



TWO_RIGS = {"/lab/rig_a": "4.0", "/lab/rig_b": "16.0"}
"""namespace: time_scale of two pipelines launched at once (issue 21, item 5); the second clock
runs away from the first, so a node that followed both would log its messages out of order."""
SMALL_RIG = ["-p", "sensor.rate_hz:=20.0", "-p", "publish_truth:=false"]
"""Appended to each rig's command: few frames per wall second (the test needs a few dozen)."""
FRAMES_WANTED = 60
"""Attitude messages in each MCAP before the test stops the nodes (3 s of sim time)."""
DIAGNOSTICS_WANTED = 2
ARRIVAL_TIMEOUT_S = 120.0


def pipeline_commands(namespace: str, time_scale: str, out_dir: Path) -> dict[str, list[str]]:
    """The rig's and the analysis node's commands as pipeline.launch.xml starts them (through its
    includes) with ``ns``, ``time_scale``, ``out_dir`` and ``run_name`` (the namespace's last part)."""
    pipeline = describe_xml(launch_path("rig_analysis", "pipeline.launch", "xml"))
    arguments = launch_arguments(pipeline, {"ns": namespace, "time_scale": time_scale, "out_dir": str(out_dir),
                                            "run_name": namespace.rsplit("/", 1)[1], "exit_on_converged": "false"})
    commands = {}
    for file, passed in pipeline.includes:
        package, stem = re.fullmatch(r"\$\(find-pkg-share (\w+)\)/launch/(.+)", file).groups()
        included = describe_xml(launch_path(package, stem, "xml"))
        values = launch_arguments(included, {k: evaluate(v, arguments) for k, v in passed.items()})
        [node] = included.nodes
        params_file = out_dir / f"{stem}-{arguments['run_name']}.yaml"
        commands[package] = node_command(node, values, params_file)[0]
    return commands


def mcap_counts(path: Path, topics: list[str]) -> dict[str, int]:
    """Messages of each topic in the MCAP on disk so far (none before its channels are flushed)."""
    try:
        recording = read_recording(path, topics=topics)
    except RecordingError:
        return dict.fromkeys(topics, 0)
    return {topic: recording.count(topic) for topic in topics}


def test_two_pipelines_in_two_namespaces_keep_two_clocks_and_two_recordings(tmp_path, ros_env):
    """Each rig publishes its clock in its namespace and each analysis node, remapped there by
    analysis.launch, follows its own: its log times run with its own rig's stamps (before, both
    followed the one /clock of whichever rig published last: log times jumped back and forth), and
    its MCAP holds its own rig's topics and /diagnostics status only (before, both rigs')."""
    out = tmp_path / "out"
    out.mkdir()
    commands = {ns: pipeline_commands(ns, time_scale, out) for ns, time_scale in TWO_RIGS.items()}
    mcaps = {ns: out / f"{ns.rsplit('/', 1)[1]}.mcap" for ns in TWO_RIGS}
    with contextlib.ExitStack() as nodes:
        analyses = {ns: nodes.enter_context(NodeProcess(command["rig_analysis"], ros_env, tmp_path / f"an{i}.log"))
                    for i, (ns, command) in enumerate(commands.items())}
        assert wait_until(lambda: all(READY_MARK in a.output() or not a.running() for a in analyses.values()),
                          START_TIMEOUT_S)
        rigs = {ns: nodes.enter_context(NodeProcess(command["rig_sim"] + SMALL_RIG, ros_env, tmp_path / f"rig{i}.log"))
                for i, (ns, command) in enumerate(commands.items())}

        def enough() -> bool:
            for ns, mcap in mcaps.items():
                counts = mcap_counts(mcap, [f"{ns}/rig/attitude", "/diagnostics"])
                if counts[f"{ns}/rig/attitude"] < FRAMES_WANTED or counts["/diagnostics"] < DIAGNOSTICS_WANTED:
                    return False
            return True

        logs = lambda: "".join(n.output() for n in (*analyses.values(), *rigs.values()))  # noqa: E731
        assert wait_until(lambda: enough() or not all(n.running() for n in (*analyses.values(), *rigs.values())),
                          ARRIVAL_TIMEOUT_S), logs()
        for node in (*rigs.values(), *analyses.values()):
            assert node.stop(signal.SIGINT).returncode == 0, node.output()
    for ns, mcap in mcaps.items():
        recording = read_recording(mcap)
        assert recording.complete and recording.metadata[CLOCK_METADATA]["time_base"] == SIM
        assert set(recording.topic_types) == {f"{ns}/{name}" for name in (
            "rig/attitude", "rig/config", "clock", "analysis/nutation", "analysis/tnut")} | {"/diagnostics"}
        reports = [decode(m.data, DIAGNOSTIC_ARRAY) for m in recording.messages["/diagnostics"]]
        assert {value.value for report in reports for status in report.status for value in status.values
                if value.key == NAMESPACE_KEY} == {ns}
        assert all(len(report.status) == 1 for report in reports)
        attitude = recording.messages[f"{ns}/rig/attitude"]
        stamps = decode_attitude([m.data for m in attitude]).stamp_ns
        log_ns = np.array([m.log_time_ns for m in attitude])
        assert np.all(np.diff(stamps) > 0) and np.all(np.diff(log_ns) >= 0)  # one clock: never back
        assert log_ns[-1] < 1e12  # sim time (seconds since the rig started), not wall time
