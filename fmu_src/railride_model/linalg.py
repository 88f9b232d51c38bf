"""The dense linear algebra the model needs beyond numpy: the matrix exponential and the
continuous Lyapunov equation of a small matrix.

Written in numpy so that the FMU carries no scipy (issue 19); the harness and the tests keep
scipy and check these against it (tests/test_linalg.py).
"""

from __future__ import annotations

import math

import numpy as np

#: theta_m for the Pade orders m = 3, 5, 7, 9 (Higham 2005, Section 2): the largest ``||A||``
#: for which r_m(A) = exp(A + dA) with ``||dA|| <= u ||A||`` (u = 2^-53). For m = 13 the
#: papers give 5.37; scipy.linalg.expm takes 4.25, and so does this module, so that both pick
#: the same scaling (a smaller theta_13 costs at most one more squaring)
_THETA = {3: 1.495585217958292e-2, 5: 2.539398330063230e-1, 7: 9.504178996162932e-1,
          9: 2.097847961257068e0, 13: 4.25}
#: coefficients b_0 .. b_m of the diagonal Pade approximants p_m(A) (Higham 2005, Section 2):
#: r_m(A) = p_m(-A)^-1 p_m(A)
_PADE = {
    3: (120.0, 60.0, 12.0, 1.0),
    5: (30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0),
    7: (17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0),
    9: (17643225600.0, 8821612800.0, 2075673600.0, 302702400.0, 30270240.0, 2162160.0,
        110880.0, 3960.0, 90.0, 1.0),
    13: (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
         129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
         40840800.0, 960960.0, 16380.0, 182.0, 1.0),
}
#: 1 / |c_(2m+1)|, the leading coefficient of the backward error series of r_m (Higham 2005,
#: Section 2; Al-Mohy & Higham 2009, Section 5)
_C_RECIPROCAL = {3: 100800.0, 5: 10059033600.0, 7: 4487938430976000.0,
                 9: 5914384781877411840000.0, 13: 113250775606021113483283660800000000.0}
_UNIT_ROUNDOFF = 2.0**-53


def _norm1(a: np.ndarray) -> float:
    """Largest absolute column sum, the matrix 1-norm, computed exactly."""
    return float(np.abs(a).sum(axis=0).max())


def _ell(abs_a: np.ndarray, norm_a: float, m: int) -> int:
    """Extra squarings that keep the Pade truncation error of order m at the unit roundoff.

    Al-Mohy & Higham (2009), Section 5 and Algorithm 6.1's ell(A, m): from the exact 1-norm of
    ``|A|^(2m+1)`` (one row vector through |A|, 2m+1 times: the 1-norm of a non-negative
    matrix is ``max(1^T B)``), where the overestimate of the backward error by
    ``||A||`` is large for a non-normal A.
    """
    if norm_a == 0.0:
        return 0
    row = np.ones(abs_a.shape[0])
    for _ in range(2 * m + 1):
        row = row @ abs_a
    alpha = row.max() / (norm_a * _C_RECIPROCAL[m])
    if alpha == 0.0:
        return 0
    return max(math.ceil(math.log2(alpha / _UNIT_ROUNDOFF) / (2 * m)), 0)


def _pade_uv(powers: dict[int, np.ndarray], m: int) -> tuple[np.ndarray, np.ndarray]:
    """Odd and even parts U, V of p_m(A), so that ``r_m(A) = (V - U)^-1 (V + U)``."""
    b = _PADE[m]
    a, ident = powers[1], powers[0]
    if m < 13:
        odd = sum(b[k + 1] * powers[k] for k in range(0, m, 2))
        even = sum(b[k] * powers[k] for k in range(0, m, 2))
        return a @ odd, even
    a2, a4, a6 = powers[2], powers[4], powers[6]
    odd = a6 @ (b[13] * a6 + b[11] * a4 + b[9] * a2) + b[7] * a6 + b[5] * a4 + b[3] * a2 \
        + b[1] * ident
    even = a6 @ (b[12] * a6 + b[10] * a4 + b[8] * a2) + b[6] * a6 + b[4] * a4 + b[2] * a2 \
        + b[0] * ident
    return a @ odd, even


