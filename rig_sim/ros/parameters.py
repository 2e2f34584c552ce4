"""ROS parameters of the rig node, declared once from the configuration model.

Every key of ``rig_sim.config.parameter_rows`` becomes a parameter of the same dotted name
(``friction.cstar_a``, ``tank2.radius_m``, ``sensor.noise_deg``), next to the node's own settings
(:class:`NodeSettings`, ``publish_truth``). Descriptors carry the description with its unit, the
admissible range and ``read_only`` for what must not change mid-run. Floating-point parameters
use dynamic typing so that ``-p time_scale:=20`` (an INTEGER on the command line) is accepted;
the model then checks type and range, and its ConfigError names key, value and rule.

``python -m rig_sim.ros.parameters [PRESET_OR_TOML]`` prints the parameter table of the README.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, fields
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node

from rig_sim.config import RigConfig, Section, Spec, Vector3, param, parameter_rows, plain_value
from rig_sim.presets import PRESETS, load_config

FLOAT_LIMIT = sys.float_info.max
"""Open end of a ROS FloatingPointRange (ROS ranges need both ends)."""
INT_LIMIT = 2**63 - 1
"""Open end of a ROS IntegerRange (int64)."""


@dataclass(frozen=True)
class NodeSettings(Section):
    """The rig node's own parameters (validated like a config section)."""

    preset: str = param("nominal", "", "preset to start from (ignored when config_file is set)", choices=tuple(PRESETS))
    config_file: str = param("", "", "TOML configuration file (it names its own base preset); empty: use preset")
    time_scale: float = param(1.0, "1", "sim seconds per wall second; other than 1: the node publishes /clock",
                              ge=0.01, le=1000.0)
    release_delay_s: float = param(10.0, "s", "release this long after spin-up starts (not before the ramp ends); "
                                   "negative: wait for ~/release", runtime=True)
    spin_up_s: float = param(5.0, "s", "duration of the spin ramp from rest to run.spin_rps", ge=0.0, le=3600.0,
                             runtime=True)


PUBLISH_TRUTH = "publish_truth"
PUBLISH_TRUTH_DOC = "publish /rig/truth/attitude, /rig/truth/state and /rig/truth/angular_momentum"
SETTING_KEYS = frozenset(f.name for f in fields(NodeSettings))


def descriptor(spec: Spec, kind: type) -> ParameterDescriptor:
    """ROS descriptor of a field of type ``kind`` (a new object each call: rclpy mutates it). A
    vector's range applies to each component; rclpy checks scalars only, the model checks all."""
    unit = f" [{spec.unit}]" if spec.unit and spec.unit != "1" else ""
    desc = ParameterDescriptor(description=spec.doc + unit, additional_constraints=spec.range_text(),
                               read_only=not spec.runtime, dynamic_typing=kind in (float, Vector3))
    low = spec.gt if spec.gt is not None else spec.ge
    high = spec.lt if spec.lt is not None else spec.le
    if low is None and high is None:
        return desc
    if kind is int:
        desc.integer_range = [IntegerRange(from_value=int(low if low is not None else -INT_LIMIT),
                                           to_value=int(high if high is not None else INT_LIMIT), step=0)]
    elif kind in (float, Vector3):
        desc.floating_point_range = [FloatingPointRange(from_value=float(low if low is not None else -FLOAT_LIMIT),
                                                        to_value=float(high if high is not None else FLOAT_LIMIT),
                                                        step=0.0)]
    return desc


def declare_settings(node: Node) -> tuple[NodeSettings, bool]:
    """Declare the node's own parameters; (settings, publish_truth). Raises ConfigError."""
    values = {}
    for f in fields(NodeSettings):
        desc = descriptor(f.metadata["spec"], _kind(f.default))
        values[f.name] = node.declare_parameter(f.name, f.default, desc).value
    truth = node.declare_parameter(PUBLISH_TRUTH, True, ParameterDescriptor(description=PUBLISH_TRUTH_DOC,
                                                                            read_only=True)).value
    return NodeSettings(**values), truth


def declare_config(node: Node, base: RigConfig) -> RigConfig:
    """Declare every configuration key with ``base``'s value as default; the validated config."""
    overrides = {}
    for key, value, spec in parameter_rows(base):
        overrides[key] = node.declare_parameter(key, plain_value(value), descriptor(spec, _kind(value))).value
    return base.replace(overrides)


def parameter_table(config: RigConfig) -> str:
    """Markdown table of every rig node parameter: name, default, unit, range, writable, description."""
    rows = ["| parameter | default | unit | range | at runtime | description |", "|---|---|---|---|---|---|"]

    def row(key: str, value: Any, spec: Spec) -> str:
        shown = f"`{plain_value(value)}`" if value != "" else '`""`'
        runtime = "yes (at ~/reset)" if spec.runtime else "read-only"
        return f"| `{key}` | {shown} | {spec.unit} | {spec.range_text()} | {runtime} | {spec.doc} |"

    settings = NodeSettings()
    for f in fields(NodeSettings):
        rows.append(row(f.name, getattr(settings, f.name), f.metadata["spec"]))
    rows.append(f"| `{PUBLISH_TRUTH}` | `True` |  | true / false | read-only | {PUBLISH_TRUTH_DOC} |")
    rows += [row(key, value, spec) for key, value, spec in parameter_rows(config)]
    return "\n".join(rows)


def _kind(value: Any) -> type:
    return Vector3 if isinstance(value, tuple) else type(value)


if __name__ == "__main__":
    print(parameter_table(load_config(sys.argv[1] if len(sys.argv) > 1 else "nominal")))
