"""Shared fixtures: the nominal vehicle, a seeded generator, the FMU built once per session."""

import numpy as np
import pytest

from railride_model.parameters import VehicleParameters
from railride_model.vehicle import VehicleModel


@pytest.fixture
def params():
    return VehicleParameters()


@pytest.fixture
def model(params):
    return VehicleModel(params)


@pytest.fixture
def rng():
    return np.random.default_rng(20150803)


@pytest.fixture(scope="session")
def built_fmu(tmp_path_factory):
    """The RailVehicle FMU built from the current sources into a temporary folder.

    With the native bridge, which the tests need (no test process loads pythonfmu's binary,
    whose exit may abort; tests/test_fmu_fallback.py runs that one in child processes).
    """
    from railride.fmi.build import build_fmu

    return build_fmu(tmp_path_factory.mktemp("fmu") / "RailVehicle.fmu", native=True)


@pytest.fixture(scope="session")
def skyhook_fmu(tmp_path_factory):
    """The Skyhook controller FMU built from the current sources, with the native bridge and
    this machine's Python (the runtime probe drives the vehicle's slave only)."""
    from railride.fmi.build import build_fmu

    return build_fmu(tmp_path_factory.mktemp("skyhook") / "Skyhook.fmu", model="skyhook",
                     native=True, runtime="machine")