def expm(a) -> np.ndarray:
    """Matrix exponential ``exp(A)`` of a real square matrix, by scaling and squaring.

    The algorithm of A. H. Al-Mohy and N. J. Higham, "A new scaling and squaring algorithm
    for the matrix exponential", SIAM J. Matrix Anal. Appl. 31(3), 970-989, 2009
    (Algorithm 6.1, with exact 1-norms, as for a small matrix), which refines N. J. Higham,
    "The scaling and squaring method for the matrix exponential revisited", SIAM J. Matrix
    Anal. Appl. 26(4), 1179-1193, 2005: the diagonal Pade approximant r_m of the lowest order
    m in (3, 5, 7, 9, 13) whose backward error bound, in terms of ``||A^k||^(1/k)``, is below
    the unit roundoff, at order 13 of ``A / 2^s`` squared s times. It is the algorithm of
    :func:`scipy.linalg.expm` (without its shortcut for triangular matrices, Code Fragment
    2.1, which the model's matrices never are).

    Accuracy: the approximant itself is ``exp(A + dA)`` with ``||dA||_1 <= 2^-53 ||A||_1``
    in exact arithmetic (the backward error bound that selects m and s);
    rounding then gives a relative error of order ``cond_exp(A) * 1e-16`` in
    ``||exp(A)||_1``, and the squarings at most ``s`` times that for a non-normal A. Measured
    against scipy.linalg.expm on the model's matrices at steps of 0.5 to 10 ms
    (tests/test_linalg.py): within 1.2e-15 of the largest entry, and the simulator's outputs
    within 6.6e-13 of their RMS in the FMU's cases (1.4e-12 for the flexible car with Maxwell
    dampers on FRA track), mostly scipy's own rounding (:func:`_solve_pade`).

    Parameters
    ----------
    a
        Real square matrix (n, n) [-]: a rate matrix times a time step, dimensionless.
    """
    a = np.array(a, dtype=float)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"expm needs a square matrix; got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError("expm needs a finite matrix")
    if np.count_nonzero(a - np.diag(np.diag(a))) == 0:
        return np.diag(np.exp(np.diag(a)))
    ident = np.eye(a.shape[0])
    abs_a, norm_a = np.abs(a), _norm1(a)
    powers = {0: ident, 1: a}
    powers[2] = a @ a
    powers[4] = powers[2] @ powers[2]
    powers[6] = powers[4] @ powers[2]
    d4, d6 = _norm1(powers[4]) ** 0.25, _norm1(powers[6]) ** (1 / 6)
    eta = max(d4, d6)
    for m in (3, 5):
        if eta < _THETA[m] and _ell(abs_a, norm_a, m) == 0:
            return _solve_pade(*_pade_uv(powers, m))
    powers[8] = powers[4] @ powers[4]
    d8 = _norm1(powers[8]) ** 0.125
    eta = max(d6, d8)
    for m in (7, 9):
        if eta < _THETA[m] and _ell(abs_a, norm_a, m) == 0:
            return _solve_pade(*_pade_uv(powers, m))
    d10 = _norm1(powers[4] @ powers[6]) ** 0.1
    eta = min(eta, max(d8, d10))
    s = max(math.ceil(math.log2(eta / _THETA[13])), 0) if eta > 0 else 0
    s += _ell(abs_a * 2.0**-s, norm_a * 2.0**-s, 13)
    scaled = {0: ident, **{k: powers[k] * 2.0 ** (-k * s) for k in (1, 2, 4, 6)}}
    x = _solve_pade(*_pade_uv(scaled, 13))
    for _ in range(s):
        x = x @ x
    return x


def _solve_pade(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``r_m = q^-1 p = I + 2 q^-1 U`` with ``p = V + U``, ``q = V - U`` (p - q = 2U).

    Two choices keep the accuracy of scipy.linalg.expm on the vehicle's Van Loan matrices,
    where Phi = I + O(h A) and the quasi-static response hangs on Phi - I: the identity is
    added exactly, so that ``2 q^-1 U`` (= Phi - I and the Gamma blocks) is accurate relative
    to itself, and q^-1 comes from the LU factors of q^T (partial pivoting over the columns
    of q), as scipy's LAPACK calls on its row-major array do. Measured once on the
    simulator's outputs against the discretisation by a 34-digit exponential (mpmath; the
    Maxwell car over the run of tests/test_linalg.py): 5.7e-14 of their RMS this way and
    6.1e-13 with scipy, against 3e-12 for ``p q^-1`` solved from the right and 4.6e-11 for
    ``I + 2 solve(q, U)`` (3e-9 from scipy for ``solve(q, p)``).
    """
    return np.eye(len(u)) + 2 * (np.linalg.inv((v - u).T).T @ u)


def solve_continuous_lyapunov(a, q) -> np.ndarray:
    """X of ``A X + X A^T = Q`` for a small real A (n, n), by its Kronecker form.

    Row by row, ``vec(A X) = (A kron I) vec(X)`` and ``vec(X A^T) = (I kron A) vec(X)``, so X
    is one solve of order n^2 (n = 2 here: 4 unknowns; A and -A must share no eigenvalue,
    true for a stable A). The arguments are those of
    :func:`scipy.linalg.solve_continuous_lyapunov` (Bartels-Stewart), with which it agrees to
    rounding for a well-conditioned A.

    Parameters
    ----------
    a
        (n, n) [1/m for the track's shaping filter].
    q
        (n, n), the right-hand side, in the units of ``a X``.
    """
    a, q = np.asarray(a, dtype=float), np.asarray(q, dtype=float)
    n = a.shape[0]
    ident = np.eye(n)
    return np.linalg.solve(np.kron(a, ident) + np.kron(ident, a), q.ravel()).reshape(n, n)
