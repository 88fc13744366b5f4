"""Small dense linear algebra for the controllers' compiled kernels.

Plain loops: numba's BLAS/LAPACK wrappers cost a microsecond or more per call on the 2 x 2 to
8 x 8 systems of the GRG, the ASMC and the predictor, more than the arithmetic.
"""

from __future__ import annotations

import numpy as np

from muscles.jit import kernel


@kernel
def solve_in_place(a: np.ndarray, b: np.ndarray) -> bool:
    """Solve ``a x = b`` (``b`` with one column per right-hand side) by Gaussian elimination
    with partial pivoting, overwriting ``b`` with ``x`` (and ``a``); False if singular."""
    d = a.shape[0]
    r = b.shape[1]
    for col in range(d):
        piv = col
        best = abs(a[col, col])
        for row in range(col + 1, d):
            if abs(a[row, col]) > best:
                best = abs(a[row, col])
                piv = row
        if best == 0.0 or not best < np.inf:
            return False
        if piv != col:
            for c in range(d):
                tmp = a[col, c]
                a[col, c] = a[piv, c]
                a[piv, c] = tmp
            for c in range(r):
                tmp = b[col, c]
                b[col, c] = b[piv, c]
                b[piv, c] = tmp
        inv = 1.0 / a[col, col]
        for row in range(col + 1, d):
            f = a[row, col] * inv
            if f != 0.0:
                for c in range(col + 1, d):
                    a[row, c] -= f * a[col, c]
                for c in range(r):
                    b[row, c] -= f * b[col, c]
    for col in range(d - 1, -1, -1):
        inv = 1.0 / a[col, col]
        for c in range(r):
            s = b[col, c]
            for k in range(col + 1, d):
                s -= a[col, k] * b[k, c]
            b[col, c] = s * inv
    return True
