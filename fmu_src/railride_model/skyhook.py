"""Skyhook control of the secondary suspension: the controller the Skyhook FMU runs, and its
transfer function for the frequency-domain reference.

Physics. An ideal skyhook damper (Karnopp, Crosby & Harwood 1974) connects the carbody to a
fixed point in the sky: above each bogie pivot it applies the force

    F = -C v,

with v the carbody's absolute vertical velocity above that pivot [m/s] (positive up) and C the
skyhook gain [N s/m]. The force acts in the secondary suspension, between carbody and bogie
(the vehicle FMU's ``actuator.force_front``/``_rear``: it lifts the carbody and pushes its bogie
down), so a real actuator can provide it; unlike the passive damper it damps the carbody's
absolute motion, not its motion relative to the bogie, which is why it lowers the carbody's
resonant response above the bogies without stiffening the transmission of the bogies' higher
frequencies. The controller acts per bogie, on its own pivot's velocity.

Actuator. The force follows the demand through a first-order lag of time constant tau [s],

    tau F' + F = D,    D = sat(-C v),    sat(x) = min(max(x, -F_max), F_max),

tau = 0 an ideal actuator (F = D), F_max = 0 no limit. The limit acts on the demand, before the
lag: the actuator is never commanded beyond its rating, and its force, which the lag makes a
convex combination of its last value and the limited demand (below), stays within the limit
too; so the saturation is the controller's, and the lag the actuator's own dynamics.

Discretisation. Over a communication step [t_k, t_k + h] the input v_k is held (what a
co-simulation master gives an FMU), so D is constant over the step and the lag is integrated
exactly:

    F_{k+1} = a F_k + (1 - a) D_k,    a = exp(-h / tau)    (a = 0 for tau = 0).

The actuator starts at rest, F_0 = 0 (its output at initialisation does not depend on the
input, so no master has to iterate on it).

Frequency domain. Under a master that hands each component's outputs after step k to the
others as their inputs for step k+1 (Jacobi, libcosim's fixed-step algorithm and railride
cosim), the vehicle holds over step k+1 the force F_{k+1}, which was computed from v_k: one
step's delay on top of the sample and hold. For signals well below the Nyquist frequency
1 / (2h) (aliasing neglected), the force per unit absolute velocity is then

    F(omega) / v(omega) = -C (1 - a) / (1 - a z^-1) z^-1 (1 - z^-1) / (i omega h),
    z = exp(i omega h),

the discrete lag, the coupling's delay z^-1, and the zero-order hold's
``(1 - exp(-i omega h)) / (i omega h)`` (a delay of h/2 and a sinc). With h -> 0 it tends to
the continuous ``-C / (1 + i omega tau)``. Against it, the ideal actuator lags by 1.5 h (the
coupling's step and the hold's half step); a lag much slower than the step by h (its
step-invariant form holds half a step itself). At h = 2 ms 1.5 h costs 5.4 degrees of phase at
5 Hz and 11 degrees at 10 Hz (the bogies' modes lie near 7 and 9.4 Hz), against the 90 degrees
of a damper's force over its displacement, which is why the reference includes it.
The saturation is not linear and has no transfer function: the reference is for F_max = 0.

References: D. Karnopp, M. J. Crosby, R. A. Harwood, "Vibration control using semi-active
force generators", J. Eng. Ind. 96(2) 619-626, 1974; R. M. Goodall, W. Kortüm, "Mechatronic
developments for railway vehicles of the future", Control Eng. Pract. 10(8) 887-898, 2002
(skyhook damping of the secondary suspension).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .parameters import ParameterError

#: skyhook and actuator parameters of the FMU: FMI name -> (field, unit, description)
SKYHOOK_PARAMETERS = {
    "skyhook.gain": ("gain", "N.s/m", "Skyhook gain C per bogie: demanded force -C v"),
    "actuator.time_constant": ("time_constant", "s", "Time constant of the actuator's "
                               "first-order lag; 0 = ideal actuator"),
    "actuator.force_limit": ("force_limit", "N", "Saturation of the demanded force, "
                             "|D| <= limit; 0 = no limit"),
}
#: the controller's inputs and outputs (FMI names), in bogie order front, rear
SKYHOOK_INPUTS = ("carbody.vel_front", "carbody.vel_rear")
SKYHOOK_OUTPUTS = ("actuator.force_front", "actuator.force_rear")


@dataclass(frozen=True)
class SkyhookParameters:
    """Skyhook gain [N s/m], actuator time constant [s] and force limit [N] (0: none)."""

    gain: float = 0.0
    time_constant: float = 0.0
    force_limit: float = 0.0

    def __post_init__(self):
        for field, unit in (("gain", "N.s/m"), ("time_constant", "s"), ("force_limit", "N")):
            value = getattr(self, field)
            fmi = next(n for n, (f, _, _) in SKYHOOK_PARAMETERS.items() if f == field)
            if not (isinstance(value, (int, float)) and not isinstance(value, bool)
                    and math.isfinite(value) and value >= 0):
                raise ParameterError(fmi, value, unit, "non-negative and finite")

    def lag_factor(self, step_size: float) -> float:
        """``a = exp(-h / tau)`` of the exact lag over a step h [s]; 0 for the ideal actuator."""
        return math.exp(-step_size / self.time_constant) if self.time_constant > 0 else 0.0

    def force_per_velocity(self, f_hz, step_size: float = 0.0) -> np.ndarray:
        """Actuator force per unit absolute velocity of the carbody above its pivot [N s/m].

        ``step_size`` h > 0: the discrete controller under a Jacobi master, its lag, the
        coupling's one-step delay and the zero-order hold (see the module docstring);
        h = 0: the continuous ``-C / (1 + i omega tau)``. Linear: the force limit is not
        represented. Complex, shape of ``f_hz``.
        """
        w = 2 * np.pi * np.asarray(f_hz, dtype=float)
        if step_size <= 0:
            return -self.gain / (1 + 1j * w * self.time_constant)
        a = self.lag_factor(step_size)
        z_inv = np.exp(-1j * w * step_size)
        with np.errstate(invalid="ignore", divide="ignore"):
            hold = np.where(w > 0, (1 - z_inv) / (1j * w * step_size), 1.0)
        return -self.gain * (1 - a) / (1 - a * z_inv) * z_inv * hold


class SkyhookController:
    """The two actuators of the skyhook controller, stepped exactly with the input held.

    Parameters
    ----------
    params
        Gain, actuator time constant and force limit.
    """

    def __init__(self, params: SkyhookParameters):
        self.params = params
        self.force = np.zeros(2)

    def initialise(self) -> None:
        """The actuators at rest: F = 0 [N]."""
        self.force = np.zeros(2)

    def demand(self, velocity) -> np.ndarray:
        """``sat(-C v)`` for the velocities above the front and rear pivots [m/s] -> [N]."""
        d = -self.params.gain * np.asarray(velocity, dtype=float)
        limit = self.params.force_limit
        return np.clip(d, -limit, limit) if limit > 0 else d

    def step(self, velocity, step_size: float) -> np.ndarray:
        """Advance by ``step_size`` [s] with ``velocity`` [m/s] held; the forces at its end [N]."""
        a = self.params.lag_factor(step_size)
        self.force = a * self.force + (1 - a) * self.demand(velocity)
        return self.force
