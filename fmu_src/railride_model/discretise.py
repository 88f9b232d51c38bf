"""Exact discretisation of the vehicle for a fixed communication step.

Over one step of length h the state obeys ``x' = A x + B_d eta + B_v eta' + B_f F``.
With the axle input a cubic polynomial in time and the actuator force held, the
solution is exact:

    x(h) = Phi x(0) + sum_p Gamma_p (B_d c_p + B_v c_{p+1}) + Gamma_0 B_f F,
    Gamma_p = integral_0^h exp(A (h - s)) s^p / p! ds,

where ``c_p`` is the p-th time derivative of the input at the start of the step.
``Phi`` and the ``Gamma_p`` are blocks of one matrix exponential (Van Loan), so
they are computed once per step size and a step is two matrix-vector products.
Being exact for the held input, the scheme is stable for any step. It holds for any state
size: the flexible carbody's bending coordinate and the forces of Maxwell dampers are
states like the others.

Two holds are provided:

* ``"hermite"`` (the FMU's internal track): the cubic that matches displacement
  and velocity at both ends of the step. A harmonic input of angular frequency
  omega is interpolated with a relative error of at most ``(omega h)^4 / 384``
  (the cubic Hermite remainder ``h^4 max|eta''''| / 384``), e.g. 5.3e-5 at 30 Hz
  with a 500 Hz step.
* ``"zoh"`` (external track inputs, which a co-simulation importer supplies only
  at the start of a step): displacement and velocity held constant. For a
  harmonic input this is a delay of h/2, an amplitude factor ``sinc(omega h / 2)``
  and a second-order rest from the hold's spectral images; against the closed
  form the carbody response is off by at most ``0.1 (omega h)^2 + 110 h^2``
  (measured 1.1 % at 30 Hz and 2.4e-4 at 0.5 Hz with a 500 Hz step).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .linalg import expm
from .vehicle import N_AXLES, StateSpace

HOLDS = ("hermite", "zoh")
#: shortest step size [s]: log times are integer nanoseconds, and far below it the powers of h
#: of the Hermite hold underflow
MIN_STEP_S = 1e-9


@dataclass(frozen=True)
class DiscreteStep:
    """``x_{k+1} = Phi x_k + Psi w_k + Gamma_f F_k`` for one step size and hold.

    ``w_k`` is ``[eta_k, v_k, eta_{k+1}, v_{k+1}]`` (16 values: axle displacements [m]
    and velocities [m/s] at both ends of the step) for the Hermite hold, and
    ``[eta_k, v_k]`` (8 values) for the zero-order hold; ``F_k`` the two actuator
    forces [N].
    """

    step_size: float
    hold: str
    Phi: np.ndarray
    Psi: np.ndarray
    Gamma_f: np.ndarray


def discretise(ss: StateSpace, step_size: float, hold: str = "hermite") -> DiscreteStep:
    """Discretise ``ss`` exactly for step ``step_size`` [s] under ``hold`` (see module doc)."""
    # below a nanosecond the Hermite coefficients' powers of h underflow (1e-300 s: h^2 = 0)
    if not (np.isfinite(step_size) and step_size >= MIN_STEP_S):
        raise ValueError(f"step size must be at least {MIN_STEP_S:g} s and finite [s]; "
                         f"got {step_size!r}")
    if hold not in HOLDS:
        raise ValueError(f"hold must be one of {HOLDS}; got {hold!r}")
    n = ss.A.shape[0]
    order = 4  # Gamma_0 .. Gamma_3
    big = np.zeros((n * (order + 1), n * (order + 1)))
    big[:n, :n] = ss.A
    for p in range(order):
        big[n * p:n * (p + 1), n * (p + 1):n * (p + 2)] = np.eye(n)
    ex = expm(big * step_size)
    # expm scales every block by h: block (0, p+1) of expm(M h) is Gamma_p itself
    Phi = ex[:n, :n]
    gammas = [ex[:n, n * (p + 1):n * (p + 2)] for p in range(order)]
    B_d = ss.B[:, :N_AXLES]
    B_v = ss.B[:, N_AXLES:2 * N_AXLES]
    B_f = ss.B[:, 2 * N_AXLES:]
    h = step_size
    if hold == "hermite":
        # Taylor coefficients c_0..c_3 of the cubic Hermite interpolant of (eta0, v0, eta1, v1)
        T = np.array([[1, 0, 0, 0],
                      [0, 1, 0, 0],
                      [-6 / h**2, -4 / h, 6 / h**2, -2 / h],
                      [12 / h**3, 6 / h**2, -12 / h**3, 6 / h**2]])
    else:
        T = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    # forcing of power p: B_d c_p + B_v c_{p+1}; c_p = T[p] @ w per axle
    T_next = np.vstack([T[1:], np.zeros((1, T.shape[1]))])
    Psi_blocks = [sum(g @ (B_d * T[p, m] + B_v * T_next[p, m]) for p, g in enumerate(gammas))
                  for m in range(T.shape[1])]
    if hold == "zoh":
        # under the zero-order hold the velocity is its own held input, not eta's derivative
        Psi_blocks[1] = gammas[0] @ B_v
    Psi = np.hstack(Psi_blocks)
    return DiscreteStep(step_size, hold, Phi, Psi, gammas[0] @ B_f)
