"""Compiled kernel of :mod:`genfuzzy.plant`: one sample of the arm by RK4 on scalars.

:class:`genfuzzy.plant.SingleLinkArm` steps one state at a time, where NumPy's per-call overhead
on (3,) arrays would dominate; this kernel repeats the operations of the vectorized
``plant._rk4`` in the same order (tested against :func:`genfuzzy.plant.step`).
"""

from __future__ import annotations

import math

from . import njit

__all__ = ["rk4_scalar"]


@njit
def _rates(theta, omega, current, voltage, p):
    """The arm's right-hand side (the operations of ``plant._rates``, in its order); ``p`` holds
    the coefficients (kt, friction, mgd, jt, ra, ke, la)."""
    kt, friction, mgd, jt, ra, ke, la = p
    return (
        omega,
        (kt * current - friction * omega - mgd * math.sin(theta)) / jt,
        (voltage - ra * current - ke * omega) / la,
    )


@njit
def rk4_scalar(theta, omega, current, voltage, h, substeps, kt, friction, mgd, jt, ra, ke, la):
    """``substeps`` classical RK4 steps of size ``h`` (s) at constant ``voltage`` (V).

    State: angle theta (rad), angular velocity omega (rad/s), armature current (A); the remaining
    arguments are ``plant._Coefficients`` in order. Returns the new (theta, omega, current).
    """
    p = (kt, friction, mgd, jt, ra, ke, la)
    half = 0.5 * h
    sixth = h / 6.0
    for _ in range(substeps):
        a1, b1, c1 = _rates(theta, omega, current, voltage, p)
        a2, b2, c2 = _rates(theta + half * a1, omega + half * b1, current + half * c1, voltage, p)
        a3, b3, c3 = _rates(theta + half * a2, omega + half * b2, current + half * c2, voltage, p)
        a4, b4, c4 = _rates(theta + h * a3, omega + h * b3, current + h * c3, voltage, p)
        theta = theta + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        omega = omega + sixth * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        current = current + sixth * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
    return theta, omega, current
