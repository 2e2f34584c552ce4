"""One analysis session: attitude samples and the rig's messages in, theta_nut windows and the
T_nut fit out.

Pure Python (no ROS). The feeder (:class:`rig_analysis.replay.Batcher`, in the analysis node and
in ``spinrig replay``) decodes the attitude messages by their type and hands the session samples:
attitudes (stamps [s], quaternions (w, x, y, z) body -> sensor), or the body rates of an IMU
without orientation; a table's samples come the same way. The node feeds what it receives, replay
a recording in log-time order, in the same kind of batches, so both reach the same fit. Bad input
never raises: non-finite or zero quaternions, duplicate and out-of-order stamps and undecodable
messages are dropped and counted; so are inputs inconsistent with the data (see "Implausible and
refused inputs" below). A new release (after the rig's ``~/reset``) starts a new segment: the
windows and the fit start again. The release is the one given
(:class:`ReleaseTime`), else the rig's diagnostics', else detected from the attitude
(:mod:`rig_analysis.release`; not from body rates); found nowhere, it is unknown (``release_s``
None: the fit's t = 0 is the first sample). Without the rig's configuration the sensor period
comes from the stamps.

Implausible and refused inputs (counted in :class:`InputCounts`; docs/recordings.md):

- A stamp that jumps ahead of the latest accepted one by more than :func:`jump_bound_s`
  (max(JUMP_MIN_S, JUMP_PERIODS sensor periods)) is held as a candidate and counted
  ``implausible``; the reference stays. Only CONFIRM_SAMPLES consecutive candidates, each
  continuing from the previous one within the bound, adopt the new time base (the held samples
  are then used and no longer counted implausible); a sample accepted in the old time base drops
  the candidates. A jump is never adopted from one message; once adopted, the gap to it counts
  as missing frames, as every gap does (:mod:`rig_analysis.gaps`: the longest are reported, and a
  converged fit on data that lost too much is ``degraded``).
- A release stamp from the rig's diagnostics is refused (``refused_releases``) when it is ahead of
  the latest accepted attitude stamp by more than the bound (the rig stamps its release with the
  clock of its frames), or, once the rig's statuses report their ``phase``, when no ``spin_up``
  phase was reported since the release in use (a release follows a spin-up, ``~/reset``).
- A /rig/config that differs from the one in use is refused (``refused_configs``) once attitude
  samples have been used; before, the newest is adopted.
- Samples whose ``frame_id`` differs from the first one seen are dropped (``foreign_frame``).
"""

from __future__ import annotations

import itertools
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from enum import StrEnum
from typing import TYPE_CHECKING, Any

import numpy as np

from rig_analysis.body_rates import RateNutationEstimator, system_inertia
from rig_analysis.gaps import Gap, GapLog, degraded
from rig_analysis.nutation import DEFAULT_WINDOW_S, NutationEstimator, NutationSample
from rig_analysis.release import ONSET_RATIO, Release, ReleaseDetector
from rig_analysis.text import summary_markdown
from rig_analysis.tnut import DEFAULT_TARGET_REL, TnutEstimate, estimate_tnut
from rig_ros.interface import RELEASE_STAMP_KEY, THETA_NUT_JOINT, CdrError, decode_truth_state, s_from_ns
from rig_sim.config import RigConfig
from rig_sim.errors import SpinrigError
from rig_sim.fit import FitResult, fit_exponential

if TYPE_CHECKING:
    from rig_analysis.rerun_log import RerunLog

