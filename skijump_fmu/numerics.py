"""Small numerical tools of the core: a root bracket solver, RK4, cubic Hermite dense output.

Pure Python on floats (and numpy arrays where noted), so the core needs no scipy at run time.
"""

from __future__ import annotations

import math


class RootError(ValueError):
    """The bracket does not hold a sign change, or the solver did not converge."""


def brentq(f, xa: float, xb: float, xtol: float = 2e-12, rtol: float = 8.881784197001252e-16,
           maxiter: int = 100) -> float:
    """Root of ``f`` in ``[xa, xb]`` by Brent's method.

    A line-by-line port of SciPy's ``brentq`` (``scipy/optimize/Zeros/brentq.c``), so that it
    returns the same float, bit for bit, as ``scipy.optimize.brentq`` with the same arguments
    (checked by the tests when SciPy is installed).

    Raises:
        RootError: ``f(xa)`` and ``f(xb)`` have the same sign, or no convergence in ``maxiter``.
    """
    xpre, xcur = float(xa), float(xb)
    xblk = fblk = spre = scur = 0.0
    fpre, fcur = f(xpre), f(xcur)
    if fpre == 0.0:
        return xpre
    if fcur == 0.0:
        return xcur
    if math.copysign(1.0, fpre) == math.copysign(1.0, fcur):
        raise RootError(f"f({xa!r}) = {fpre!r} and f({xb!r}) = {fcur!r} have the same sign")
    for _ in range(maxiter):
        if fpre != 0.0 and fcur != 0.0 and math.copysign(1.0, fpre) != math.copysign(1.0, fcur):
            xblk, fblk = xpre, fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur
        delta = (xtol + rtol * abs(xcur)) / 2
        sbis = (xblk - xcur) / 2
        if fcur == 0.0 or abs(sbis) < delta:
            return xcur
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:  # interpolate
                stry = -fcur * (xcur - xpre) / (fcur - fpre)
            else:  # extrapolate (inverse quadratic)
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2 * abs(stry) < min(abs(spre), 3 * abs(sbis) - delta):  # a good short step
                spre, scur = scur, stry
            else:  # bisect
                spre = scur = sbis
        else:  # bisect
            spre = scur = sbis
        xpre, fpre = xcur, fcur
        xcur += scur if abs(scur) > delta else (delta if sbis > 0 else -delta)
        fcur = f(xcur)
    raise RootError(f"no convergence in {maxiter} iterations")


def hermite(t, ta, ya, fa, tb, yb, fb):
    """Cubic Hermite dense output of an RK4 interval at time ``t`` (tuples or numpy arrays).

    ``t`` may be a numpy array when ``ya`` etc. are floats (vectorised over times).
    """
    dt = tb - ta
    x = (t - ta) / dt
    x2 = x * x
    x3 = x2 * x
    h00, h10, h01, h11 = 2 * x3 - 3 * x2 + 1, (x3 - 2 * x2 + x) * dt, 3 * x2 - 2 * x3, (x3 - x2) * dt
    if isinstance(ya, tuple):
        if len(ya) == 3:  # the rigid dummy's state, at every communication point of the FMU: unrolled
            (a0, a1, a2), (b0, b1, b2), (c0, c1, c2), (e0, e1, e2) = ya, fa, yb, fb
            return (h00 * a0 + h10 * b0 + h01 * c0 + h11 * e0, h00 * a1 + h10 * b1 + h01 * c1 + h11 * e1,
                    h00 * a2 + h10 * b2 + h01 * c2 + h11 * e2)
        return tuple([h00 * a + h10 * b + h01 * c + h11 * e for a, b, c, e in zip(ya, fa, yb, fb)])
    return h00 * ya + h10 * fa + h01 * yb + h11 * fb


def rk4_tuple(f, y: tuple, h: float, k1: tuple) -> tuple:
    """One classical RK4 step of ``dy/dt = f(y)`` for a tuple state, given ``k1 = f(y)``."""
    k2 = f(tuple(a + 0.5 * h * b for a, b in zip(y, k1)))
    k3 = f(tuple(a + 0.5 * h * b for a, b in zip(y, k2)))
    k4 = f(tuple(a + h * b for a, b in zip(y, k3)))
    return tuple(a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4))


def rk4_slide(accel, y: tuple, h: float, k1: tuple) -> tuple:
    """:func:`rk4_tuple` for ``y = (s, v, w)`` with ``dy/dt = (v, *accel(s, v))``: the same arithmetic, unrolled.

    ``accel(s, v)`` returns ``(dv/dt, dw/dt)``; ``w`` (an integral, such as dissipated energy) feeds back into
    nothing, so its intermediate stages are not formed. Bitwise equal to ``rk4_tuple`` on the same ``f``.
    """
    s, v, w = y
    half = 0.5 * h
    s2, v2 = s + half * k1[0], v + half * k1[1]
    a2, p2 = accel(s2, v2)
    s3, v3 = s + half * v2, v + half * a2
    a3, p3 = accel(s3, v3)
    s4, v4 = s + h * v3, v + h * a3
    a4, p4 = accel(s4, v4)
    sixth = h / 6.0
    return (s + sixth * (k1[0] + 2.0 * v2 + 2.0 * v3 + v4), v + sixth * (k1[1] + 2.0 * a2 + 2.0 * a3 + a4),
            w + sixth * (k1[2] + 2.0 * p2 + 2.0 * p3 + p4))


def rk4_array(f, y, h: float, k1):
    """One classical RK4 step of ``dy/dt = f(y)`` for a numpy state, given ``k1 = f(y)``."""
    k2 = f(y + 0.5 * h * k1)
    k3 = f(y + 0.5 * h * k2)
    k4 = f(y + h * k3)
    return y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def first_crossing(g, h: float, g0: float, g1: float, tol: float = 1e-14) -> float:
    """The smallest ``tau`` in ``(0, h]`` with ``g(tau) = 0``, given ``g(0) = g0 > 0 >= g(h) = g1``.

    Illinois (modified regula falsi) on the bracket: robust for a smooth ``g`` and converging
    superlinearly; the returned ``tau`` has ``g(tau) <= 0`` within ``tol`` (s) of the root, so a
    terminal event is never placed after the state it describes.
    """
    a, b, ga, gb = 0.0, h, g0, g1
    side = 0
    for _ in range(100):
        if b - a <= tol:
            break
        c = b - gb * (b - a) / (gb - ga)
        if not a < c < b:
            c = 0.5 * (a + b)
        gc = g(c)
        if gc > 0.0:
            a, ga = c, gc
            if side == 1:
                gb *= 0.5
            side = 1
        else:
            b, gb = c, gc
            if side == -1:
                ga *= 0.5
            side = -1
    return b
