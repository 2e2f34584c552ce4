"""Equations of motion of the rigid tree (Sec. III.B), compiled with Numba.

Bodies: the main body (body 1) on a spherical joint at the bearing O (ground, gravity along -Z of
the inertial frame) or on a free joint (space, no gravity), and one liquid body per tank on a
spherical joint at the tank centre. Kane's method with generalized speeds

    u = [omega_1 (body-1 frame), v_O (inertial, space only), omega_rel_k (L_k frame), ...]

gives M(y) du/dt = f(y, u), the same system as Eq. (15). All vectors are resolved in the body-1
frame while assembling. Attitudes are quaternions (singularity-free); the state vector is

    y = [q_1 (4), omega_1 (3), v_O (3, space only), (q_k (4), omega_rel_k (3)) for each liquid]

where q_1 maps body 1 to inertial and q_k maps L_k to its reference frame L0_k (fixed in body 1).
Liquid friction (Eq. 9b) enters as the generalized force on omega_rel_k; the friction force
(Eq. 9a) acts at the joint and is absorbed by the constraint.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from rig_sim import vec3 as v3
from rig_sim.rotations import quat_rate


@dataclass(frozen=True)
class RigModel:
    """Numeric model of the rig (SI units); :attr:`packed` is what the compiled kernels read."""

    space: bool
    gravity: float
    """g [m/s^2] along -Z of the inertial frame (0 in space)."""
    mass1: float
    inertia1: np.ndarray
    """(3, 3) main body inertia about its c.m., body frame [kg m^2]."""
    com1: np.ndarray
    """(3,) main body c.m. relative to O, body frame [m]."""
    mass: np.ndarray
    """(n,) liquid masses [kg]."""
    inertia: np.ndarray
    """(n, 2) liquid inertia about its c.m. in L: transverse I_a and axial I_b [kg m^2]."""
    com_offset: np.ndarray
    """(n,) l_z: liquid c.m. distance from the tank centre along Z_L [m]."""
    center: np.ndarray
    """(n, 3) tank centres relative to O, body frame [m]."""
    frame0: np.ndarray
    """(n, 3, 3) rotation L0_k -> body 1 (columns: X_L0, Y_L0, Z_L0)."""
    fric_s: np.ndarray
    """(n,) sloshing coefficient k_s: tau_s = k_s w_s^(N_s-1) (w_x, w_y, 0) [N m (s/rad)^N_s]."""
    fric_a: np.ndarray
    """(n,) agitation coefficient k_a: tau_a = k_a |w_z|^(N_a-1) w_z e_z [N m (s/rad)^N_a]."""
    exp_s: np.ndarray
    exp_a: np.ndarray
    packed: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        head = [float(self.space), self.gravity, self.mass1, *self.inertia1.ravel(), *self.com1, self.n_liquids]
        rows = [
            [self.mass[k], *self.inertia[k], self.com_offset[k], *self.center[k], *self.frame0[k].ravel(),
             self.fric_s[k], self.fric_a[k], self.exp_s[k], self.exp_a[k]]
            for k in range(self.n_liquids)
        ]
        packed = np.array(head + [x for row in rows for x in row], dtype=float)
        packed.setflags(write=False)
        object.__setattr__(self, "packed", packed)

    @property
    def n_liquids(self) -> int:
        return len(self.mass)

    @property
    def liquid_offset(self) -> int:
        """Index of the first liquid block in the state vector."""
        return 10 if self.space else 7

    @property
    def n_states(self) -> int:
        return self.liquid_offset + 7 * self.n_liquids


# Layout of RigModel.packed: header, then one row per liquid.
_HEAD = 16
_ROW = 20


@njit(cache=True, inline="always")
def _liquid_params(p, k):
    """(m, I_a, I_b, l_z, tank centre, frame0 rows, k_s, k_a, N_s, N_a) of liquid k."""
    o = _HEAD + _ROW * k
    frame0 = ((p[o + 7], p[o + 8], p[o + 9]), (p[o + 10], p[o + 11], p[o + 12]), (p[o + 13], p[o + 14], p[o + 15]))
    return (p[o], p[o + 1], p[o + 2], p[o + 3], (p[o + 4], p[o + 5], p[o + 6]), frame0,
            p[o + 16], p[o + 17], p[o + 18], p[o + 19])


@njit(cache=True, inline="always")
def _state_offsets(p):
    """(space, number of liquids, index of the first liquid block in y, size of the main block x)."""
    space = p[0] > 0.5
    return space, int(p[15]), 10 if space else 7, 6 if space else 3


@njit(cache=True)
def friction_torque(omega_rel, k_s, k_a, n_s, n_a):
    """Eq. (9b) in the L frame [N m]; continuous at w_s = 0 and w_z = 0 (it vanishes there for N > 0)."""
    wx, wy, wz = omega_rel[0], omega_rel[1], omega_rel[2]
    ws = (wx * wx + wy * wy) ** 0.5
    gain_s = k_s * ws ** (n_s - 1.0) if ws > 0.0 else 0.0
    wa = abs(wz)
    gain_a = k_a * wa ** (n_a - 1.0) if wa > 0.0 else 0.0
    return (gain_s * wx, gain_s * wy, gain_a * wz)


@njit(cache=True)
def _blocks(y, p):
    """Block form of Kane's equations M du/dt = f.

    The speeds split into the main block x = [omega_1, v_O in body-1 components (space only)] and
    one block u_k = omega_rel_k per liquid (L_k frame). Returns (M_xx, f_x, C, D, f_u, R_1): C[k]
    is the (3, nx) coupling of u_k with x, D[k] the constant diagonal of the u_k u_k block, f_u[k]
    the liquid's generalized force, R_1 the body-1 -> inertial rotation.
    """
    space, n, base, nx = _state_offsets(p)
    rot1 = v3.quat_matrix(y[0], y[1], y[2], y[3])
    omega = (y[4], y[5], y[6])
    g1 = v3.tmul(rot1, (0.0, 0.0, -p[1]))
    mxx = np.zeros((nx, nx))
    fx = np.zeros(nx)
    coupling = np.zeros((n, 3, nx))
    diag = np.empty((n, 3))
    fu = np.empty((n, 3))

    # Main body: c.m. at com1, no relative rotation.
    m1 = p[2]
    inertia1 = ((p[3], p[4], p[5]), (p[6], p[7], p[8]), (p[9], p[10], p[11]))
    r = (p[12], p[13], p[14])
    force = v3.scale(v3.sub(g1, v3.cross(omega, v3.cross(omega, r))), m1)
    moment = v3.sub(v3.cross(r, force), v3.cross(omega, v3.mul(inertia1, omega)))
    _add_point_mass(mxx, m1, r, space)
    for i in range(3):
        fx[i] += moment[i]
        for j in range(3):
            mxx[i, j] += inertia1[i][j]
        if space:
            fx[3 + i] += force[i]

    for k in range(n):
        m, ia, ib, l, center, frame0, k_s, k_a, n_s, n_a = _liquid_params(p, k)
        o = base + 7 * k
        rot = v3.matmul(frame0, v3.quat_matrix(y[o], y[o + 1], y[o + 2], y[o + 3]))
        u = (y[o + 4], y[o + 5], y[o + 6])
        d_l = (0.0, 0.0, l)
        rho = v3.add(v3.tmul(rot, center), d_l)  # liquid c.m. relative to O, L frame
        omega_l = v3.tmul(rot, omega)
        big_omega = v3.add(omega_l, u)
        ud = v3.cross(u, d_l)
        acc = v3.add(v3.add(v3.cross(u, ud), v3.scale(v3.cross(omega_l, ud), 2.0)),
                     v3.cross(omega_l, v3.cross(omega_l, rho)))
        alpha = v3.cross(omega_l, u)
        j_omega = (ia * big_omega[0], ia * big_omega[1], ib * big_omega[2])
        force = v3.scale(v3.sub(v3.tmul(rot, g1), acc), m)
        torque = v3.sub((-ia * alpha[0], -ia * alpha[1], -ib * alpha[2]), v3.cross(big_omega, j_omega))
        fric = friction_torque(u, k_s, k_a, n_s, n_a)
        gen_u = v3.add(v3.add(v3.cross(d_l, force), torque), fric)
        gen_x = v3.mul(rot, v3.add(v3.cross(rho, force), torque))
        force_1 = v3.mul(rot, force)
        # M_xx: point mass at r plus the liquid's own inertia R J_L R^T.
        _add_point_mass(mxx, m, v3.mul(rot, rho), space)
        # Coupling rows in L: [B^T R^T, m [d_L x] R^T] with B^T = J_L - m [d_L x][rho x].
        bt = ((ia + m * l * rho[2], 0.0, -m * l * rho[0]), (0.0, ia + m * l * rho[2], -m * l * rho[1]), (0.0, 0.0, ib))
        for i in range(3):
            fu[k, i] = gen_u[i]
            fx[i] += gen_x[i]
            if space:
                fx[3 + i] += force_1[i]
            for j in range(3):
                mxx[i, j] += ia * (rot[i][0] * rot[j][0] + rot[i][1] * rot[j][1]) + ib * rot[i][2] * rot[j][2]
                coupling[k, i, j] = v3.dot(bt[i], rot[j])
            if space:
                coupling[k, 0, 3 + i] = -m * l * rot[i][1]
                coupling[k, 1, 3 + i] = m * l * rot[i][0]
        diag[k, 0] = ia + m * l * l
        diag[k, 1] = ia + m * l * l
        diag[k, 2] = ib
    return mxx, fx, coupling, diag, fu, rot1


@njit(cache=True)
def _add_point_mass(mxx, m, r, space):
    """Add a point mass m at r (body-1 frame) to the main block: m (|r|^2 I - r r^T), m [r x], m I."""
    rr = v3.dot(r, r)
    skew = ((0.0, -r[2], r[1]), (r[2], 0.0, -r[0]), (-r[1], r[0], 0.0))
    for i in range(3):
        for j in range(3):
            mxx[i, j] += m * ((rr if i == j else 0.0) - r[i] * r[j])
            if space:
                mxx[i, 3 + j] += m * skew[i][j]
                mxx[3 + j, i] += m * skew[i][j]
        if space:
            mxx[3 + i, 3 + i] += m


@njit(cache=True)
def mass_matrix_and_forces(y, p):
    """Full (M, f) of M du/dt = f with u = [omega_1, v_O (body-1 components, space), omega_rel_k...]."""
    mxx, fx, coupling, diag, fu, _ = _blocks(y, p)
    nx = len(fx)
    n = len(fu)
    mat = np.zeros((nx + 3 * n, nx + 3 * n))
    f = np.zeros(nx + 3 * n)
    mat[:nx, :nx] = mxx
    f[:nx] = fx
    for k in range(n):
        c0 = nx + 3 * k
        mat[c0:c0 + 3, :nx] = coupling[k]
        mat[:nx, c0:c0 + 3] = coupling[k].T
        for i in range(3):
            mat[c0 + i, c0 + i] = diag[k, i]
        f[c0:c0 + 3] = fu[k]
    return mat, f


@njit(cache=True)
def _cholesky_solve(a, b):
    """Solve a x = b for a small symmetric positive definite matrix a (overwrites a)."""
    n = len(b)
    for j in range(n):
        s = a[j, j]
        for k in range(j):
            s -= a[j, k] * a[j, k]
        a[j, j] = np.sqrt(s)
        for i in range(j + 1, n):
            s = a[i, j]
            for k in range(j):
                s -= a[i, k] * a[j, k]
            a[i, j] = s / a[j, j]
    x = b.copy()
    for i in range(n):
        for k in range(i):
            x[i] -= a[i, k] * x[k]
        x[i] /= a[i, i]
    for i in range(n - 1, -1, -1):
        for k in range(i + 1, n):
            x[i] -= a[k, i] * x[k]
        x[i] /= a[i, i]
    return x


@njit(cache=True)
def derivatives(y, p):
    """dy/dt at state y. The liquid blocks are eliminated first (Schur complement on the constant
    diagonal D_k), leaving a 3x3 (ground) or 6x6 (space) system for the main block."""
    space, n, base, nx = _state_offsets(p)
    schur, rhs, coupling, diag, fu, rot1 = _blocks(y, p)
    for k in range(n):
        for i in range(3):
            inv = 1.0 / diag[k, i]
            for a in range(nx):
                rhs[a] -= coupling[k, i, a] * inv * fu[k, i]
                for b in range(nx):
                    schur[a, b] -= coupling[k, i, a] * inv * coupling[k, i, b]
    xdot = _cholesky_solve(schur, rhs)
    ydot = np.empty_like(y)
    quat_rate(y[0:4], y[4:7], ydot[0:4])
    ydot[4:7] = xdot[0:3]
    if space:
        vdot = v3.mul(rot1, (xdot[3], xdot[4], xdot[5]))  # v_O is stored in the inertial frame
        ydot[7], ydot[8], ydot[9] = vdot
    for k in range(n):
        o = base + 7 * k
        quat_rate(y[o:o + 4], y[o + 4:o + 7], ydot[o:o + 4])
        for i in range(3):
            s = fu[k, i]
            for a in range(nx):
                s -= coupling[k, i, a] * xdot[a]
            ydot[o + 4 + i] = s / diag[k, i]
    return ydot


@njit(cache=True)
def invariants(ys, p):
    """For states ys (N, n_states): energy [J], angular momentum [N m s] in the inertial and in the
    body-1 frame, and the linear momentum [kg m/s] (inertial), from the bodies' velocities.

    Angular momentum is about O on the ground and about the system c.m. in space (Sec. IV.C).
    """
    space, n, base, _ = _state_offsets(p)
    count = ys.shape[0]
    energy = np.empty(count)
    h_inertial = np.empty((count, 3))
    h_body = np.empty((count, 3))
    p_inertial = np.empty((count, 3))
    m1 = p[2]
    inertia1 = ((p[3], p[4], p[5]), (p[6], p[7], p[8]), (p[9], p[10], p[11]))
    com1 = (p[12], p[13], p[14])
    for s in range(count):
        y = ys[s]
        rot1 = v3.quat_matrix(y[0], y[1], y[2], y[3])
        omega = (y[4], y[5], y[6])
        v_o = v3.tmul(rot1, (y[7], y[8], y[9])) if space else (0.0, 0.0, 0.0)
        g1 = v3.tmul(rot1, (0.0, 0.0, -p[1]))
        vel = v3.add(v_o, v3.cross(omega, com1))
        total = m1
        first = v3.scale(com1, m1)  # first mass moment about O
        lin = v3.scale(vel, m1)
        ang = v3.add(v3.scale(v3.cross(com1, vel), m1), v3.mul(inertia1, omega))
        e = 0.5 * m1 * v3.dot(vel, vel) + 0.5 * v3.dot(omega, v3.mul(inertia1, omega)) - m1 * v3.dot(g1, com1)
        for k in range(n):
            m, ia, ib, l, center, frame0, _, _, _, _ = _liquid_params(p, k)
            o = base + 7 * k
            rot = v3.matmul(frame0, v3.quat_matrix(y[o], y[o + 1], y[o + 2], y[o + 3]))
            d = v3.scale(v3.column(rot, 2), l)
            r = v3.add(center, d)
            w = v3.mul(rot, (y[o + 4], y[o + 5], y[o + 6]))
            vel = v3.add(v3.add(v_o, v3.cross(omega, r)), v3.cross(w, d))
            big_omega_l = v3.tmul(rot, v3.add(omega, w))
            j_omega = v3.mul(rot, (ia * big_omega_l[0], ia * big_omega_l[1], ib * big_omega_l[2]))
            e += 0.5 * m * v3.dot(vel, vel) + 0.5 * v3.dot(v3.add(omega, w), j_omega) - m * v3.dot(g1, r)
            total += m
            first = v3.add(first, v3.scale(r, m))
            lin = v3.add(lin, v3.scale(vel, m))
            ang = v3.add(ang, v3.add(v3.scale(v3.cross(r, vel), m), j_omega))
        if space:  # move the reference point from O to the system c.m.
            ang = v3.sub(ang, v3.cross(v3.scale(first, 1.0 / total), lin))
        energy[s] = e
        for i in range(3):
            h_body[s, i] = ang[i]
        h_in = v3.mul(rot1, ang)
        p_in = v3.mul(rot1, lin)
        for i in range(3):
            h_inertial[s, i] = h_in[i]
            p_inertial[s, i] = p_in[i]
    return energy, h_inertial, h_body, p_inertial
