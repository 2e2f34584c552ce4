"""The rig node's own settings (where its configuration comes from, how its time runs), declared in
the configuration model like the rig's sections; ``rig_ros.parameters`` makes them ROS
parameters next to every configuration key."""

from __future__ import annotations

from dataclasses import dataclass

from rig_ros.interface import FRAME_QOS
from rig_sim.presets import PRESETS
from rig_sim.schema import OptionalPath, Section, param

RELEASE_DELAY_MAX_S = 86400.0
"""Latest automatic release: a day after spin-up (beyond, wait for ~/release: a negative delay)."""


@dataclass(frozen=True)
class NodeSettings(Section):
    """The rig node's own parameters (validated like a config section)."""

    preset: str = param("nominal", "", "preset to start from (ignored when config_file is set)", choices=tuple(PRESETS))
    config_file: OptionalPath = param(None, "", "TOML configuration file (it names its own base preset); "
                                      "empty: use preset")
    identification_file: OptionalPath = param(None, "", "identification file (spinrig identify --out): the rig "
                                              "runs its identified friction at the posterior median, over the "
                                              "configuration's; empty: the configuration's own friction")
    identification_model: str = param("", "", "model of identification_file to run (empty: the file's best)")
    time_scale: float = param(1.0, "1", "sim seconds per wall second; other than 1: the node publishes its sim "
                              "clock on <ns>/clock (/clock at the root)", ge=0.01, le=1000.0)
    release_delay_s: float = param(10.0, "s", "release this long after spin-up starts (not before the ramp ends); "
                                   "negative: wait for ~/release", le=RELEASE_DELAY_MAX_S, runtime=True)
    spin_up_s: float = param(5.0, "s", "duration of the spin ramp from rest to run.spin_rps", ge=0.0, le=3600.0,
                             runtime=True)
    publish_truth: bool = param(True, "", "publish /rig/truth/attitude, /rig/truth/state and "
                                "/rig/truth/angular_momentum")
    qos: str = param("reliable", "", "QoS of the 100 Hz topics (/rig/attitude, /rig/truth/*): reliable (keep the "
                     "last 10 s of wall time, nothing lost) or sensor_data (rclpy's qos_profile_sensor_data: best "
                     "effort, keep last 5)",
                     choices=tuple(FRAME_QOS))

    @property
    def source(self) -> str:
        """What the node loads (rig_sim.presets.load_config): the TOML file if given, else the preset."""
        return str(self.config_file) if self.config_file is not None else self.preset