READY_MARK = "analysis_node ready"
"""Logged by the analysis node once its subscriptions exist (the pipeline waits for it)."""
HISTORY_S = 30.0
"""Accepted attitude kept this long, so that a release reported late (the rig's diagnostics come
about once per sim second) still sees every frame after it, however the input was batched."""
PHASE_KEY = "phase"
SPIN_UP_PHASE = "spin_up"
"""The rig status' phase key and its spin-up value (rig_sim.emulator.phases.Phase.SPIN_UP, not
imported: that module brings the model and numba)."""
RIG_DIAGNOSTICS = "rig diagnostics"
GIVEN = "given"
DETECTED = "detected"
"""Release sources (AnalysisSession.release_source)."""
SAME_RELEASE_S = 1.0
"""Windows from this close after a rig's release [s] (a detected release errs by 0.044 s at
worst, bench/bench_release.py) are windows of its segment: when its report comes after the
history no longer reaches back to it (/diagnostics may arrive long after the frames under load,
many statuses at once), they stay and the release becomes the fit's origin."""
PERIOD_SAMPLES = 100
"""Without the rig's configuration, the sensor period is the median spacing of the first this many
accepted stamps (1 s at 100 Hz); the frames missing among them are counted once it is known."""
JUMP_MIN_S = 10.0
"""A stamp further ahead of the latest accepted one than this [s] is implausible by itself: ten
times the rig's diagnostics period, far above any sensor dropout run or batching delay."""
JUMP_PERIODS = 1000
"""... or than this many sensor periods, for a slow sensor (10 s at 100 Hz)."""
CONFIRM_SAMPLES = 20
"""Consecutive samples continuing from a jumped stamp that adopt it as the new time base (0.2 s at
100 Hz): a clock step or a restarted publisher, not one stray message."""
INVALID_COUNTS = ("occluded", "empty_cells", "untracked", "zero_orientation")
"""InputCounts fields of a table's invalid samples, by cause (rig_analysis.recording.table)."""
OPTIONAL_COUNTS = ("implausible", "foreign_frame", *INVALID_COUNTS, "refused_releases", "refused_configs")
"""InputCounts fields written to the summary JSON only when non-zero (a clean run's file holds the
other counts only; a reader takes an absent one as 0)."""


class InputKind(StrEnum):
    """What a session's attitude input is."""

    ATTITUDE = "attitude"
    """Orientations (quaternions)."""
    RATES = "rates"
    """The body rates of an IMU that gives no orientation."""


@dataclass
class InputCounts:
    """What the session accepted and what it dropped, by reason."""

    attitude: int = 0
    """Attitude samples used (orientations, or body rates)."""
    missing: int = 0
    """Frames absent between consecutive stamps, at the rig's sensor rate: the sensor's own
    dropouts (``sensor.dropout_prob``) plus anything lost on the way."""
    non_finite: int = 0
    out_of_order: int = 0
    duplicate: int = 0
    undecodable: int = 0
    """Messages of any topic (or rows of a table) that could not be decoded."""
    implausible: int = 0
    """Samples whose stamp jumped ahead of the latest accepted one by more than the bound and that
    no following samples confirmed as a new time base."""
    foreign_frame: int = 0
    """Samples whose frame_id is not the first one seen."""
    occluded: int = 0
    """Table rows that an occlusion or validity column marks as not tracked."""
    empty_cells: int = 0
    """Table rows whose orientation cells are empty (a motion-capture export's untracked frame)."""
    untracked: int = 0
    """Table rows whose orientation cells hold NaN (a vendor's untracked marker)."""
    zero_orientation: int = 0
    """Table rows whose orientation is all zeros (a logger's occluded frame)."""
    refused_releases: int = 0
    """Release stamps of the rig's diagnostics refused: ahead of the attitude data, or a release
    with no spin-up reported since the previous one."""
    refused_configs: int = 0
    """/rig/config messages refused: a changed configuration after attitude samples were used."""

    @property
    def dropped(self) -> int:
        """Attitude samples or messages not used."""
        return (self.non_finite + self.out_of_order + self.duplicate + self.undecodable + self.implausible
                + self.foreign_frame + sum(getattr(self, name) for name in INVALID_COUNTS))

    def add_invalid(self, invalid: Mapping[str, int]) -> None:
        """Add a table's invalid rows by cause (keys: :data:`INVALID_COUNTS`)."""
        for name, n in invalid.items():
            if name not in INVALID_COUNTS:
                raise ValueError(f"unknown cause {name!r} of an invalid sample")
            setattr(self, name, getattr(self, name) + n)

    def to_dict(self) -> dict[str, int]:
        """The JSON object: every count, the OPTIONAL_COUNTS only when non-zero."""
        return {k: v for k, v in asdict(self).items() if v or k not in OPTIONAL_COUNTS}


