"""FMI parameter names of the vehicle and the one place that turns their values into a simulator.

Both the FMU adapter and the harness's pre-run check call :func:`simulator_from_values`, so
a value the harness accepts is exactly a value the FMU accepts, and every error names the
FMI parameter.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from .parameters import UNITS, ParameterError, VehicleParameters, check_bending_frequency
from .simulation import VehicleSimulator, make_track
from .vehicle import VehicleModel
from .track import FRA_DEFAULT_CLASS, SPECTRA, Spectrum, make_spectrum

#: FMI parameter name -> (VehicleParameters field, description)
VEHICLE_VARIABLES = {
    "carbody.mass": ("carbody_mass", "Carbody mass m_c"),
    "carbody.pitch_inertia": ("carbody_pitch_inertia", "Carbody pitch moment of inertia J_c"),
    "carbody.length": ("carbody_length", "Carbody length L (not in the paper; uniform body of J_c)"),
    "carbody.wheelbase": ("carbody_wheelbase", "Distance between the bogie pivots 2 a_c"),
    "bogie.mass": ("bogie_mass", "Suspended mass of one bogie m_b"),
    "bogie.pitch_inertia": ("bogie_pitch_inertia", "Bogie pitch moment of inertia J_b"),
    "bogie.wheelbase": ("bogie_wheelbase", "Bogie wheelbase 2 a_b"),
    "secondary.stiffness": ("secondary_stiffness", "Secondary suspension stiffness per bogie 2 k_zc"),
    "secondary.damping": ("secondary_damping", "Secondary suspension damping per bogie 2 c_zc"),
    "primary.stiffness": ("primary_stiffness", "Primary suspension stiffness per bogie 4 k_zb"),
    "primary.damping": ("primary_damping", "Primary suspension damping per bogie 4 c_zb"),
    "carbody.bending_frequency": ("carbody_bending_frequency", "First vertical bending frequency "
                                  "of the free carbody (uniform free-free beam); 0 = rigid carbody"),
    "carbody.bending_damping_ratio": ("carbody_bending_damping_ratio",
                                      "Modal damping ratio of the carbody's first bending mode"),
    "secondary.damper_series_stiffness": ("secondary_damper_series_stiffness", "Stiffness in "
                                          "series with the secondary damper of a bogie (Maxwell "
                                          "element); 0 = Kelvin-Voigt damper"),
}
#: the other Real parameters and their units
OTHER_REAL_UNITS = {"speed": "m/s", "track.A": "m.rad", "carbody.point_x": "m"}


def vehicle_from_values(values: Mapping[str, object]) -> VehicleParameters:
    """The vehicle record of FMI parameter values; errors name the FMI parameter.

    A parameter missing from ``values`` keeps its default: FMUs built before the flexible
    carbody and the Maxwell dampers run the paper's rigid, Kelvin-Voigt model.
    """
    fmi_name = {field: name for name, (field, _) in VEHICLE_VARIABLES.items()}
    try:
        params = VehicleParameters(**{field: values[name] for name, (field, _) in
                                      VEHICLE_VARIABLES.items() if name in values})
        VehicleModel(params)  # its rates (check_rates), with the FMI names of its parameters
    except ParameterError as exc:
        raise ParameterError(fmi_name.get(exc.name, exc.name), exc.value, exc.unit,
                             exc.constraint) from None
    # the FMU's range of the bending mode (the model alone takes any stiffness)
    check_bending_frequency("carbody.bending_frequency", params.carbody_bending_frequency)
    return params


def simulator_from_values(values: Mapping[str, object]) -> VehicleSimulator:
    """The simulator the FMU runs for these FMI parameter values (all of them, by FMI name)."""
    units = {**OTHER_REAL_UNITS, **{name: UNITS[field] for name, (field, _) in VEHICLE_VARIABLES.items()}}
    for name, unit in units.items():
        if name in values and not math.isfinite(values[name]):
            raise ParameterError(name, values[name], unit, "finite")
    params = vehicle_from_values(values)
    # FMUs built before track.spectrum and track.class existed run ORE B176
    track = None if values["track.external"] else make_track(
        values["track.A"], values["track.seed"], values["track.normalisation"], values["speed"],
        values.get("track.spectrum", 0), values.get("track.class", FRA_DEFAULT_CLASS))
    return VehicleSimulator(params, values["speed"], values["carbody.point_x"], track)


def spectrum_from_values(values: Mapping[str, object]) -> Spectrum:
    """The track spectrum the FMU's internal track realises for these FMI parameter values."""
    return make_spectrum(SPECTRA[values.get("track.spectrum", 0)], track_a=values["track.A"],
                         track_class=values.get("track.class", FRA_DEFAULT_CLASS))
