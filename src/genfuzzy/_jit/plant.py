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
def rk4_scalar(theta, omega, current, voltage, h, substeps, kt, friction, mgd, jt, ra, ke, la):
    """``substeps`` classical RK4 steps of size ``h`` (s) at constant ``voltage`` (V).

    State: angle theta (rad), angular velocity omega (rad/s), armature current (A); the remaining
    arguments are ``plant._Coefficients`` in order. Returns the new (theta, omega, current).
    """
    half = 0.5 * h
    sixth = h / 6.0
    for _ in range(substeps):
        a1 = omega
        b1 = (kt * current - friction * omega - mgd * math.sin(theta)) / jt
        c1 = (voltage - ra * current - ke * omega) / la
        t2, w2, i2 = theta + half * a1, omega + half * b1, current + half * c1
        a2 = w2
        b2 = (kt * i2 - friction * w2 - mgd * math.sin(t2)) / jt
        c2 = (voltage - ra * i2 - ke * w2) / la
        t3, w3, i3 = theta + half * a2, omega + half * b2, current + half * c2
        a3 = w3
        b3 = (kt * i3 - friction * w3 - mgd * math.sin(t3)) / jt
        c3 = (voltage - ra * i3 - ke * w3) / la
        t4, w4, i4 = theta + h * a3, omega + h * b3, current + h * c3
        a4 = w4
        b4 = (kt * i4 - friction * w4 - mgd * math.sin(t4)) / jt
        c4 = (voltage - ra * i4 - ke * w4) / la
        theta = theta + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        omega = omega + sixth * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        current = current + sixth * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
    return theta, omega, current
