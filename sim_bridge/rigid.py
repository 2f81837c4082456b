"""Small 3×3 helpers of the rigid-body step (row-major tuples and lists of floats, no numpy: they
run inside the physics step)."""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["inv_sym3", "orthonormalise"]


def orthonormalise(R: Sequence[float]) -> list[float]:
    """Gram-Schmidt on the columns of a row-major 3×3 rotation (removes integration drift)."""
    x = [R[0], R[3], R[6]]
    n = math.sqrt(x[0] ** 2 + x[1] ** 2 + x[2] ** 2)
    x = [v / n for v in x]
    y = [R[1], R[4], R[7]]
    d = x[0] * y[0] + x[1] * y[1] + x[2] * y[2]
    y = [y[k] - d * x[k] for k in range(3)]
    n = math.sqrt(y[0] ** 2 + y[1] ** 2 + y[2] ** 2)
    y = [v / n for v in y]
    z = [x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0]]
    return [x[0], y[0], z[0], x[1], y[1], z[1], x[2], y[2], z[2]]


def inv_sym3(a: float, b: float, c: float, d: float, e: float, f: float) -> tuple[float, ...]:
    """Inverse of the symmetric 3×3 [[a, b, c], [b, d, e], [c, e, f]] (row-major 9-tuple)."""
    A = d * f - e * e
    B = c * e - b * f
    C = b * e - c * d
    det = a * A + b * B + c * C
    if det <= 0:
        raise ValueError(f"inertia matrix is not positive definite (det {det!r})")
    D = a * f - c * c
    E = b * c - a * e
    F = a * d - b * b
    k = 1.0 / det
    return (A * k, B * k, C * k, B * k, D * k, E * k, C * k, E * k, F * k)