def jump_bound_s(period_s: float | None) -> float:
    """Largest plausible step [s] from the latest accepted stamp (or to a release stamp), for a
    sensor period ``period_s`` [s] (None: unknown)."""
    return max(JUMP_MIN_S, JUMP_PERIODS * period_s) if period_s is not None else JUMP_MIN_S


@dataclass(frozen=True)
class AnalysisSummary:
    """What one analysis found: the T_nut fit, the truth fit over the same window, input counts.

    ``to_dict`` is the JSON of ``NAME-summary.json`` (the analysis node), ``spinrig replay --json``
    and ``spinrig pipeline --json``; ``from_dict`` reads it back."""

    config_name: str | None
    """Name of the rig configuration received on /rig/config, else of the one given (JSON key
    ``config``)."""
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
    time_base: str | None = None
    """The clock of the recording's log times (rig_analysis.log_clock), when the analysis
    node recorded it; None for other recordings (and no JSON key)."""
    longest_gaps: list[Gap] = field(default_factory=list)
    """The longest gaps between accepted attitude stamps, longest first (rig_analysis.gaps; no
    JSON key when there is no gap, so a clean run's file keeps the keys of earlier files)."""
    first_sample_stamp_s: float | None = None
    """With the release unknown, the stamp [s] of the first attitude sample used: the fit's t = 0
    (its window and C are then relative to it, not to a release); None when the release is known
    (and no JSON key)."""
    gross_frames: int = 0
    """Attitude frames left out of the windows' fits as gross (rig_analysis.gross_frames: marker
    swaps, flips, tracking jumps; no JSON key when there is none)."""
    release_detection: dict[str, float] | None = None
    """For a release detected in the attitude: its evidence, the onset window's noise-power ratio
    ``onset_ratio`` against ``threshold`` (rig_analysis.release.ONSET_RATIO) and the quiet windows'
    ``quiet_ratio`` before it (about 1); None otherwise (and no JSON key)."""

    def to_dict(self) -> dict[str, Any]:
        return {
            "config": self.config_name,
            "fit": self.fit.as_dict() if self.fit else None,
            "truth_t_nut_s": self.truth_t_nut_s,
            "error_vs_truth": self.error_vs_truth,
            "release_stamp_s": self.release_stamp_s,
            "segments": self.segments,
            "n_windows": self.n_windows,
            "inputs": self.inputs.to_dict(),
            "missing_fraction": self.missing_fraction,
            "sensor_dropout_prob": self.sensor_dropout_prob,
            **({"time_base": self.time_base} if self.time_base is not None else {}),
            **({"longest_gaps": [gap.to_dict() for gap in self.longest_gaps]} if self.longest_gaps else {}),
            **({"first_sample_stamp_s": self.first_sample_stamp_s} if self.first_sample_stamp_s is not None else {}),
            **({"gross_frames": self.gross_frames} if self.gross_frames else {}),
            **({"release_detection": self.release_detection} if self.release_detection else {}),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AnalysisSummary:
        fit = data["fit"]
        if fit is not None:
            fit = TnutEstimate(**{**fit, "interval_s": tuple(fit["interval_s"]),
                                  "t_nut_half_s": tuple(fit["t_nut_half_s"])})
        return cls(data["config"], fit, data["truth_t_nut_s"], data["error_vs_truth"], data["release_stamp_s"],
                   data["segments"], data["n_windows"], InputCounts(**data["inputs"]), data["missing_fraction"],
                   data["sensor_dropout_prob"], data.get("time_base"),
                   [Gap(g["length_s"], g["start_s"]) for g in data.get("longest_gaps", [])],
                   data.get("first_sample_stamp_s"), data.get("gross_frames", 0), data.get("release_detection"))


@dataclass(frozen=True)
class ReleaseTime:
    """A release time the user gives (``--release-time``): a stamp [s] in the data's time base, or,
    written with a leading ``+``, seconds after the first sample."""

    seconds: float
    after_first_sample: bool = False

    @classmethod
    def parse(cls, text: str) -> ReleaseTime:
        """``100.5`` (a stamp [s]) or ``+12.5`` (after the first sample)."""
        relative = text.strip().startswith("+")
        try:
            seconds = float(text)
        except ValueError:
            raise SpinrigError(f"--release-time {text!r} must be seconds: a stamp (e.g. 1712345678.25) or, "
                               "with a leading +, after the first sample (e.g. +12.5)") from None
        if not math.isfinite(seconds) or (relative and seconds < 0.0):
            raise SpinrigError(f"--release-time {text!r} must be a finite stamp, or +S with S >= 0")
        return cls(seconds, relative)

    def __str__(self) -> str:
        return f"+{self.seconds:g} s after the first sample" if self.after_first_sample else f"{self.seconds!r} s"


@dataclass
class AnalysisSession:
    """State of one analysis; feed it with the ``on_*`` methods in arrival order."""

    window_s: float = DEFAULT_WINDOW_S
    target_rel: float = DEFAULT_TARGET_REL
    rerun: RerunLog | None = None
    config: RigConfig | None = None
    """The configuration received on rig/config (its sensor rate counts the missing frames)."""
    given_config: RigConfig | None = None
    """The rig's configuration given by the user, for data without rig/config: its inertia turns
    body rates into theta_nut; its [sensor] (the emulator's sensor) is not used."""
    release_time: ReleaseTime | None = None
    """A release given by the user: the one segment starts there and the rig's releases are ignored."""
    release_s: float | None = None
    """Release time of the current segment (stamp seconds); None: unknown."""
    release_source: str | None = None
    """Where release_s came from: ``given``, ``rig diagnostics`` or ``detected``."""
    detect_release: bool = True
    """Without a given release or one from the rig's diagnostics, detect it from the attitude."""
    detected_release: Release | None = None
    """The release found in the attitude, if that is where ``release_s`` came from."""
    samples: list[NutationSample] = field(default_factory=list)
    counts: InputCounts = field(default_factory=InputCounts)
    fit: TnutEstimate | None = None
    segments: int = 0
    """Releases seen (each starts a new segment)."""
    ignored_releases: int = 0
    """Rig releases ignored for the given release_time."""
    truth_t: list[np.ndarray] = field(default_factory=list)
    truth_theta: list[np.ndarray] = field(default_factory=list)
    input_kind: InputKind | None = None
    """The first input's kind; every later input must be of it."""
    estimated_period_s: float | None = None
    """Without a received configuration: the sensor period, the median spacing of the first
    PERIOD_SAMPLES accepted stamps."""
    frame_id: str | None = None
    """The attitude's frame (the first one seen); samples in another are dropped."""
    time_base: str | None = None
    """The clock of the recording's log times, if known (AnalysisSummary.time_base)."""
    gaps: GapLog = field(default_factory=GapLog)
    """The longest gaps between accepted stamps."""
    _estimator: NutationEstimator | RateNutationEstimator | None = None
    _detector: ReleaseDetector | None = None
    _last_stamp: float = -math.inf
    _held: list[tuple[float, np.ndarray, int]] = field(default_factory=list)
    """Candidates of a jumped time base: (stamp [s], value row, index in the current batch or -1)."""
    _phases_reported: bool = False
    """The rig's statuses carry their phase (the rig node's always do)."""
    _spun_up: bool = True
    """A spin-up was reported since the release in use (True before any rig release)."""
    _first_gaps: list[tuple[float, float]] = field(default_factory=list)
    """(start [s], length [s]) of the gaps before the sensor period is known."""
    _recent_t: np.ndarray = field(default_factory=lambda: np.empty(0))
    _recent_v: np.ndarray = field(default_factory=lambda: np.empty((0, 4)))
    """Accepted samples of the last HISTORY_S: quaternions (N, 4) or rates (N, 3)."""
    _forgot: bool = False
    """Whether an accepted sample has left the history (else it holds every one)."""

    def __post_init__(self) -> None:
        if self.rerun is not None and self.given_config is not None:
            self.rerun.log_config(self.given_config)
        if self.release_time is not None and not self.release_time.after_first_sample:
            self._start_segment(self.release_time.seconds, GIVEN)

    @property
    def fit_origin_s(self) -> float | None:
        """t = 0 of the fit (C is theta_nut there): the release, or the first attitude stamp."""
        if self.release_s is not None:
            return self.release_s
        return self._estimator.t0_s if self._estimator is not None else None

    @property
    def rig(self) -> RigConfig | None:
        """The rig's configuration: received, else given."""
        return self.config or self.given_config

    @property
    def last_sample_s(self) -> float:
        """Stamp of the last accepted sample [s] (-inf before any)."""
        return self._last_stamp

    @property
    def sensor_period_s(self) -> float | None:
        """Sensor frame period [s]: the received configuration's, else estimated from the stamps."""
        return 1.0 / self.config.sensor.rate_hz if self.config is not None else self.estimated_period_s

    # ---- inputs ----------------------------------------------------------------------------

    def on_config(self, toml_text: str) -> None:
        """The rig's configuration (``rig/config``); invalid text is counted undecodable, a changed
        one after attitude samples were used is refused (``refused_configs``)."""
        try:
            config = RigConfig.from_dict(tomllib.loads(toml_text))
        except (tomllib.TOMLDecodeError, SpinrigError):
            self.counts.undecodable += 1
            return
        if config != self.config and self.config is not None and self.counts.attitude:
            self.counts.refused_configs += 1
        elif config != self.config:
            self.config = config
            if self.rerun is not None:
                self.rerun.log_config(config)

    def on_rig_status(self, values: dict[str, str]) -> None:
        """Key/values of the rig's DiagnosticStatus; a new ``release_stamp`` starts a segment
        (unless a release was given), if it is consistent with the data (else it is counted in
        ``refused_releases``): not ahead of the latest attitude stamp by more than
        :func:`jump_bound_s`, and, once the statuses report their phase, after a reported spin-up."""
        if (phase := values.get(PHASE_KEY)) is not None:
            self._phases_reported = True
            self._spun_up |= phase == SPIN_UP_PHASE
        try:
            release = float(values.get(RELEASE_STAMP_KEY) or "nan")
        except ValueError:
            self.counts.undecodable += 1
            return
        if not math.isfinite(release) or release == self.release_s:
            return
        if self.release_time is not None:
            self.ignored_releases += 1
            return
        ahead = math.isfinite(self._last_stamp) and release - self._last_stamp > jump_bound_s(self.sensor_period_s)
        if ahead or (self._phases_reported and not self._spun_up):
            self.counts.refused_releases += 1
            return
        self._spun_up = False
        self._detector = None  # the rig says when it releases
        detected, self.detected_release = self.detected_release, None
        if self._windows_stand(release):
            self._adopt_release(release, new=detected is None)
        else:
            self._start_segment(release, RIG_DIAGNOSTICS, new=detected is None)

    def _windows_stand(self, release: float) -> bool:
        """Whether a release reported at ``release`` [s] keeps the current windows: the history no
        longer holds every sample after it (rebuilt from it, most windows would be lost), and the
        windows all start after it (at the detected release, or at the first sample with no release
        known). A history that holds every sample accepted rebuilds, as if the release had come
        first: so the outcome does not depend on how the input was batched (live and replay agree)."""
        reaches_back = len(self._recent_t) > 0 and (self._recent_t[0] <= release or not self._forgot)
        return (self._estimator is not None and not reaches_back
                and self._estimator.t0_s >= release - SAME_RELEASE_S)

    def _adopt_release(self, release: float, new: bool) -> None:
        """The rig's release for the windows there are (see :meth:`_windows_stand`): the fit's
        origin moves to it."""
        self.release_s, self.release_source = release, RIG_DIAGNOSTICS
        self.segments += new
        self.fit = self._estimate()
        if self.rerun is not None:
            self.rerun.mark_release(release)
            self.rerun.log_event(release, f"motor released (segment {self.segments}, reported late)")

    def give_release(self, t_s: float) -> None:
        """A release given while the data come (the analysis node's ``~/set_release``) at ``t_s``
        [s]: a new segment from there; no detection, and the rig's releases ignored, from then on."""
        self.release_time = ReleaseTime(t_s)
        self._detector = None
        self._start_segment(t_s, GIVEN)

    def _start_segment(self, release: float, source: str, new: bool = True) -> None:
        """A release at ``release`` [s] (from ``source``): the windows and the fit start again
        there; ``new``: count a segment (else the release replaces a detected one)."""
        self.release_s, self.release_source = release, source
        self.segments += new
        self.samples, self.fit = [], None
        self.truth_t, self.truth_theta = [], []
        # windows of the new segment start at the release, whatever arrived before this message
        self._estimator = None
        if self.input_kind is not None:
            self._estimator = self._new_estimator(release)
            after = self._recent_t >= release
            self._take(self._estimator.add(self._recent_t[after], self._recent_v[after]))
        if self.rerun is not None:
            self.rerun.mark_release(release)
            self.rerun.log_event(release, f"motor released (segment {self.segments})")

    def _new_estimator(self, t0_s: float) -> NutationEstimator | RateNutationEstimator:
        if self.input_kind == InputKind.RATES:
            rig = self.rig
            assert rig is not None, "on_body_rates takes no rates without the rig's configuration"
            return RateNutationEstimator(system_inertia(rig), self.window_s, t0_s)
        return NutationEstimator(self.window_s, t0_s)

    def on_attitude(self, t_s: np.ndarray, quaternions: np.ndarray,
                    frame_ids: np.ndarray | Sequence[str] | None = None) -> list[NutationSample]:
        """Decoded attitude samples in arrival order: stamps [s] (N,), (w, x, y, z) body ->
        sensor (N, 4) and, if the messages carry one, each sample's frame_id (N,); returns completed
        windows. Non-finite and zero quaternions are dropped."""
        q = np.asarray(quaternions, dtype=float).reshape(-1, 4)
        norms = np.linalg.norm(q, axis=1)
        valid = np.all(np.isfinite(q), axis=1) & (norms > 0.5)
        return self._on_samples(InputKind.ATTITUDE, np.asarray(t_s, dtype=float),
                                q / np.where(valid, norms, 1.0)[:, None], valid, frame_ids)

    def on_body_rates(self, t_s: np.ndarray, omega: np.ndarray,
                      frame_ids: np.ndarray | Sequence[str] | None = None) -> list[NutationSample]:
        """Body rates of an IMU that gives no orientation, in arrival order: stamps [s] (N,) and
        rates in the IMU's frame (N, 3) [rad/s] (rig_analysis.body_rates: it needs the rig's
        configuration for its inertia), and optionally each sample's frame_id (N,); returns
        completed windows. Non-finite rates are dropped."""
        if self.rig is None:
            raise SpinrigError("theta_nut from body rates needs the rig's inertia: give the rig's configuration")
        w = np.asarray(omega, dtype=float).reshape(-1, 3)
        return self._on_samples(InputKind.RATES, np.asarray(t_s, dtype=float), w, np.all(np.isfinite(w), axis=1),
                                frame_ids)

    def _on_samples(self, kind: InputKind, t: np.ndarray, values: np.ndarray, valid: np.ndarray,
                    frame_ids: np.ndarray | Sequence[str] | None) -> list[NutationSample]:
        if not len(t):
            return []
        if self.input_kind is None:
            self.input_kind = kind
            self._recent_v = np.empty((0, values.shape[1]))
        elif kind != self.input_kind:
            raise SpinrigError(f"a session of {self.input_kind} samples was fed {kind}")
        valid = valid & np.isfinite(t)
        t, values = self._accept(t, values, valid, self._in_frame(frame_ids, valid))
        self.counts.attitude += len(t)
        if not len(t):
            return []
        if self.release_time is not None and self.release_time.after_first_sample and self.release_s is None:
            self._start_segment(float(t[0]) + self.release_time.seconds, GIVEN)
        if self._estimator is None:
            self._estimator = self._new_estimator(self.release_s if self.release_s is not None else float(t[0]))
            if (self.detect_release and kind == InputKind.ATTITUDE and self.release_s is None
                    and self.release_time is None):
                self._detector = ReleaseDetector()
        recent = self._recent_t >= t[-1] - HISTORY_S
        self._forgot |= not recent.all()
        self._recent_t = np.concatenate([self._recent_t[recent], t])
        self._recent_v = np.concatenate([self._recent_v[recent], values])
        if self.rerun is not None and kind == InputKind.ATTITUDE:
            self.rerun.log_attitude(t, values)
        if self._detector is not None and (found := self._detector.add(t, values)) is not None:
            self._detector, self.detected_release = None, found
            self._start_segment(found.t_s, DETECTED)  # from the history, this batch included
            return list(self.samples)
        return self._take(self._estimator.add(t, values))

    def _in_frame(self, frame_ids: np.ndarray | Sequence[str] | None, valid: np.ndarray) -> np.ndarray:
        """Which samples are in the attitude's frame (the first frame_id of a valid sample);
        counts the others as ``foreign_frame``."""
        if frame_ids is None:
            return np.ones(len(valid), dtype=bool)
        frames = np.asarray(frame_ids, dtype=object)
        if self.frame_id is None:
            if not valid.any():
                return np.ones(len(valid), dtype=bool)
            self.frame_id = str(frames[np.flatnonzero(valid)[0]])
        ours = frames == self.frame_id
        self.counts.foreign_frame += int(np.count_nonzero(~ours))
        return ours

    def _accept(self, t: np.ndarray, values: np.ndarray, valid: np.ndarray,
                ours: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The samples to use (stamps, values), in order, of those in the attitude's frame
        (``ours``, the others already counted); counts the dropped ones and the frames missing
        between stamps. A stamp beyond the jump bound is held (module docstring)."""
        keep = np.zeros(len(t), dtype=bool)
        adopted: list[tuple[float, np.ndarray, int]] = []  # candidates of earlier batches, now used
        period = self.sensor_period_s
        last = self._last_stamp
        held = self._held
        for i in range(len(t)):  # sequential: the same decisions whatever the batch boundaries
            ti = float(t[i])
            if not ours[i]:
                continue
            if not valid[i]:
                self.counts.non_finite += 1
            elif held and ti == held[-1][0]:
                self.counts.duplicate += 1
            elif held and 0.0 < ti - held[-1][0] <= jump_bound_s(period):
                held.append((ti, values[i], i))
                self.counts.implausible += 1
                if len(held) >= CONFIRM_SAMPLES:  # a new time base: its samples are used
                    self.counts.implausible -= len(held)
                    if math.isfinite(last):  # the jump was a gap: its frames are missing
                        period = self._count_gap(last, held[0][0], period)
                    for (t_a, _, _), (t_b, _, _) in itertools.pairwise(held):
                        period = self._count_gap(t_a, t_b, period)
                    for sample in held:
                        if sample[2] >= 0:
                            keep[sample[2]] = True
                        else:
                            adopted.append(sample)
                    last, held = ti, []
            elif math.isfinite(last) and ti - last > jump_bound_s(period):
                held = [(ti, values[i], i)]  # a new candidate; earlier ones stay counted
                self.counts.implausible += 1
            elif ti == last:
                self.counts.duplicate += 1
            elif ti < last:
                self.counts.out_of_order += 1
            else:
                if math.isfinite(last):
                    period = self._count_gap(last, ti, period)
                keep[i] = True
                last, held = ti, []
        self._last_stamp = last
        self._held = [(t_h, np.array(v_h), -1) for t_h, v_h, _ in held]
        if not adopted:
            return t[keep], values[keep]
        return (np.concatenate([[a[0] for a in adopted], t[keep]]),
                np.concatenate([np.array([a[1] for a in adopted]).reshape(-1, values.shape[1]), values[keep]]))

    def _count_gap(self, start: float, end: float, period: float | None) -> float | None:
        """Count the frames missing between accepted stamps ``start`` and ``end`` [s]; returns the
        period."""
        if period is None:
            return self._gap_before_period(start, end)
        missing = max(0, round((end - start) / period) - 1)
        if missing:
            self.counts.missing += missing
            self.gaps.add(start, end - start)
        return period

    def _gap_before_period(self, start: float, end: float) -> float | None:
        """Collect the first gaps until the period can be estimated; then count their missing frames."""
        self._first_gaps.append((start, end - start))
        if len(self._first_gaps) < PERIOD_SAMPLES:
            return None
        period = float(np.median([length for _, length in self._first_gaps]))
        self.estimated_period_s = period
        first, self._first_gaps = self._first_gaps, []
        for gap_start, length in first:
            self._count_gap(gap_start, gap_start + length, period)
        return period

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
            self._start_segment(found.t_s, DETECTED)
        if self._estimator is not None:
            self._take(self._estimator.flush())
        return self.fit

    # ---- outputs ---------------------------------------------------------------------------

    def _estimate(self) -> TnutEstimate | None:
        """The T_nut fit of the windows there are, degraded if its data lost too much."""
        fit = estimate_tnut(self.samples, self.fit_origin_s, target_rel=self.target_rel)
        return degraded(fit, self.missing_fraction, self.gaps.longest())

    def _take(self, new: list[NutationSample]) -> list[NutationSample]:
        if not new:
            return new
        self.samples.extend(new)
        if self.rerun is not None:
            self.rerun.log_nutation(new)
        previous = self.fit.verdict if self.fit else None
        self.fit = self._estimate()
        if self.rerun is not None and self.fit is not None:
            now = new[-1].t_s
            truth = self.truth_fit()
            self.rerun.log_fit(now, self.fit, truth.t_nut_s if truth else None, self.release_s is not None)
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
            config_name=self.rig.name if self.rig else None,
            fit=self.fit,
            truth_t_nut_s=truth.t_nut_s if truth else None,
            error_vs_truth=(self.fit.t_nut_s / truth.t_nut_s - 1.0) if truth and self.fit else None,
            release_stamp_s=self.release_s,
            segments=self.segments,
            n_windows=len(self.samples),
            inputs=replace(self.counts),
            missing_fraction=self.missing_fraction,
            sensor_dropout_prob=self.config.sensor.loss_fraction if self.config is not None else None,
            time_base=self.time_base,
            longest_gaps=self.gaps.longest(),
            first_sample_stamp_s=self.fit_origin_s if self.release_s is None else None,
            gross_frames=sum(sample.n_gross for sample in self.samples),
            release_detection=self.release_evidence(),
        )

    def release_evidence(self) -> dict[str, float] | None:
        """AnalysisSummary.release_detection of the release in use, if it was detected."""
        found = self.detected_release
        if self.release_source != DETECTED or found is None:
            return None
        return {"onset_ratio": found.ratio, "threshold": ONSET_RATIO, "quiet_ratio": found.quiet_ratio}

    @property
    def missing_fraction(self) -> float | None:
        """Missing frames / expected frames (None before the sensor rate is known)."""
        expected = self.counts.attitude + self.counts.missing
        return self.counts.missing / expected if self.sensor_period_s is not None and expected else None

    def summary_markdown(self) -> str:
        """The summary as Markdown, for the Rerun summary panel."""
        return summary_markdown(self.summary())
