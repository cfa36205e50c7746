"""Linearization about the upright equilibrium: the paper's state equation (9)-(10)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rip_env.errors import InvalidParameterError
from rip_env.params import PlantParams, sigma

C_OUTPUT: NDArray[np.float64] = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
"""Output matrix C of (10): y = [θ1, θ2]."""


def linear_matrices(
    sig: ArrayLike, arm_length: float = 0.435, gravity: float = 9.81
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A (4, 4) and B (4, 1) of eq. (9) for x = [θ1 rad, θ̇1 rad/s, θ2 rad, θ̇2 rad/s], u = i [A].

    Parameters
    ----------
    sig
        σ = [σ1, σ2, σ3, σ4, σ5, σ6] in current units (σ6, Coulomb friction, does not enter).
    arm_length
        l1 [m].
    gravity
        g [m/s²].

    Raises
    ------
    InvalidParameterError
        If σ is not 6 finite numbers or det = σ1σ2 - σ3²l1²/4 of (10) is not positive.
    """
    s = np.asarray(sig, dtype=float)
    if s.shape != (6,) or not np.all(np.isfinite(s)):
        raise InvalidParameterError(f"expected σ as 6 finite numbers, found {sig!r}")
    s1, s2, s3, s4, s5, _ = s
    l1, g = float(arm_length), float(gravity)
    det = s1 * s2 - s3 * s3 * l1 * l1 / 4.0
    if not det > 0.0:
        raise InvalidParameterError(
            f"expected det = σ1σ2 - σ3²l1²/4 > 0 (a positive-definite inertia), found {det:.6g}"
        )
    a = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [0.0, -s2 * s4 / det, l1 * g * s3 * s3 / (2.0 * det), -l1 * s3 * s5 / (2.0 * det)],
            [0.0, 0.0, 0.0, 1.0],
            [0.0, -l1 * s3 * s4 / (2.0 * det), g * s1 * s3 / det, -s1 * s5 / det],
        ]
    )
    b = np.array([[0.0], [s2 / det], [0.0], [l1 * s3 / (2.0 * det)]])
    return a, b


def linearize(
    params: PlantParams, extension: float = 0.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A, B of (9) for the plant ``params`` at a fixed extension d [m]."""
    return linear_matrices(sigma(params, extension), params.arm_length, params.gravity)
