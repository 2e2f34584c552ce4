"""One analysis session: the rig's messages in, theta_nut windows and the T_nut fit out.

Pure Python (no ROS): the analysis node feeds it the CDR bytes it receives, ``spinrig replay``
feeds it the bytes of a recording, in the same order, so both reach the same fit. Bad input never
raises: non-finite or zero quaternions, duplicate and out-of-order stamps are dropped and counted.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from rig_analysis.cdr import CdrError, decode_joint_states, decode_pose_covariance
from rig_analysis.nutation import DEFAULT_WINDOW_S, NutationEstimator, NutationSample
from rig_analysis.rerun_log import RerunLog
from rig_analysis.tnut import DEFAULT_TARGET_REL, TnutEstimate, estimate_tnut
from rig_sim.config import RigConfig
from rig_sim.errors import SpinrigError
from rig_sim.fit import FitResult, fit_exponential

NS = 1e-9

ATTITUDE_TOPIC = "/rig/attitude"
TRUTH_STATE_TOPIC = "/rig/truth/state"
TRUTH_ATTITUDE_TOPIC = "/rig/truth/attitude"
TRUTH_MOMENTUM_TOPIC = "/rig/truth/angular_momentum"
CONFIG_TOPIC = "/rig/config"
DIAGNOSTICS_TOPIC = "/diagnostics"
RIG_STATUS_NAME = "rig_sim: rig"
READY_MARK = "analysis_node ready"
"""Logged by the analysis node once its subscriptions exist (the pipeline waits for it)."""


@dataclass
class InputCounts:
    """What the session accepted and what it dropped, by reason."""

    attitude: int = 0
    non_finite: int = 0
    out_of_order: int = 0
    duplicate: int = 0
    undecodable: int = 0

    @property
    def dropped(self) -> int:
        return self.non_finite + self.out_of_order + self.duplicate + self.undecodable


@dataclass
class AnalysisSession:
    """State of one analysis; feed it with the ``on_*`` methods in arrival order."""

    window_s: float = DEFAULT_WINDOW_S
    target_rel: float = DEFAULT_TARGET_REL
    rerun: RerunLog | None = None
    config: RigConfig | None = None
    release_s: float | None = None
    """Release time (stamp seconds), from the rig's diagnostics."""
    origin_s: float | None = None
    """First attitude stamp [s]: the time origin of windows and of the Rerun timeline."""
    samples: list[NutationSample] = field(default_factory=list)
    counts: InputCounts = field(default_factory=InputCounts)
    fit: TnutEstimate | None = None
    truth_t: list[np.ndarray] = field(default_factory=list)
    truth_theta: list[np.ndarray] = field(default_factory=list)
    _estimator: NutationEstimator | None = None
    _last_stamp: float = -math.inf

    # ---- inputs ----------------------------------------------------------------------------

    def on_config(self, toml_text: str) -> None:
        """The rig's configuration (``/rig/config``); invalid text is ignored."""
        try:
            config = RigConfig.from_dict(tomllib.loads(toml_text))
        except (tomllib.TOMLDecodeError, SpinrigError):
            return
        if config != self.config:
            self.config = config
            if self.rerun is not None:
                self.rerun.log_config(config)

    def on_rig_status(self, values: dict[str, str]) -> None:
        """Key/values of the rig's DiagnosticStatus; picks up the release stamp."""
        stamp = values.get("release_stamp", "")
        if stamp and self.release_s is None:
            try:
                release = float(stamp)
            except ValueError:
                return
            self.release_s = release
            if self.rerun is not None and self.origin_s is not None:
                self.rerun.log_event(release - self.origin_s, "motor released")

    def on_attitude(self, blobs: Sequence[bytes]) -> list[NutationSample]:
        """PoseWithCovarianceStamped CDR messages, in arrival order; returns completed windows."""
        if not blobs:
            return []
        try:
            batch = decode_pose_covariance(blobs)
        except CdrError:
            return self.on_attitude_each(blobs)
        t = batch.stamp_ns * NS
        q = batch.quaternion
        keep = np.zeros(len(t), dtype=bool)
        norms = np.linalg.norm(q, axis=1)
        finite = np.all(np.isfinite(q), axis=1) & np.isfinite(t) & (norms > 0.5)
        last = self._last_stamp
        for i in range(len(t)):  # sequential: the same decisions whatever the batch boundaries
            if not finite[i]:
                self.counts.non_finite += 1
            elif t[i] == last:
                self.counts.duplicate += 1
            elif t[i] < last:
                self.counts.out_of_order += 1
            else:
                keep[i] = True
                last = t[i]
        self._last_stamp = last
        t, q = t[keep], q[keep] / norms[keep, None]
        self.counts.attitude += len(t)
        if not len(t):
            return []
        if self._estimator is None:
            self.origin_s = float(t[0])
            self._estimator = NutationEstimator(self.window_s, self.origin_s)
        if self.rerun is not None:
            self.rerun.log_attitude(t - self.origin_s, q)
        return self._take(self._estimator.add(t, q))

    def on_attitude_each(self, blobs: Sequence[bytes]) -> list[NutationSample]:
        """Fallback for a batch with an undecodable message: decode one by one."""
        out = []
        for blob in blobs:
            try:
                decode_pose_covariance([blob])
            except CdrError:
                self.counts.undecodable += 1
                continue
            out += self.on_attitude([blob])
        return out

    def on_truth_state(self, blobs: Sequence[bytes]) -> None:
        """sensor_msgs/JointState truth (names include theta_nut)."""
        try:
            batch = decode_joint_states(blobs)
        except CdrError:
            return
        if "theta_nut" in batch.names:
            self.truth_t.append(batch.stamp_ns * NS)
            self.truth_theta.append(batch.position[:, batch.names.index("theta_nut")])
        if self.rerun is not None and self.origin_s is not None:
            self.rerun.log_truth_state(batch.stamp_ns * NS - self.origin_s, batch.names, batch.position)

    def on_truth_momentum(self, t_s: np.ndarray, h: np.ndarray) -> None:
        if self.rerun is not None and self.origin_s is not None and len(t_s):
            self.rerun.log_momentum(np.asarray(t_s) - self.origin_s, np.asarray(h))

    def finish(self) -> TnutEstimate | None:
        """End of data: close the last partial window and fit once more."""
        if self._estimator is not None:
            self._take(self._estimator.flush())
        return self.fit

    # ---- outputs ---------------------------------------------------------------------------

    def _take(self, new: list[NutationSample]) -> list[NutationSample]:
        if not new:
            return new
        self.samples.extend(new)
        if self.rerun is not None:
            self.rerun.log_nutation(new, self.origin_s)
        previous = self.fit.verdict if self.fit else None
        self.fit = estimate_tnut(self.samples, self.release_s, target_rel=self.target_rel)
        if self.rerun is not None and self.fit is not None:
            now = new[-1].t_s - self.origin_s
            truth = self.truth_fit()
            self.rerun.log_fit(now, self.fit, truth.t_nut_s if truth else None)
            if self.fit.verdict != previous:
                self.rerun.log_event(now, f"T_nut fit: {self.fit.verdict} ({self.fit.message})",
                                     "INFO" if self.fit.verdict == "converged" else "WARN")
        return new

    def truth_fit(self) -> FitResult | None:
        """Fit of the truth theta_nut over the same window as the current estimate."""
        if self.fit is None or not self.truth_t:
            return None
        t0 = self.release_s if self.release_s is not None else self.samples[0].t_s
        t = np.concatenate(self.truth_t) - t0
        theta = np.concatenate(self.truth_theta)
        try:
            return fit_exponential(t, theta, self.fit.fit_start_s, self.fit.fit_end_s)
        except SpinrigError:
            return None

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary: the fit, the truth fit over the same window, input counts."""
        truth = self.truth_fit()
        return {
            "config": self.config.name if self.config else None,
            "fit": self.fit.as_dict() if self.fit else None,
            "truth_t_nut_s": truth.t_nut_s if truth else None,
            "error_vs_truth": (self.fit.t_nut_s / truth.t_nut_s - 1.0) if truth and self.fit else None,
            "release_stamp_s": self.release_s,
            "n_windows": len(self.samples),
            "inputs": {"attitude": self.counts.attitude, "non_finite": self.counts.non_finite,
                       "out_of_order": self.counts.out_of_order, "duplicate": self.counts.duplicate,
                       "undecodable": self.counts.undecodable},
        }

    def summary_markdown(self) -> str:
        s = self.summary()
        fit = self.fit
        lines = [f"# T_nut analysis: {s['config'] or 'unknown rig'}", ""]
        if fit is None:
            lines.append("No fit yet: too few nutation windows.")
        else:
            lo, hi = fit.interval_s
            lines += [f"- verdict: **{fit.verdict}** ({fit.message})",
                      f"- T_nut = {fit.t_nut_s:.1f} s, {100 * fit.confidence:.0f} % interval [{lo:.1f}, {hi:.1f}] s",
                      f"- C = {fit.c_deg:.4f} deg, fit window {fit.fit_start_s:.0f} .. {fit.fit_end_s:.0f} s after release",
                      f"- half-window T_nut {fit.t_nut_half_s[0]:.1f} s / {fit.t_nut_half_s[1]:.1f} s"]
            if s["truth_t_nut_s"] is not None:
                lines.append(f"- truth fit over the same window: {s['truth_t_nut_s']:.1f} s "
                             f"(error {100 * s['error_vs_truth']:+.2f} %)")
        counts = s["inputs"]
        lines.append(f"- attitude messages used: {counts['attitude']}, dropped: "
                     + ", ".join(f"{k} {v}" for k, v in counts.items() if k != "attitude"))
        return "\n".join(lines) + "\n"
