"""The rig's visual attitude sensor: pure NumPy, no ROS.

A camera (frame ``rig_camera``, rotated from rig_world by ``camera_rotation_deg``) sees a marker
(frame ``rig_marker``, rotated from the main body by ``marker_rotation_deg``: the mount's
misalignment). Frame k is exposed at t_k = k / rate_hz [s]. Its error is a small rotation about
the camera's axes, e_k = white_k + bias + drift_k [rad], and the measurement is

    q_meas = exp(e_k) (x) q_camera^-1 (x) q_true (x) q_marker
    (quaternions w, x, y, z: q_true body -> rig_world, q_camera camera -> rig_world,
     q_marker marker -> body; q_meas marker -> camera)

after which each component of q_meas's rotation vector is rounded to ``quantization_deg``. The
drift is a first-order Gauss-Markov process per axis, discretised exactly:
d_k = a d_(k-1) + sigma sqrt(1 - a^2) n_k, a = exp(-1 / (rate_hz tau)), stationary from frame 0.
The frame's stamp is its exposure time plus white Gaussian jitter (``stamp_jitter_s``); it leaves
the sensor ``latency_s`` after its exposure.

Dropouts follow a Gilbert-Elliott model: in the good state a frame is lost with probability
``dropout_prob`` (independently); a burst (the bad state, every frame lost) starts at a frame with
probability ``dropout_burst_prob`` and ends after each frame with probability
1 / ``dropout_burst_frames`` (a geometric length of that mean). The chain is stationary from
frame 0. With ``dropout_burst_prob`` = 0 the losses are independent.

Random numbers are keyed by frame index: the frames [b B, (b + 1) B) draw from their own
generator ``Generator(PCG64(SeedSequence(seed, spawn_key=(b,))))``, so a frame's measurement
depends only on the seed, its index and the true attitude, never on how frames are requested
(in which chunks, in which order, or again after the rig node discards frames produced ahead).
The drift and the burst chain carry their state from block to block.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import accumulate

import numpy as np

from rig_sim.config import Sensor
from rig_sim.quaternion import quat_conjugate, quat_multiply, quat_to_rotvec, rotvec_to_quat

BLOCK_FRAMES = 1024
"""Frames per random block (one generator each)."""
BLOCK_CACHE = 4
"""Blocks of draws kept in memory (the rig node reads frames nearly in order)."""
DRAWS_PER_FRAME = 6
"""Standard normals per frame: 3 white noise, 3 drift innovations. Then, per frame of the block
in turn, a uniform for the independent dropout, a standard normal for the stamp jitter and a
uniform for the burst chain (drawn after the others, so they leave those streams as they were)."""


def first_order_filter(x: np.ndarray, decay: float, z0: np.ndarray) -> np.ndarray:
    """y_k = decay y_(k-1) + x_k down each column of x (N, m), from y_0 = z0 + x_0 (z0: (m,)): what
    ``scipy.signal.lfilter([1], [1, -decay], x, axis=0, zi=z0[None])`` returns, bit for bit, without
    importing scipy.signal (1.2 s, a third of the rig node's start-up)."""
    y = np.empty_like(x)
    for j, column in enumerate(x.T.tolist()):
        y[:, j] = list(accumulate(column[1:], lambda prev, new: decay * prev + new, initial=float(z0[j]) + column[0]))
    return y


@dataclass(frozen=True)
class Measurements:
    """Sensor output for a run of frames (N frames)."""

    frame: np.ndarray
    """(N,) frame indices."""
    exposure_s: np.ndarray
    """(N,) exposure times [s]."""
    stamp_s: np.ndarray
    """(N,) the stamps the sensor reports: exposure time + jitter [s]."""
    publish_s: np.ndarray
    """(N,) times the frames leave the sensor: exposure + latency [s]."""
    quat: np.ndarray
    """(N, 4) measured attitude (w, x, y, z), marker -> camera, in the hemisphere of the true one."""
    valid: np.ndarray
    """(N,) False for a lost frame (dropout)."""
    error_rad: np.ndarray
    """(N, 3) error rotation white + bias + drift about camera X, Y, Z [rad], before quantization."""


@dataclass(frozen=True)
class _Block:
    """One block's draws: error (B, 3) [rad], valid (B,), stamp jitter (B,) [s]."""

    error: np.ndarray
    valid: np.ndarray
    jitter_s: np.ndarray


class VisualSensor:
    """Deterministic visual sensor model of ``config.sensor`` (see the module docstring)."""

    def __init__(self, params: Sensor) -> None:
        self.params = params
        self._noise_rad = np.radians(params.noise_deg)
        self._bias_rad = np.radians(params.bias_deg)
        self._drift_rad = math.radians(params.drift_sigma_deg)
        self._decay = math.exp(-1.0 / (params.rate_hz * params.drift_tau_s))
        self._quantum_rad = math.radians(params.quantization_deg)
        self._marker = _rotation(params.marker_rotation_deg)
        self._camera_inverse = _rotation(params.camera_rotation_deg)
        if self._camera_inverse is not None:
            self._camera_inverse = quat_conjugate(self._camera_inverse)
        self._burst_end = 1.0 / params.dropout_burst_frames
        self._blocks: dict[int, _Block] = {}
        self._carry: dict[int, tuple[np.ndarray, bool]] = {}
        """(drift, in a burst) after the last frame of each block computed so far (the AR(1)
        recursion's and the burst chain's state)."""

    @property
    def variance_rad2(self) -> np.ndarray:
        """(3,) white-noise variances about camera X, Y, Z [rad^2]."""
        return self._noise_rad**2

    @property
    def camera_aligned(self) -> bool:
        """True if the camera frame is rig_world (no ``camera_rotation_deg``)."""
        return self._camera_inverse is None

    def exposure_s(self, frames: np.ndarray | int) -> np.ndarray:
        """Exposure times [s] of frame indices (an array of them, or one)."""
        return np.asarray(frames) / self.params.rate_hz

    def first_frame_after(self, t_s: float) -> int:
        """Smallest frame index whose exposure time is later than t_s."""
        k = max(0, math.floor(t_s * self.params.rate_hz) + 1)
        while k > 0 and (k - 1) / self.params.rate_hz > t_s:
            k -= 1
        while k / self.params.rate_hz <= t_s:
            k += 1
        return k

    def errors(self, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(error rotation vectors (N, 3) [rad], valid (N,)) of frame indices >= 0, any order."""
        error, valid, _ = self._draws(frames)
        return error, valid

    def measure(self, frames: np.ndarray, q_true: np.ndarray) -> Measurements:
        """Measurements of frames whose true main-body attitudes (N, 4) (body -> rig_world) are
        q_true (need not be normalised)."""
        frames = np.asarray(frames, dtype=np.int64)
        ideal = q_true / np.linalg.norm(q_true, axis=1, keepdims=True)
        if self._marker is not None:
            ideal = quat_multiply(ideal, self._marker)
        if self._camera_inverse is not None:
            ideal = quat_multiply(self._camera_inverse, ideal)
        error, valid, jitter = self._draws(frames)
        quat = quat_multiply(rotvec_to_quat(error), ideal)
        if self._quantum_rad > 0.0:
            quat = rotvec_to_quat(self._quantum_rad * np.round(quat_to_rotvec(quat) / self._quantum_rad))
        quat = np.where(np.sum(quat * ideal, axis=1, keepdims=True) < 0.0, -quat, quat)
        exposure = self.exposure_s(frames)
        return Measurements(frame=frames, exposure_s=exposure, stamp_s=exposure + jitter,
                            publish_s=exposure + self.params.latency_s, quat=quat, valid=valid, error_rad=error)

    def _draws(self, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(error (N, 3) [rad], valid (N,), stamp jitter (N,) [s]) of frame indices >= 0."""
        frames = np.asarray(frames, dtype=np.int64)
        if frames.size and frames.min() < 0:
            raise ValueError("frame indices must be >= 0")
        error = np.empty((frames.size, 3))
        valid = np.empty(frames.size, dtype=bool)
        jitter = np.empty(frames.size)
        blocks = frames // BLOCK_FRAMES
        for b in np.unique(blocks):
            pick = blocks == b
            block = self._block(int(b))
            offset = frames[pick] - b * BLOCK_FRAMES
            error[pick], valid[pick], jitter[pick] = block.error[offset], block.valid[offset], block.jitter_s[offset]
        return error, valid, jitter

    def _block(self, b: int) -> _Block:
        """Block b's draws; the drift recursion and the burst chain run block by block."""
        if b not in self._blocks:
            first = max((k for k in self._carry if k < b), default=-1) + 1
            for k in range(first, b + 1):
                block = self._draw(k)
            if len(self._blocks) >= BLOCK_CACHE:
                self._blocks.pop(next(iter(self._blocks)))
            self._blocks[b] = block
        return self._blocks[b]

    def _draw(self, b: int) -> _Block:
        """Block b's draws; needs the state after block b - 1 (stored by the previous call)."""
        p = self.params
        generator = np.random.Generator(np.random.PCG64(np.random.SeedSequence(p.seed, spawn_key=(b,))))
        normal = generator.standard_normal((BLOCK_FRAMES, DRAWS_PER_FRAME))
        kept = generator.random(BLOCK_FRAMES) >= p.dropout_prob
        jitter = generator.standard_normal(BLOCK_FRAMES) * p.stamp_jitter_s
        chain = generator.random(BLOCK_FRAMES)
        innovation = normal[:, 3:] * (self._drift_rad * math.sqrt(1.0 - self._decay**2))
        if b == 0:
            innovation[0] = normal[0, 3:] * self._drift_rad  # stationary start
            state = np.zeros(3)
            in_burst = None
        else:
            drift_end, in_burst = self._carry[b - 1]
            state = self._decay * drift_end
        drift = first_order_filter(innovation, self._decay, state)
        burst = self._bursts(chain, in_burst)
        self._carry[b] = (drift[-1].copy(), bool(burst[-1]))
        return _Block(normal[:, :3] * self._noise_rad + self._bias_rad + drift, kept & ~burst, jitter)

    def _bursts(self, u: np.ndarray, in_burst: bool | None) -> np.ndarray:
        """(B,) True for the frames of a burst: the bad state of the Gilbert-Elliott chain driven
        by uniforms u; ``in_burst`` is the state before the block (None: draw it stationary)."""
        start = self.params.dropout_burst_prob
        burst = np.zeros(len(u), dtype=bool)
        if start == 0.0:
            return burst
        end = self._burst_end
        state = u[0] < start / (start + end) if in_burst is None else (u[0] >= end if in_burst else u[0] < start)
        burst[0] = state
        for k in range(1, len(u)):
            state = u[k] >= end if state else u[k] < start
            burst[k] = state
        return burst


def _rotation(rotvec_deg: tuple[float, float, float]) -> np.ndarray | None:
    """Unit quaternion (4,) of a rotation vector [deg]; None for no rotation (skipped, exactly)."""
    if not any(rotvec_deg):
        return None
    return rotvec_to_quat(np.radians(rotvec_deg))
