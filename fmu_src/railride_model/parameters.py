"""Vehicle parameters: the paper's Table 4 as a validated, documented record.

Table 4 of Dumitriu & Gheţi (2015) gives suspension constants as totals: the
secondary suspension per bogie (``2 k_zc``, ``2 c_zc``) and the primary suspension
per bogie, i.e. for its two axles (``4 k_zb``, ``4 c_zb``). The record keeps those
totals, so that its fields read like the table, and derives the per-element
constants ``k_zc``, ``c_zc``, ``k_zb``, ``c_zb`` of eqs. (6)-(11).

The carbody length is not in the paper. For a uniform carbody ``J_c = m_c L^2 / 12``,
so Table 4's ``J_c`` and ``m_c`` give ``L = sqrt(12 J_c / m_c) = 26.33 m``.

Beyond the paper, and off by default so that the defaults are the paper's model: the
carbody's first vertical bending frequency (0: rigid carbody) with its modal damping
ratio, and the series stiffness of the secondary dampers (0: Kelvin-Voigt dampers); see
:mod:`railride_model.vehicle` for the model they switch on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace


class ParameterError(ValueError):
    """A vehicle, track or run parameter outside its valid range.

    The message names the parameter, its value, its unit and the constraint.
    """

    def __init__(self, name: str, value, unit: str, constraint: str):
        self.name, self.value, self.unit, self.constraint = name, value, unit, constraint
        unit_text = f" [{unit}]" if unit else ""
        super().__init__(f"{name} must be {constraint}{unit_text}; got {value!r}")


def as_typed(value: float) -> float:
    """``value`` as a user types it: 12 significant digits, which drop the rounding that
    ``START + k*STEP`` and ``t0 + k*h`` carry (0.15000000000000002 -> 0.15,
    0.052000000000000005 -> 0.052); for values the user gave, and times and values in
    messages (``f"{as_typed(t)!r} s"``)."""
    return float(f"{value:.12g}")


def _check_positive(name: str, value: float, unit: str) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ParameterError(name, value, unit, "positive and finite")


def _check_non_negative(name: str, value: float, unit: str, meaning_of_zero: str) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise ParameterError(name, value, unit, f"non-negative and finite ({meaning_of_zero})")


@dataclass(frozen=True)
class VehicleParameters:
    """Four-axle passenger car in the vertical plane (paper Table 4 defaults).

    Parameters
    ----------
    carbody_mass
        Carbody mass m_c [kg].
    carbody_pitch_inertia
        Carbody moment of inertia about the transverse axis J_c [kg m^2].
    carbody_length
        Carbody length L, not in the paper; default from J_c = m_c L^2 / 12 [m].
    carbody_wheelbase
        Distance between the bogie pivots, 2 a_c [m].
    bogie_mass
        Suspended mass of one bogie m_b [kg].
    bogie_pitch_inertia
        Bogie moment of inertia about the transverse axis J_b [kg m^2].
    bogie_wheelbase
        Distance between the two axles of a bogie, 2 a_b [m].
    secondary_stiffness
        Secondary suspension stiffness per bogie, 2 k_zc [N/m].
    secondary_damping
        Secondary suspension damping per bogie, 2 c_zc [N s/m].
    primary_stiffness
        Primary suspension stiffness per bogie (two axles), 4 k_zb [N/m].
    primary_damping
        Primary suspension damping per bogie (two axles), 4 c_zb [N s/m].
    carbody_bending_frequency
        First vertical bending frequency f_v of the free carbody, a uniform free-free beam;
        0 for the paper's rigid carbody [Hz].
    carbody_bending_damping_ratio
        Modal damping ratio of the bending mode, used when f_v > 0 [-].
    secondary_damper_series_stiffness
        Stiffness in series with the secondary damper of a bogie (its rubber mounts), k_s;
        0 for the paper's Kelvin-Voigt damper (infinitely stiff mounts) [N/m].
    """

    carbody_mass: float = 34000.0
    carbody_pitch_inertia: float = 1963840.0
    carbody_length: float = 26.33
    carbody_wheelbase: float = 19.0
    bogie_mass: float = 3200.0
    bogie_pitch_inertia: float = 2048.0
    bogie_wheelbase: float = 2.56
    secondary_stiffness: float = 1.2e6
    secondary_damping: float = 34.44e3
    primary_stiffness: float = 4.4e6
    primary_damping: float = 52.21e3
    carbody_bending_frequency: float = 0.0
    carbody_bending_damping_ratio: float = 0.02
    secondary_damper_series_stiffness: float = 0.0

    def __post_init__(self):
        for f in fields(self):
            if f.name in _NON_NEGATIVE:
                _check_non_negative(f.name, getattr(self, f.name), UNITS[f.name],
                                    _NON_NEGATIVE[f.name])
            else:
                _check_positive(f.name, getattr(self, f.name), UNITS[f.name])
            _check_magnitude(f.name, getattr(self, f.name))
        if self.bogie_wheelbase >= self.carbody_wheelbase:
            raise ParameterError(
                "bogie_wheelbase", self.bogie_wheelbase, "m",
                f"smaller than carbody_wheelbase = {self.carbody_wheelbase!r} m (a_b < a_c)")
        if self.carbody_wheelbase >= self.carbody_length:
            raise ParameterError(
                "carbody_wheelbase", self.carbody_wheelbase, "m",
                f"smaller than carbody_length = {self.carbody_length!r} m "
                "(the bogie pivots lie under the carbody)")

    # Per-element constants of eqs. (6)-(11).
    @property
    def a_c(self) -> float:
        """Half the distance between the bogie pivots [m]."""
        return self.carbody_wheelbase / 2

    @property
    def a_b(self) -> float:
        """Half the bogie wheelbase [m]."""
        return self.bogie_wheelbase / 2

    @property
    def k_zc(self) -> float:
        """Secondary stiffness of one of the two springs of a bogie, k_zc [N/m]."""
        return self.secondary_stiffness / 2

    @property
    def c_zc(self) -> float:
        """Secondary damping of one of the two dampers of a bogie, c_zc [N s/m]."""
        return self.secondary_damping / 2

    @property
    def k_zb(self) -> float:
        """Primary stiffness per wheel, k_zb (an axle carries 2 k_zb) [N/m]."""
        return self.primary_stiffness / 4

    @property
    def c_zb(self) -> float:
        """Primary damping per wheel, c_zb (an axle carries 2 c_zb) [N s/m]."""
        return self.primary_damping / 4

    @property
    def zeta_secondary(self) -> float:
        """Secondary damping ratio of eq. (48), 4 c_zc / (2 sqrt(4 k_zc m_c)) [-]."""
        return damping_ratio(2 * self.secondary_damping, 2 * self.secondary_stiffness,
                             self.carbody_mass)

    @property
    def zeta_primary(self) -> float:
        """Primary damping ratio of eq. (48), 4 c_zb / (2 sqrt(4 k_zb m_b)) [-]."""
        return damping_ratio(self.primary_damping, self.primary_stiffness, self.bogie_mass)

    def with_damping_ratios(self, zeta_secondary: float | None = None,
                            zeta_primary: float | None = None) -> "VehicleParameters":
        """A copy whose damping constants give these eq. (48) damping ratios [-]."""
        changes = {}
        if zeta_secondary is not None:
            _check_positive("zeta_secondary", zeta_secondary, "")
            # eq. (48): 4 c_zc = 2 zeta sqrt(4 k_zc m_c), and 2 c_zc is half of 4 c_zc
            changes["secondary_damping"] = zeta_secondary * math.sqrt(
                2 * self.secondary_stiffness * self.carbody_mass)
        if zeta_primary is not None:
            _check_positive("zeta_primary", zeta_primary, "")
            changes["primary_damping"] = 2 * zeta_primary * math.sqrt(
                self.primary_stiffness * self.bogie_mass)
        return replace(self, **changes)

    def check_point(self, name: str, x: float) -> float:
        """Validate a carbody abscissa x measured from the front end, 0 <= x <= L [m]."""
        if not (isinstance(x, (int, float)) and math.isfinite(x) and 0 <= x <= self.carbody_length):
            raise ParameterError(name, x, "m", f"within the carbody, 0 <= x <= {self.carbody_length!r}")
        return float(x)


def damping_ratio(damping: float, stiffness: float, mass: float) -> float:
    """Damping ratio c / (2 sqrt(k m)) of a mass on a Kelvin-Voigt element [-].

    Eq. (48) applies it with the total constants acting on one body:
    ``zeta_zc = 4 c_zc / (2 sqrt(4 k_zc m_c))`` and ``zeta_zb = 4 c_zb / (2 sqrt(4 k_zb m_b))``.
    """
    return damping / (2 * math.sqrt(stiffness * mass))


#: unit of each field of :class:`VehicleParameters`
UNITS = {
    "carbody_mass": "kg",
    "carbody_pitch_inertia": "kg.m2",
    "carbody_length": "m",
    "carbody_wheelbase": "m",
    "bogie_mass": "kg",
    "bogie_pitch_inertia": "kg.m2",
    "bogie_wheelbase": "m",
    "secondary_stiffness": "N/m",
    "secondary_damping": "N.s/m",
    "primary_stiffness": "N/m",
    "primary_damping": "N.s/m",
    "carbody_bending_frequency": "Hz",
    "carbody_bending_damping_ratio": "1",
    "secondary_damper_series_stiffness": "N/m",
}

#: largest first vertical bending frequency of the carbody that the FMU and the commands accept
#: [Hz]: the range the flexible carbody is meant for, a carbody's first bending mode. Above it
#: the mode is beyond the Wz band's reach (0.5-30 Hz): its resonance lies outside what Wz
#: weighs, and in the band its quasi-static effect falls as (f/f_v)^2 (the centre's PSD by about
#: 1.75 (f/f_v)^2, 7 % at 10 Hz for 50 Hz); and the exact discretisation's error grows as f_v^4:
#: the Hermite hold interpolates the input at f_v within (2 pi f_v h)^4 / 384, at the default
#: 500 Hz step 5.3e-5 at 30 Hz, 4.1e-4 at 50 Hz, 6.5e-3 at 100 Hz, 0.10 at 200 Hz (a step is 0.4 of
#: the mode's period there).  A stiffer carbody is the rigid one (0).  The model itself
#: (:class:`VehicleParameters`, the frequency-domain reference) takes any f_v >= 0: the tests
#: use f_v = 200 Hz to show the flexible carbody tends to the rigid one.
MAX_BENDING_FREQUENCY_HZ = 50.0


def check_bending_frequency(name: str, value) -> float:
    """``value`` [Hz] as a float if it is from 0 (rigid carbody) to
    :data:`MAX_BENDING_FREQUENCY_HZ`; ParameterError naming ``name`` if not."""
    if not (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value) and 0 <= value <= MAX_BENDING_FREQUENCY_HZ):
        raise ParameterError(name, value, "Hz", f"from 0 (rigid carbody) to "
                             f"{MAX_BENDING_FREQUENCY_HZ:g} Hz, a carbody's first bending mode")
    return float(value)


#: how far from its reference value (:data:`REFERENCE`) a field may lie, either way [-]. Within
#: it every product the model forms (k a_c^2 / J_c, m_v (2 pi f_v)^2, the Maxwell rate k_s / c,
#: the matrices' sums) lies between 1e-60 and 1e60 in magnitude, whatever the combination, so
#: nothing overflows or underflows (doubles reach 1e308); the physically meaningful
#: combinations are narrower still and are checked on the vehicle's rates
#: (:func:`railride_model.vehicle.check_rates`).
MAGNITUDE_FACTOR = 1e9

#: the value a field is measured against: its Table 4 default, or for the fields whose default
#: 0 switches their model off, a typical value of theirs (a 10 Hz bending mode, 5 MN/m mounts)
REFERENCE = {f.name: f.default for f in fields(VehicleParameters)} | {
    "carbody_bending_frequency": 10.0, "secondary_damper_series_stiffness": 5e6}


def _check_magnitude(name: str, value: float) -> None:
    reference, unit = REFERENCE[name], "" if UNITS[name] == "1" else f" {UNITS[name]}"
    low = 0.0 if name in _NON_NEGATIVE else reference / MAGNITUDE_FACTOR
    high = reference * MAGNITUDE_FACTOR
    if not low <= value <= high:
        raise ParameterError(name, value, UNITS[name],
                             f"from {low:.3g} to {high:.3g}{unit}, within a factor "
                             f"{MAGNITUDE_FACTOR:.0e} of {reference:g}{unit} (beyond it the "
                             f"model's products leave the floating-point range)")


#: fields that may be zero, and what zero means
_NON_NEGATIVE = {
    "carbody_bending_frequency": "0 = rigid carbody",
    "carbody_bending_damping_ratio": "0 = undamped bending",
    "secondary_damper_series_stiffness": "0 = Kelvin-Voigt damper",
}
