"""The implicit (backward-Euler) step of a fiber-length state, shared by the muscle models.

The fiber ODE of an elastic-tendon Hill muscle is stiff (time constants down to ~0.1 ms), so
every model advances it with backward Euler; this is the one safeguarded solver they share.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from muscles.jit import kernel
from .properties import P_OPTIMAL_FIBER_LENGTH


def make_backward_euler_fiber_step(velocity: Callable) -> Callable:
    """A model's backward-Euler fiber step built from its scalar fiber-velocity kernel.

    Returns ``step(p, a, lf, lmin, lmt, vmt, h)``: the root of
    ``g(x) = x - lf - h velocity(p, a, x, lmt, vmt)`` with x >= ``lmin``. (A factory rather than
    a function taking ``velocity`` as an argument: numba caches closures over a kernel, not
    functions that receive one.)
    """

    @kernel
    def step(p: np.ndarray, a: float, lf: float, lmin: float, lmt: float, vmt: float, h: float) -> float:
        """The root of ``g(x) = x - lf - h velocity(p, a, x, lmt, vmt)``, x >= ``lmin``.

        The first iterate is the linearly implicit Euler step (one Newton step from ``lf``), usually
        within 1e-11 l0 of the root after one more secant step. Secant steps are safeguarded by the
        bracket that the sign of ``g`` builds up (``g`` increases with x wherever the fiber-tendon unit
        is stable), with bisection when a step leaves it.
        """
        lopt = p[P_OPTIMAL_FIBER_LENGTH]
        tol = 1e-11 * lopt
        v0 = velocity(p, a, lf, lmt, vmt)
        if v0 == 0.0:
            return lf
        dx = 1e-7 * lopt if v0 > 0.0 else -1e-7 * lopt
        slope = (velocity(p, a, lf + dx, lmt, vmt) - v0) / dx  # dv/dlf, < 0 when stable
        gprime = 1.0 - h * slope
        lo = -1e300
        hi = 1e300
        x_prev = lf
        g_prev = -h * v0
        if g_prev < 0.0:
            lo = lf
        else:
            hi = lf
        x = lf + h * v0 / gprime if gprime > 1e-3 else lf + h * v0
        for _ in range(60):
            if x <= lmin:
                x = lmin
            gx = x - lf - h * velocity(p, a, x, lmt, vmt)
            if abs(gx) <= tol:
                return x
            if x == lmin and gx > 0.0:
                return lmin  # the root lies at the floor: the fiber is held there
            if gx < 0.0:
                lo = max(lo, x)
            else:
                hi = min(hi, x)
            denom = gx - g_prev
            x_new = x - gx * (x - x_prev) / denom if denom != 0.0 else x
            if x_new == x or not (lo < x_new < hi):
                if lo > -1e299 and hi < 1e299:
                    x_new = 0.5 * (lo + hi)
                else:
                    # no bracket yet: step on in the descent direction, doubling
                    x_new = x + 2.0 * (x - x_prev) if (x - x_prev) != 0.0 else x + h * v0
            x_prev, g_prev = x, gx
            if hi - lo <= tol:
                return 0.5 * (lo + hi)
            x = x_new
        return x

    return step
