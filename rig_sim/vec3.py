"""Allocation-free 3-vector and 3x3-matrix algebra on tuples, for the compiled right-hand side.

Vectors are 3-tuples, matrices are 3-tuples of rows. Numba keeps tuples in registers, so the
equations of motion run without heap allocation in their inner loops. ``load``, ``load_matrix``,
``store`` and ``quat_matrix`` move them in and out of flat arrays (the state and the parameters).

The functions are plain Python that Numba compiles into each kernel calling them
(``register_jitable``), so a kernel's Python source runs without compiling anything, with the same
numbers (math.sqrt, not ``** 0.5``: Numba computes a square root either way, CPython's pow may
differ in the last bit). Compiled as separate inlined kernels (``njit(inline="always")``) they
cost a fifth more compile time.
"""

from __future__ import annotations

import math

from numba.extending import register_jitable


@register_jitable
def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@register_jitable
def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@register_jitable
def scale(a, s):
    return (a[0] * s, a[1] * s, a[2] * s)


@register_jitable
def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@register_jitable
def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@register_jitable
def mul(m, v):
    """m v."""
    return (dot(m[0], v), dot(m[1], v), dot(m[2], v))


@register_jitable
def tmul(m, v):
    """m^T v."""
    return (
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    )


@register_jitable
def column(m, j):
    return (m[0][j], m[1][j], m[2][j])


@register_jitable
def matmul(a, b):
    """a b."""
    c0, c1, c2 = column(b, 0), column(b, 1), column(b, 2)
    return (
        (dot(a[0], c0), dot(a[0], c1), dot(a[0], c2)),
        (dot(a[1], c0), dot(a[1], c1), dot(a[1], c2)),
        (dot(a[2], c0), dot(a[2], c1), dot(a[2], c2)),
    )


@register_jitable
def load(a, i):
    """The vector a[i:i + 3]."""
    return (a[i], a[i + 1], a[i + 2])


@register_jitable
def load_matrix(a, i):
    """The 3x3 matrix stored row by row in a[i:i + 9]."""
    return (load(a, i), load(a, i + 3), load(a, i + 6))


@register_jitable
def store(a, i, v):
    """a[i:i + 3] = v."""
    a[i], a[i + 1], a[i + 2] = v[0], v[1], v[2]


@register_jitable
def quat_matrix(a, i):
    """Rotation matrix of the quaternion a[i:i + 4] (w, x, y, z), normalised first."""
    w, x, y, z = a[i], a[i + 1], a[i + 2], a[i + 3]
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return (
        (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)),
        (2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)),
        (2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)),
    )
