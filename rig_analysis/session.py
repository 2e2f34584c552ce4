"""One analysis session: the rig's messages in, theta_nut windows and the T_nut fit out.

Pure Python (no ROS): the analysis node feeds it the CDR bytes it receives, ``spinrig replay``
feeds it the bytes of a recording in log-time order, in the same kind of batches, so both reach
the same fit. Bad input never raises: non-finite or zero quaternions, duplicate and out-of-order
stamps and undecodable messages are dropped and counted. A new release (after the rig's
``~/reset``) starts a new segment: the windows and the fit start again. Without a release from the
rig's diagnostics, the release is detected from the attitude (:mod:`rig_analysis.release`).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from rig_analysis.nutation import DEFAULT_WINDOW_S, NutationEstimator, NutationSample
from rig_analysis.release import Release, ReleaseDetector
from rig_analysis.text import summary_markdown
from rig_analysis.tnut import DEFAULT_TARGET_REL, TnutEstimate, estimate_tnut
from rig_sim.config import RigConfig
from rig_sim.errors import SpinrigError
from rig_sim.fit import FitResult, fit_exponential
from rig_sim.interface import (
    RELEASE_STAMP_KEY,
    THETA_NUT_JOINT,
    CdrError,
    decode_attitude,
    decode_truth_state,
    s_from_ns,
)

if TYPE_CHECKING:
    from rig_analysis.rerun_log import RerunLog

READY_MARK = "analysis_node ready"
"""Logged by the analysis node once its subscriptions exist (the pipeline waits for it)."""
HISTORY_S = 30.0
"""Accepted attitude kept this long, so that a release reported late (the rig's diagnostics come
about once per sim second) still sees every frame after it, however the input was batched."""


@dataclass
class InputCounts:
    """What the session accepted and what it dropped, by reason."""

    attitude: int = 0
    """Attitude messages used."""
    missing: int = 0
    """Frames absent between consecutive stamps, at the rig's sensor rate: the sensor's own
    dropouts (``sensor.dropout_prob``) plus anything lost on the way."""
    non_finite: int = 0
    out_of_order: int = 0
    duplicate: int = 0
    undecodable: int = 0
    """Messages of any topic that could not be decoded."""

    @property
    def dropped(self) -> int:
        return self.non_finite + self.out_of_order + self.duplicate + self.undecodable


@dataclass(frozen=True)
class AnalysisSummary:
    """What one analysis found: the T_nut fit, the truth fit over the same window, input counts.

    ``to_dict`` is the JSON of ``NAME-summary.json`` (the analysis node), ``spinrig replay --json``
    and ``spinrig pipeline --json``; ``from_dict`` reads it back."""

    config_name: str | None
    """Name of the rig configuration received on /rig/config (JSON key ``config``)."""
    fit: TnutEstimate | None
    truth_t_nut_s: float | None
    """T_nut of the truth theta_nut over the fit's window [s]."""
    error_vs_truth: float | None
    """fit.t_nut_s / truth_t_nut_s - 1."""
    release_stamp_s: float | None
    segments: int
    n_windows: int
    inputs: InputCounts
    missing_fraction: float | None
    sensor_dropout_prob: float | None

    def to_dict(self) -> dict[str, Any]:
        return {
            "config": self.config_name,
            "fit": self.fit.as_dict() if self.fit else None,
            "truth_t_nut_s": self.truth_t_nut_s,
            "error_vs_truth": self.error_vs_truth,
            "release_stamp_s": self.release_stamp_s,
            "segments": self.segments,
            "n_windows": self.n_windows,
            "inputs": asdict(self.inputs),
            "missing_fraction": self.missing_fraction,
            "sensor_dropout_prob": self.sensor_dropout_prob,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AnalysisSummary:
        fit = data["fit"]
        if fit is not None:
            fit = TnutEstimate(**{**fit, "interval_s": tuple(fit["interval_s"]),
                                  "t_nut_half_s": tuple(fit["t_nut_half_s"])})
        return cls(data["config"], fit, data["truth_t_nut_s"], data["error_vs_truth"], data["release_stamp_s"],
                   data["segments"], data["n_windows"], InputCounts(**data["inputs"]), data["missing_fraction"],
                   data["sensor_dropout_prob"])


@dataclass
class AnalysisSession:
    """State of one analysis; feed it with the ``on_*`` methods in arrival order."""

    window_s: float = DEFAULT_WINDOW_S
    target_rel: float = DEFAULT_TARGET_REL
    rerun: RerunLog | None = None
    config: RigConfig | None = None
    release_s: float | None = None
    """Release time of the current segment (stamp seconds), from the rig's diagnostics, else
    detected from the attitude."""
    detect_release: bool = True
    """Without a release from the rig's diagnostics, detect it from the attitude."""
    detected_release: Release | None = None
    """The release found in the attitude, if that is where ``release_s`` came from."""
    samples: list[NutationSample] = field(default_factory=list)
    counts: InputCounts = field(default_factory=InputCounts)
    fit: TnutEstimate | None = None
    segments: int = 0
    """Releases seen (each starts a new segment)."""
    truth_t: list[np.ndarray] = field(default_factory=list)
    truth_theta: list[np.ndarray] = field(default_factory=list)
    _estimator: NutationEstimator | None = None
    _detector: ReleaseDetector | None = None
    _last_stamp: float = -math.inf
    _recent_t: np.ndarray = field(default_factory=lambda: np.empty(0))
    _recent_q: np.ndarray = field(default_factory=lambda: np.empty((0, 4)))

    @property
    def fit_origin_s(self) -> float | None:
        """t = 0 of the fit (C is theta_nut there): the release, or the first attitude stamp."""
        if self.release_s is not None:
            return self.release_s
        return self._estimator.t0_s if self._estimator is not None else None

    # ---- inputs ----------------------------------------------------------------------------

    def on_config(self, toml_text: str) -> None:
        """The rig's configuration (``rig/config``); invalid text is ignored."""
        try:
            config = RigConfig.from_dict(tomllib.loads(toml_text))
        except (tomllib.TOMLDecodeError, SpinrigError):
            self.counts.undecodable += 1
            return
        if config != self.config:
            self.config = config
            if self.rerun is not None:
                self.rerun.log_config(config)

    def on_rig_status(self, values: dict[str, str]) -> None:
        """Key/values of the rig's DiagnosticStatus; a new ``release_stamp`` starts a segment."""
        try:
            release = float(values.get(RELEASE_STAMP_KEY) or "nan")
        except ValueError:
            self.counts.undecodable += 1
            return
        if not math.isfinite(release) or release == self.release_s:
            return
        self._detector = None  # the rig says when it releases
        self._start_segment(release, new=self.detected_release is None)
        self.detected_release = None

    def _start_segment(self, release: float, new: bool = True) -> None:
        """Start the windows and the fit again at ``release``; ``new``: count a segment (else the
        release replaces a detected one)."""
        self.release_s = release
        self.segments += new
        self.samples, self.fit = [], None
        self.truth_t, self.truth_theta = [], []
        # windows of the new segment start at the release, whatever arrived before this message
        self._estimator = NutationEstimator(self.window_s, release)
        after = self._recent_t >= release
        self._take(self._estimator.add(self._recent_t[after], self._recent_q[after]))
        if self.rerun is not None:
            self.rerun.mark_release(release)
            self.rerun.log_event(release, f"motor released (segment {self.segments})")

    def on_attitude(self, blobs: Sequence[bytes]) -> list[NutationSample]:
        """PoseWithCovarianceStamped CDR messages, in arrival order; returns completed windows."""
        if not blobs:
            return []
        try:
            batch = decode_attitude(blobs)
        except CdrError:
            return self._on_attitude_each(blobs)
        t = s_from_ns(batch.stamp_ns)
        q = batch.quaternion
        keep = np.zeros(len(t), dtype=bool)
        norms = np.linalg.norm(q, axis=1)
        finite = np.all(np.isfinite(q), axis=1) & (norms > 0.5)
        period = 1.0 / self.config.sensor.rate_hz if self.config is not None else None
        last = self._last_stamp
        for i in range(len(t)):  # sequential: the same decisions whatever the batch boundaries
            if not finite[i]:
                self.counts.non_finite += 1
            elif t[i] == last:
                self.counts.duplicate += 1
            elif t[i] < last:
                self.counts.out_of_order += 1
            else:
                if period is not None and math.isfinite(last):
                    self.counts.missing += max(0, round((t[i] - last) / period) - 1)
                keep[i] = True
                last = t[i]
        self._last_stamp = last
        t, q = t[keep], q[keep] / norms[keep, None]
        self.counts.attitude += len(t)
        if not len(t):
            return []
        if self._estimator is None:
            self._estimator = NutationEstimator(self.window_s, float(t[0]))
            if self.detect_release and self.release_s is None:
                self._detector = ReleaseDetector()
        recent = self._recent_t >= t[-1] - HISTORY_S
        self._recent_t = np.concatenate([self._recent_t[recent], t])
        self._recent_q = np.concatenate([self._recent_q[recent], q])
        if self.rerun is not None:
            self.rerun.log_attitude(t, q)
        if self._detector is not None and (found := self._detector.add(t, q)) is not None:
            self._detector, self.detected_release = None, found
            self._start_segment(found.t_s)  # from the history, this batch included
            return list(self.samples)
        return self._take(self._estimator.add(t, q))

    def _on_attitude_each(self, blobs: Sequence[bytes]) -> list[NutationSample]:
        """Fallback for a batch with an undecodable message: decode one by one."""
        out = []
        for blob in blobs:
            try:
                decode_attitude([blob])
            except CdrError:
                self.counts.undecodable += 1
                continue
            out += self.on_attitude([blob])
        return out

    def on_truth_state(self, blobs: Sequence[bytes]) -> None:
        """sensor_msgs/JointState truth (names include theta_nut); bad messages are counted."""
        if not blobs:
            return
        try:
            batch = decode_truth_state(blobs)
        except CdrError:
            if len(blobs) > 1:
                for blob in blobs:
                    self.on_truth_state([blob])
            else:
                self.counts.undecodable += 1
            return
        if THETA_NUT_JOINT in batch.names:
            self.truth_t.append(s_from_ns(batch.stamp_ns))
            self.truth_theta.append(batch.position[:, batch.names.index(THETA_NUT_JOINT)])
        if self.rerun is not None:
            self.rerun.log_truth_state(s_from_ns(batch.stamp_ns), batch.names, batch.position)

    def on_truth_momentum(self, t_s: np.ndarray, h: np.ndarray) -> None:
        if self.rerun is not None and len(t_s):
            self.rerun.log_momentum(np.asarray(t_s), np.asarray(h))

    def finish(self) -> TnutEstimate | None:
        """End of data: close the last partial window and fit once more."""
        if self._detector is not None and (found := self._detector.finish()) is not None:
            self._detector, self.detected_release = None, found
            self._start_segment(found.t_s)
        if self._estimator is not None:
            self._take(self._estimator.flush())
        return self.fit

    # ---- outputs ---------------------------------------------------------------------------

    def _take(self, new: list[NutationSample]) -> list[NutationSample]:
        if not new:
            return new
        self.samples.extend(new)
        if self.rerun is not None:
            self.rerun.log_nutation(new)
        previous = self.fit.verdict if self.fit else None
        self.fit = estimate_tnut(self.samples, self.fit_origin_s, target_rel=self.target_rel)
        if self.rerun is not None and self.fit is not None:
            now = new[-1].t_s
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
        t = np.concatenate(self.truth_t) - self.fit_origin_s
        theta = np.concatenate(self.truth_theta)
        try:
            return fit_exponential(t, theta, self.fit.fit_start_s, self.fit.fit_end_s)
        except SpinrigError:
            return None

    def summary(self) -> AnalysisSummary:
        """The fit, the truth fit over the same window and a copy of the input counts, as of now."""
        truth = self.truth_fit()
        return AnalysisSummary(
            config_name=self.config.name if self.config else None,
            fit=self.fit,
            truth_t_nut_s=truth.t_nut_s if truth else None,
            error_vs_truth=(self.fit.t_nut_s / truth.t_nut_s - 1.0) if truth and self.fit else None,
            release_stamp_s=self.release_s,
            segments=self.segments,
            n_windows=len(self.samples),
            inputs=replace(self.counts),
            missing_fraction=self.missing_fraction,
            sensor_dropout_prob=self.config.sensor.loss_fraction if self.config is not None else None,
        )

    @property
    def missing_fraction(self) -> float | None:
        """Missing frames / expected frames (None before the sensor rate is known)."""
        expected = self.counts.attitude + self.counts.missing
        return self.counts.missing / expected if self.config is not None and expected else None

    def summary_markdown(self) -> str:
        """The summary as Markdown, for the Rerun summary panel."""
        return summary_markdown(self.summary())
