"""ROS parameters of both nodes, declared from the configuration model (rig_sim.config).

Each :class:`rig_sim.schema.Entry` becomes a statically typed parameter of the same name
(``time_scale``, ``friction.cstar_a``, ``tank2.radius_m``, ``window_s``): its descriptor carries
the description with its unit, the admissible values as ``additional_constraints``, a
Floating/IntegerRange for every number (the model's bounds; ROS ranges are inclusive, so an
exclusive bound such as ``> 0`` is advertised as 0 and the model refuses the edge; no bound:
±DBL_MAX or int64) and ``read_only`` unless ``Spec.runtime``.

Integers for doubles. rclpy (Jazzy) types a static parameter from its default and refuses any
other type: an override at declaration raises InvalidParameterTypeException, a set returns
"Wrong parameter type"; yet ``-p time_scale:=20`` and ``ros2 param set /rig_node spin_up_s 2``
send INTEGERs. The rule here, as in TOML and ``--set``: an integer given for a double (an integer
list for a double list) is converted to the double, both ways in:

- at start-up, the ``-p`` / ``--params-file`` value is validated and converted by the model first
  (ConfigError naming key, value and rule), then declared with ``ignore_override``;
- at run time, a pre-set-parameters callback converts it before rclpy checks type and range.

Every other type is refused (at run time by rclpy's type check), and a refused value never changes
the parameter's type: ``ros2 param describe`` still reports a double.

Unknown names are errors: a ``-p`` / ``--params-file`` parameter that the node does not declare
(``tank9.radius_m`` on a rig of two tanks, ``sensor.rate_hz_typo``) is refused at start-up with the
closest declared name (:meth:`NodeParameters.refuse_undeclared`); rclpy would ignore it and the node
would run without it. ROS's own stay accepted: those rclpy declares (``use_sim_time``,
``start_type_description_service``) and ``qos_overrides.*`` (rclpy's QoS overrides of a topic).
"""

from __future__ import annotations

import difflib
import sys
from collections.abc import Iterable, Sequence
from typing import Any, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from rig_sim.config import RigConfig
from rig_sim.errors import ConfigError
from rig_sim.parameter_tables import markdown_table
from rig_sim.schema import Entry, Section, Vector3, plain_value, validate

FLOAT_LIMIT = sys.float_info.max
"""Open end of a ROS FloatingPointRange (ROS ranges need both ends)."""
INT_LIMIT = 2**63 - 1
"""Open end of a ROS IntegerRange (int64)."""
HELP_FLAGS = ("-h", "--help")
ROS_OWN_PREFIXES = ("qos_overrides.",)
"""Parameters of rclpy's own beyond those a node declares at creation: a topic's QoS overrides,
declared by rclpy only for an endpoint created with QoSOverridingOptions (else ignored by it)."""
ROS_ARGS = "--ros-args"

S = TypeVar("S", bound=Section)

_WIDENED = {Parameter.Type.INTEGER: (Parameter.Type.DOUBLE, float),
            Parameter.Type.INTEGER_ARRAY: (Parameter.Type.DOUBLE_ARRAY, lambda values: [float(v) for v in values])}
"""Given type -> (declared type it converts to, conversion)."""


def descriptor(entry: Entry) -> ParameterDescriptor:
    """ROS descriptor of one entry (a new object each call: rclpy keeps and mutates it). A vector's
    range applies to each component; rclpy checks scalars only, the model checks all."""
    spec, kind = entry.spec, entry.kind
    unit = f" [{spec.unit}]" if spec.unit and spec.unit != "1" else ""
    desc = ParameterDescriptor(description=spec.doc + unit, additional_constraints=spec.range_text(kind),
                               read_only=not spec.runtime)
    if kind is int:
        desc.integer_range = [IntegerRange(from_value=int(spec.low if spec.low is not None else -INT_LIMIT - 1),
                                           to_value=int(spec.high if spec.high is not None else INT_LIMIT), step=0)]
    elif kind in (float, Vector3):
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(spec.low if spec.low is not None else -FLOAT_LIMIT),
            to_value=float(spec.high if spec.high is not None else FLOAT_LIMIT), step=0.0)]
    return desc


class NodeParameters:
    """The parameters of one node, declared from the configuration model (make one per node: it
    registers the node's run-time integer conversion)."""

    def __init__(self, node: Node) -> None:
        self._node = node
        node.add_pre_set_parameters_callback(self._integers_as_doubles)

    def declare(self, entries: Iterable[Entry]) -> dict[str, Any]:
        """Declare each entry, its value the default; {key: validated value}. Raises ConfigError."""
        # the -p and --params-file values, which rclpy (Jazzy) keeps on the node with no public accessor
        overrides: dict[str, Parameter] = self._node._parameter_overrides
        values = {}
        for entry in entries:
            given = overrides[entry.key].value if entry.key in overrides else entry.value
            values[entry.key] = validate(entry.key, given, entry.kind, entry.spec)
            self._node.declare_parameter(entry.key, plain_value(values[entry.key]), descriptor(entry),
                                         ignore_override=True)
        return values

    def section(self, cls: type[S]) -> S:
        """Declare every field of a Section (top-level names); the validated section."""
        return cls(**self.declare(cls().entries()))

    def config(self, base: RigConfig) -> RigConfig:
        """Declare every configuration key with ``base``'s value as default; the validated config."""
        return base.replace(self.declare(base.entries()))

    def refuse_undeclared(self) -> None:
        """ConfigError naming every ``-p`` / ``--params-file`` parameter that the node has not
        declared (call it after every declaration), each with the closest declared name."""
        declared = self._node.list_parameters([], 0).names  # depth 0: every name
        unknown = sorted(name for name in self._node._parameter_overrides  # see declare()
                         if not self._node.has_parameter(name) and not name.startswith(ROS_OWN_PREFIXES))
        if not unknown:
            return
        parts = []
        for name in unknown:
            close = difflib.get_close_matches(name, declared, n=1)
            parts.append(f"{name!r}" + (f" (did you mean {close[0]!r}?)" if close else ""))
        raise ConfigError(f"unknown parameter{'s' if len(unknown) > 1 else ''} {', '.join(parts)}: "
                          f"{self._node.get_name()} declares no such parameter (--help lists its parameters)")

    def _integers_as_doubles(self, parameters: list[Parameter]) -> list[Parameter]:
        """Pre-set callback: an INTEGER (list) for a parameter declared DOUBLE (list) becomes one."""
        converted = []
        for p in parameters:
            declared = self._node.describe_parameter(p.name).type if self._node.has_parameter(p.name) else None
            widened = _WIDENED.get(p.type_)
            if widened is not None and declared == widened[0].value:
                p = Parameter(p.name, widened[0], widened[1](p.value))
            converted.append(p)
        return converted


def wants_help(argv: Sequence[str]) -> bool:
    """``-h`` or ``--help`` among the program's own arguments (those before ``--ros-args``)."""
    own = list(argv[1:])
    if ROS_ARGS in own:
        own = own[:own.index(ROS_ARGS)]
    return any(flag in own for flag in HELP_FLAGS)


def help_text(program: str, summary: str, entries: list[Entry]) -> str:
    """``--help`` of a node executable: usage, what it is, and its parameter table."""
    return (f"usage: {program} [-h] [--ros-args [-p NAME:=VALUE ...] [--params-file FILE] [-r FROM:=TO ...]]\n\n"
            f"{summary}\n\nParameters (-p NAME:=VALUE or --params-file; \"runtime\": may be set while running, "
            f"with ros2 param set):\n\n{markdown_table(entries)}\n")
