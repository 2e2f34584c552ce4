"""The rig's visual attitude sensor: pure NumPy, no ROS.

Frame k is exposed at t_k = k / rate_hz [s]. Its error is a small rotation about the axes of the
inertial frame (rig_world), e_k = white_k + bias + drift_k [rad], and the measurement is

    q_meas = exp(e_k) (x) q_true        (quaternions w, x, y, z, body -> world)

after which each component of q_meas's rotation vector is rounded to ``quantization_deg``. The
drift is a first-order Gauss-Markov process per axis, discretised exactly:
d_k = a d_(k-1) + sigma sqrt(1 - a^2) n_k, a = exp(-1 / (rate_hz tau)), stationary from frame 0.
A frame is lost with probability ``dropout_prob`` and leaves the sensor ``latency_s`` after its
exposure.

Random numbers are keyed by frame index: the frames [b B, (b + 1) B) draw from their own
generator ``Generator(PCG64(SeedSequence(seed, spawn_key=(b,))))``, so a frame's measurement
depends only on the seed, its index and the true attitude, never on how frames are requested
(in which chunks, in which order, or again after the rig node discards frames produced ahead).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import accumulate

import numpy as np

from rig_sim.config import Sensor

BLOCK_FRAMES = 1024
"""Frames per random block (one generator each)."""
BLOCK_CACHE = 4
"""Blocks of draws kept in memory (the rig node reads frames nearly in order)."""
DRAWS_PER_FRAME = 6
"""Standard normals per frame: 3 white noise, 3 drift innovations (then one uniform for dropout)."""


def first_order_filter(x: np.ndarray, decay: float, z0: np.ndarray) -> np.ndarray:
    """y_k = decay y_(k-1) + x_k down each column of x (N, m), from y_0 = z0 + x_0 (z0: (m,)): what
    ``scipy.signal.lfilter([1], [1, -decay], x, axis=0, zi=z0[None])`` returns, bit for bit, without
    importing scipy.signal (1.2 s, a third of the rig node's start-up)."""
    y = np.empty_like(x)
    for j, column in enumerate(x.T.tolist()):
        y[:, j] = list(accumulate(column[1:], lambda prev, new: decay * prev + new, initial=float(z0[j]) + column[0]))
    return y


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products a (x) b of quaternions (..., 4), scalar first."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Inverse of unit quaternions (..., 4)."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def rotvec_to_quat(r: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) of rotation vectors r (..., 3) [rad] (exp map)."""
    angle = np.linalg.norm(r, axis=-1, keepdims=True)
    half_sinc = 0.5 * np.sinc(angle / (2.0 * np.pi))  # sin(angle / 2) / angle, finite at 0
    return np.concatenate([np.cos(0.5 * angle), r * half_sinc], axis=-1)


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) [rad], angle in [0, pi], of unit quaternions (..., 4) (log map)."""
    q = np.where(q[..., :1] < 0.0, -q, q)
    w, v = q[..., 0], q[..., 1:]
    norm = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(norm, w)
    scale = np.divide(angle, norm, out=np.full_like(norm, 2.0), where=norm > 0.0)
    return v * scale[..., None]


@dataclass(frozen=True)
class Measurements:
    """Sensor output for a run of frames (N frames)."""

    frame: np.ndarray
    """(N,) frame indices."""
    exposure_s: np.ndarray
    """(N,) exposure times [s] (the message stamps)."""
    publish_s: np.ndarray
    """(N,) times the frames leave the sensor: exposure + latency [s]."""
    quat: np.ndarray
    """(N, 4) measured attitude (w, x, y, z), body -> world, in the hemisphere of the true one."""
    valid: np.ndarray
    """(N,) False for a lost frame (dropout)."""
    error_rad: np.ndarray
    """(N, 3) error rotation white + bias + drift about world X, Y, Z [rad], before quantization."""


class VisualSensor:
    """Deterministic visual sensor model of ``config.sensor`` (see the module docstring)."""

    def __init__(self, params: Sensor) -> None:
        self.params = params
        self._noise_rad = np.radians(params.noise_deg)
        self._bias_rad = np.radians(params.bias_deg)
        self._drift_rad = math.radians(params.drift_sigma_deg)
        self._decay = math.exp(-1.0 / (params.rate_hz * params.drift_tau_s))
        self._quantum_rad = math.radians(params.quantization_deg)
        self._blocks: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._drift_end: dict[int, np.ndarray] = {}
        """Drift of the last frame of each block computed so far (the AR(1) recursion's state)."""

    @property
    def variance_rad2(self) -> np.ndarray:
        """(3,) white-noise variances about world X, Y, Z [rad^2]."""
        return self._noise_rad**2

    def exposure_s(self, frames: np.ndarray) -> np.ndarray:
        """Exposure times [s] of frame indices."""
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
        frames = np.asarray(frames, dtype=np.int64)
        if frames.size and frames.min() < 0:
            raise ValueError("frame indices must be >= 0")
        error = np.empty((frames.size, 3))
        valid = np.empty(frames.size, dtype=bool)
        blocks = frames // BLOCK_FRAMES
        for b in np.unique(blocks):
            pick = blocks == b
            block_error, block_valid = self._block(int(b))
            offset = frames[pick] - b * BLOCK_FRAMES
            error[pick] = block_error[offset]
            valid[pick] = block_valid[offset]
        return error, valid

    def measure(self, frames: np.ndarray, q_true: np.ndarray) -> Measurements:
        """Measurements of frames whose true attitudes (N, 4) are q_true (need not be normalised)."""
        frames = np.asarray(frames, dtype=np.int64)
        q_true = q_true / np.linalg.norm(q_true, axis=1, keepdims=True)
        error, valid = self.errors(frames)
        quat = quat_multiply(rotvec_to_quat(error), q_true)
        if self._quantum_rad > 0.0:
            quat = rotvec_to_quat(self._quantum_rad * np.round(quat_to_rotvec(quat) / self._quantum_rad))
        quat = np.where(np.sum(quat * q_true, axis=1, keepdims=True) < 0.0, -quat, quat)
        exposure = self.exposure_s(frames)
        return Measurements(frame=frames, exposure_s=exposure, publish_s=exposure + self.params.latency_s,
                            quat=quat, valid=valid, error_rad=error)

    def _block(self, b: int) -> tuple[np.ndarray, np.ndarray]:
        """(error (B, 3) [rad], valid (B,)) of block b; the drift recursion runs block by block."""
        if b not in self._blocks:
            first = max((k for k in self._drift_end if k < b), default=-1) + 1
            for k in range(first, b + 1):
                block = self._draw(k)
            if len(self._blocks) >= BLOCK_CACHE:
                self._blocks.pop(next(iter(self._blocks)))
            self._blocks[b] = block
        return self._blocks[b]

    def _draw(self, b: int) -> tuple[np.ndarray, np.ndarray]:
        """Block b's draws; needs the drift at the end of block b - 1 (stored by the previous call)."""
        generator = np.random.Generator(np.random.PCG64(np.random.SeedSequence(self.params.seed, spawn_key=(b,))))
        normal = generator.standard_normal((BLOCK_FRAMES, DRAWS_PER_FRAME))
        valid = generator.random(BLOCK_FRAMES) >= self.params.dropout_prob
        innovation = normal[:, 3:] * (self._drift_rad * math.sqrt(1.0 - self._decay**2))
        if b == 0:
            innovation[0] = normal[0, 3:] * self._drift_rad  # stationary start
            state = np.zeros(3)
        else:
            state = self._decay * self._drift_end[b - 1]
        drift = first_order_filter(innovation, self._decay, state)
        self._drift_end[b] = drift[-1].copy()
        return normal[:, :3] * self._noise_rad + self._bias_rad + drift, valid
