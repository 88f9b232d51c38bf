"""How the FMU is built: the native bridge, a reproducible package, declared bounds, and the
fallback to pythonfmu's binary where there is no C compiler."""

import subprocess
import sys
import textwrap
import zipfile

from pathlib import Path

import numpy as np
import pythonfmu
import pytest
from fmpy import read_model_description

import railride.fmi.bridge as bridge
from railride.fmi.build import build_fmu, source_hash
from railride.fmi.runner import FmuRunner
from railride.log.writer import output_names
from test_simulation import assert_ahead_equals_single


def test_the_same_sources_build_the_same_bytes(built_fmu, tmp_path):
    again = build_fmu(tmp_path / "again.fmu", native=True)
    assert again.read_bytes() == built_fmu.read_bytes()
    with zipfile.ZipFile(again) as z:
        names = z.namelist()
        config = z.read("resources/bridge.txt").decode()
        assert {i.date_time for i in z.infolist()} == {(1980, 1, 1, 0, 0, 0)}
    assert names == sorted(names)
    assert {"binaries/linux64/RailVehicle.so", "binaries/linux64/RailVehicle_runtime",
            f"resources/railride_bridge_{bridge.bridge_hash()}/server.py"} <= set(names)
    md = read_model_description(str(again))
    assert f"guid {md.guid}\n" in config
    assert md.generationDateAndTime is None


def test_guid_changes_with_the_sources():
    text = '<fmiModelDescription fmiVersion="2.0"/>'
    assert bridge.derive_guid(source_hash(), text) == bridge.derive_guid(source_hash(), text)
    assert bridge.derive_guid("0" * 12, text) != bridge.derive_guid("1" * 12, text)


def test_range_constraints_are_declared(built_fmu):
    md = read_model_description(str(built_fmu))
    bounds = {v.name: (v.min, v.max) for v in md.modelVariables if v.causality == "parameter"}
    assert bounds["track.normalisation"] == ("1", "2")
    assert bounds["track.seed"] == ("0", "2147483647")
    assert bounds["track.spectrum"] == ("0", "2") and bounds["track.class"] == ("1", "6")
    assert bounds["track.A"] == ("0.0", "0.001")
    assert tuple(float(b) * 3.6 for b in bounds["speed"]) == pytest.approx((1, 500), rel=1e-15)
    # positive quantities: min 0 (inclusive; the FMU refuses 0 itself)
    assert bounds["carbody.mass"] == ("0.0", None)
    assert bounds["carbody.bending_frequency"] == ("0.0", "50.0")
    assert bounds["track.external"] == (None, None)
    # every start value lies within its bounds
    for v in md.modelVariables:
        if v.min is not None:
            assert float(v.start) >= float(v.min), v.name


def test_bridge_binaries_are_told_apart_from_pythonfmus(built_fmu):
    with FmuRunner(built_fmu, output_names()) as runner:
        runner.run(2, 0.002, lambda *_: None)
    # the extracted FMU is deleted by now, its binaries stay mapped: still recognised
    assert not bridge.foreign_fmu_binary_loaded()


def test_without_a_compiler_the_build_falls_back_with_a_warning(tmp_path, monkeypatch, built_fmu):
    monkeypatch.setattr(bridge, "find_compiler", lambda: None)
    warnings = []
    fallback = build_fmu(tmp_path / "fallback.fmu", warn=warnings.append)
    assert len(warnings) == 1 and "no C compiler found" in warnings[0]
    assert "pythonfmu's prebuilt binary" in warnings[0]
    with zipfile.ZipFile(fallback) as z:
        names = set(z.namelist())
        binary = z.read("binaries/linux64/RailVehicle.so")
    assert "resources/bridge.txt" not in names
    pythonfmu_binary = (Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64" /
                        "libpythonfmu-export.so").read_bytes()
    assert binary == pythonfmu_binary
    with pytest.raises(RuntimeError, match="no C compiler found"):
        build_fmu(tmp_path / "never.fmu", native=True)
    # the fallback runs the same model: pythonfmu's binary in a child process (its exit may
    # abort; railride.cli.leave, which the child uses, leaves without the C exit handlers)
    script = textwrap.dedent(f"""
        import numpy as np
        from railride.fmi.runner import FmuRunner, OutputRecorder
        from railride.log.writer import output_names
        from railride.cli import leave
        for path in ({str(fallback)!r}, {str(built_fmu)!r}):
            with FmuRunner(path, output_names()) as runner:
                recorder = OutputRecorder(50, len(output_names()))
                runner.run(50, 0.002, recorder)
            np.save(path + ".npy", recorder.recorded)
        leave(0)
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    # pythonfmu's binary runs the model's numpy steps, the bridge its own C steps of the same
    # discretisation: equal but for the order of the sums
    assert_ahead_equals_single(np.load(f"{built_fmu}.npy"), np.load(f"{fallback}.npy"))
