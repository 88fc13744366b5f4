"""Small linear time-invariant helpers for the controllers: polynomials, companion forms,
exact discretisation.

Polynomials are coefficient vectors in descending powers of ``s`` (NumPy's ``np.poly``
convention), ``[1, c_{n-1}, ..., c_0]`` for the monic ``s^n + c_{n-1} s^{n-1} + ... + c_0``.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

#: Roots closer than this to the imaginary axis count as on it (relative to the root size).
_AXIS_TOLERANCE = 1e-9


def poly_from_roots(roots: Sequence[complex]) -> np.ndarray:
    """Monic real polynomial with the given roots (complex roots in conjugate pairs)."""
    coefficients = np.poly(np.asarray(roots, dtype=complex))
    if np.max(np.abs(coefficients.imag), initial=0.0) > 1e-9 * np.max(np.abs(coefficients)):
        raise ValueError(f"poly_from_roots: roots {list(roots)} are not closed under conjugation")
    return np.real(coefficients).astype(float)


def monic_polynomial(
    coefficients: Sequence[float],
    owner: str,
    key: str,
    *,
    degree: int | None = None,
    allow_origin: bool = False,
) -> np.ndarray:
    """Validate a Hurwitz polynomial and return it monic, as a float array.

    Args:
        coefficients: descending powers of ``s``, leading coefficient non-zero.
        owner, key: named in the error message (``"<owner>: <key> ..."``).
        degree: required degree, if any.
        allow_origin: accept one simple root at ``s = 0`` (integral action, e.g.
            ``Lambda(s) = s (s + 0.8)(s + 1)(s + 1.2)`` in Example 5.8.1); every other root
            must lie strictly in the open left half-plane.

    Raises:
        ValueError: wrong shape, non-finite, wrong degree or a root not allowed.
    """
    c = np.asarray(coefficients, dtype=float)
    if c.ndim != 1 or c.size < 2 or not np.all(np.isfinite(c)) or c[0] == 0.0:
        raise ValueError(
            f"{owner}: {key} must be polynomial coefficients in descending powers of s with a "
            f"non-zero leading coefficient, e.g. [1, 4, 6, 4, 1]; got {coefficients!r}"
        )
    c = c / c[0]
    n = c.size - 1
    if degree is not None and n != degree:
        raise ValueError(f"{owner}: {key} must have degree {degree}, got degree {n} ({list(c)})")
    roots = np.roots(c)
    scale = np.maximum(np.abs(roots), 1.0)
    on_origin = np.abs(roots) <= _AXIS_TOLERANCE * scale
    stable = roots.real < -_AXIS_TOLERANCE * scale
    n_origin = int(np.count_nonzero(on_origin))
    bad = ~(stable | on_origin)
    if np.any(bad) or n_origin > (1 if allow_origin else 0):
        allowed = "Hurwitz (roots in the open left half-plane" + (
            ", plus at most one simple root at s = 0)" if allow_origin else ")"
        )
        raise ValueError(f"{owner}: {key} must be {allowed}; roots of {list(c)} are {np.round(roots, 6).tolist()}")
    return c


def companion(polynomial: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Top-row companion form ``(A, B)`` with ``det(sI - A)`` the monic ``polynomial``.

    ``A = [[-c_{n-1} ... -c_0], [I_{n-1} 0]]``, ``B = e_1`` (dissertation eq. 5.5), so that
    ``(sI - A)^{-1} B = S(s) / polynomial(s)`` with ``S(s) = [s^{n-1} ... s 1]^T``.
    """
    c = np.asarray(polynomial, dtype=float)
    n = c.size - 1
    a = np.zeros((n, n))
    a[0, :] = -c[1:] / c[0]
    a[1:, :-1] = np.eye(n - 1)
    b = np.zeros(n)
    b[0] = 1.0
    return a, b


def discretize_hold(a: np.ndarray, b: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact discretisation of ``x' = A x + B v`` over a step ``h`` with ``v`` linear in time.

    Returns ``(Ad, G0, G1)`` such that ``x(t+h) = Ad x(t) + G0 v(t) + G1 v(t+h)`` exactly when
    ``v`` is linear on the step (first-order hold); ``G0 + G1`` is the zero-order-hold input
    matrix. ``b`` may be a vector (one input) or a matrix (one column per input).
    """
    import scipy.linalg  # here, not at import: loading a protocol never needs it
    a = np.atleast_2d(np.asarray(a, dtype=float))
    b_in = np.asarray(b, dtype=float)
    b2 = b_in.reshape(a.shape[0], -1)
    n, m = b2.shape
    # Van Loan: expm([[A, B, 0], [0, 0, I/h], [0, 0, 0]] h) holds the hold integrals.
    big = np.zeros((n + 2 * m, n + 2 * m))
    big[:n, :n] = a * h
    big[:n, n : n + m] = b2 * h
    big[n : n + m, n + m :] = np.eye(m)
    e = scipy.linalg.expm(big)
    ad = e[:n, :n]
    gamma_zoh = e[:n, n : n + m]
    gamma_ramp = e[:n, n + m :]
    g1 = gamma_ramp
    g0 = gamma_zoh - gamma_ramp
    if b_in.ndim == 1:
        return ad, g0[:, 0], g1[:, 0]
    return ad, g0, g1
