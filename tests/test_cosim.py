"""SSP systems of FMUs: build-ssp, the cosim master against libcosim and against the
frequency-domain reference, bad SSPs and a controller that fails mid-run."""

import json
import subprocess
import sys
import textwrap
import zipfile

import numpy as np
import pytest

from railride.cli import main
from railride.comfort.ride_index import wz_from_signal
from railride.fmi.ssp import (Connection, ComponentSpec, SSD_NAME, build_ssd, read_ssp,
                              write_ssp)
from railride.fmi.stub import build_stub_fmu
from railride.log.reader import read_log
from railride.studies import reference
from railride_model.fmi import UNIT_DEFINITIONS
from railride_model.parameters import VehicleParameters

H = 0.002
GAIN = 4.0e4


@pytest.fixture(scope="module")
def ssp(built_fmu, skyhook_fmu, tmp_path_factory):
    out = tmp_path_factory.mktemp("ssp") / "skyhook.ssp"
    assert main(["build-ssp", "--out", str(out), "--fmu", str(built_fmu), "--skyhook-fmu",
                 str(skyhook_fmu), "--skyhook-gain-ns-m", str(GAIN), "--speed-kmh", "160",
                 "--seed", "3"]) == 0
    return out


def _run(capsys, *args):
    code = main(["cosim", *map(str, args)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_build_ssp_writes_a_valid_ssd_with_both_fmus_and_the_bindings(ssp):
    system = read_ssp(ssp)  # validated against the SSP 1.0 schema
    assert [c.name for c in system.components] == ["vehicle", "controller"]
    vehicle, controller = system.components
    assert vehicle.parameters["speed"] == ("Real", repr(160 / 3.6))
    assert vehicle.parameters["track.seed"] == ("Integer", "3")
    assert controller.parameters["skyhook.gain"] == ("Real", repr(GAIN))
    assert {str(c) for c in system.connections} == {
        "vehicle.carbody.vel_front -> controller.carbody.vel_front",
        "vehicle.carbody.vel_rear -> controller.carbody.vel_rear",
        "controller.actuator.force_front -> vehicle.actuator.force_front",
        "controller.actuator.force_rear -> vehicle.actuator.force_rear"}
    with zipfile.ZipFile(ssp) as z:
        assert {"resources/RailVehicle.fmu", "resources/Skyhook.fmu"} <= set(z.namelist())
    assert system.step_size_s == H and system.stop_time_s == 300.0


_LIBCOSIM = textwrap.dedent("""
    import json, sys
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.ERROR)
    ssp, n = sys.argv[1], int(sys.argv[2])
    ex = CosimExecution.from_ssp_file(ssp)
    observer = CosimObserver.create_time_series(buffer_size=n + 8)
    ex.add_observer(observer)
    series = {}
    for info in ex.slave_infos():
        for v in ex.slave_variables(info.index):
            if v.type == CosimVariableType.REAL.value:
                observer.start_time_series(info.index, v.reference, CosimVariableType.REAL)
                series[f"{info.name.decode()}.{v.name.decode()}"] = (info.index, v.reference)
    ex.step(n + 1)
    out = {}
    for name, (index, ref) in series.items():
        times, steps, values = observer.time_series_real_samples(index, ref, 0, n + 1)
        out[name] = [list(steps), list(values)]
    print(json.dumps(out))
""")


def test_cosim_and_libcosim_give_the_same_outputs(ssp, tmp_path, capsys):
    n = 150
    code, _, err = _run(capsys, ssp, "--out", tmp_path / "ours.mcap", "--duration-s", n * H,
                        "--quiet")
    assert code == 0, err
    log = read_log(tmp_path / "ours.mcap")
    # libcosim runs in a child process: it aborts its process on some FMU errors
    done = subprocess.run([sys.executable, "-c", _LIBCOSIM, str(ssp), str(n)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    theirs = json.loads(done.stdout.splitlines()[-1])
    ours = {
        "vehicle.carbody.acc_centre": log["/carbody/acceleration"].fields["centre"],
        "vehicle.carbody.acc_front": log["/carbody/acceleration"].fields["front"],
        "vehicle.carbody.acc_rear": log["/carbody/acceleration"].fields["rear"],
        "vehicle.carbody.vel_front": log["/carbody/velocity"].fields["front"],
        "vehicle.carbody.vel_rear": log["/carbody/velocity"].fields["rear"],
        "vehicle.secondary.deflection_front": log["/suspension/secondary"].fields["front"],
        "vehicle.bogie_rear.bounce": log["/bogies"].fields["rear_bounce"],
        "controller.actuator.force_front": log["/controller"].fields["actuator_force_front"],
        "controller.actuator.force_rear": log["/controller"].fields["actuator_force_rear"],
    }
    for name, values in ours.items():
        steps, samples = (np.array(x) for x in theirs[name])
        assert len(samples) >= n  # libcosim's observer trims its buffer's tail by one
        # both masters make the same FMI calls with the same values: equal to rounding (the
        # vehicle meets its step times through libcosim's integer nanoseconds)
        rms = np.sqrt(np.mean(values**2))
        np.testing.assert_allclose(values[steps], samples, rtol=0, atol=1e-9 * rms, err_msg=name)
    # the coupling is Jacobi: the force over step k+1 is -C v after step k
    force = log["/controller"].fields["actuator_force_front"]
    velocity = log["/carbody/velocity"].fields["front"]
    assert force[0] == 0.0
    np.testing.assert_array_equal(force[1:], -GAIN * velocity[:-1])


def test_coupled_system_meets_the_closed_loop_reference(ssp, tmp_path, capsys):
    # 60 s after a 5 s warm-up at 160 km/h. The energy-form Wz of a record of T seconds has
    # the relative standard deviation of reference.relative_sd_of_recorded_energy_wz, 1.5-2.3 %
    # at these points for 60 s; 4 of them (six comparisons: a false failure about once in 3000
    # runs), plus 0.1 % for the start-up, bound the deviation. That resolves the loop, not its
    # finer terms: skyhook at this gain lowers Wz above the bogies by 13-14 % (an open or
    # reversed loop fails), while the coupling's delay at h = 2 ms moves Wz by 0.1 % only
    # (the exact coupling is test_cosim_and_libcosim_give_the_same_outputs's to check)
    warm_up, duration = 5.0, 60.0
    code, _, err = _run(capsys, ssp, "--out", tmp_path / "run.mcap", "--duration-s",
                        warm_up + duration, "--quiet")
    assert code == 0, err
    acc = read_log(tmp_path / "run.mcap")["/carbody/acceleration"].fields
    first = int(warm_up / H)
    params = VehicleParameters()
    model = reference.active_model(params, GAIN, 0.0, H)
    points = ["centre", "front", "rear"]
    speed = [160 / 3.6]
    for index in ("quality", "comfort"):
        expected = reference.wz([model], speed, points, 4.032e-7, index)[0, 0]
        sd = reference.relative_sd_of_recorded_energy_wz([model], speed, points, 4.032e-7,
                                                         duration, 5.0, index)[0, 0]
        measured = np.array([wz_from_signal(acc[p][first:], 1 / H, index) for p in points])
        assert np.all(np.abs(measured / expected - 1) < 4 * sd + 1e-3), (index, measured, expected, sd)


def _rewrite(ssp, out, ssd_edit=None, drop=None):
    with zipfile.ZipFile(ssp) as z:
        entries = {n: z.read(n) for n in z.namelist() if n != drop}
    if ssd_edit is not None:
        entries[SSD_NAME] = ssd_edit(entries[SSD_NAME].decode()).encode()
    with zipfile.ZipFile(out, "w") as z:
        for name, data in entries.items():
            z.writestr(name, data)
    return out


@pytest.mark.parametrize("case, edit, drop, message", [
    ("missing_fmu", None, "resources/Skyhook.fmu",
     "component 'controller': its FMU 'resources/Skyhook.fmu' is not in the archive"),
    ("unknown_connector", lambda s: s.replace('endConnector="actuator.force_rear"',
                                              'endConnector="actuator.force_middle"'), None,
     "connection controller.actuator.force_rear -> vehicle.actuator.force_middle: component "
     "'vehicle' has no connector 'actuator.force_middle'"),
    ("connector_not_in_fmu", lambda s: s.replace('name="carbody.vel_rear" kind="input"',
                                                 'name="carbody.vel_middle" kind="input"').replace(
        'endConnector="carbody.vel_rear"', 'endConnector="carbody.vel_middle"'), None,
     "component 'controller': connector 'carbody.vel_middle' is no variable of its FMU"),
    ("type_mismatch", lambda s: s.replace(
        '<ssd:Connector name="actuator.force_front" kind="output">\n            <ssc:Real unit="N"/>',
        '<ssd:Connector name="actuator.force_front" kind="output">\n            <ssc:Integer/>'),
     None, "component 'controller': connector 'actuator.force_front' is declared Integer; the "
           "FMU's variable is Real"),
    ("not_ssp_1_0", lambda s: s.replace("<ssd:Elements>", "<ssd:Elements><ssd:Bogus/>"), None,
     "SystemStructure.ssd is not valid SSP 1.0: ERROR (line 4"),
])
def test_a_bad_ssp_is_refused_in_one_line_naming_the_element(ssp, tmp_path, capsys, case, edit,
                                                             drop, message):
    bad = _rewrite(ssp, tmp_path / f"{case}.ssp", edit, drop)
    code, out, err = _run(capsys, bad, "--out", tmp_path / "x.mcap", "--duration-s", "0.01")
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and message in err, err
    assert not (tmp_path / "x.mcap").exists()


def test_a_controller_that_fails_mid_run_ends_it_with_a_finished_log(built_fmu, tmp_path, capsys):
    stub = build_stub_fmu(tmp_path / "stub", "scripted", outputs=(
        ("actuator.force_front", "N"), ("actuator.force_rear", "N")))
    forces = (("actuator.force_front", "output", "Real", "N"),
              ("actuator.force_rear", "output", "Real", "N"))
    specs = [ComponentSpec("vehicle", built_fmu, tuple((n, "input", t, u) for n, _, t, u in forces),
                           {}),
             ComponentSpec("controller", stub, forces, {"fail_at": ("Real", 0.1, "s")})]
    connections = [Connection("controller", n, "vehicle", n) for n, *_ in forces]
    ssd = build_ssd("failing", specs, connections, UNIT_DEFINITIONS, step_size_s=H,
                    stop_time_s=1.0)
    system = write_ssp(tmp_path / "failing.ssp", ssd, [built_fmu, stub])
    code, _, err = _run(capsys, system, "--out", tmp_path / "failed.mcap")
    assert code == 1
    assert len(err.strip().splitlines()) == 1
    assert "component 'controller'" in err and "stub failure at t = 0.1 s" in err
    log = read_log(tmp_path / "failed.mcap")
    assert log.complete
    stop = log.metadata["railride.stop"]
    assert stop["time_s"] == "0.1" and "stub failure at t = 0.1 s" in stop["reason"]
    # the steps before the failing one, and the initialised sample
    assert len(log["/carbody/acceleration"].fields["front"]) == 51


def test_set_overrides_a_binding_and_a_bad_one_is_refused(ssp, tmp_path, capsys):
    code, _, err = _run(capsys, ssp, "--out", tmp_path / "off.mcap", "--duration-s", "0.02",
                        "--set", "controller.skyhook.gain=0", "--quiet")
    assert code == 0, err
    log = read_log(tmp_path / "off.mcap")
    assert not log["/controller"].fields["actuator_force_front"].any()
    assert log.metadata["railride.parameters"]["controller.skyhook.gain"].startswith("0")
    code, _, err = _run(capsys, ssp, "--out", tmp_path / "bad.mcap", "--duration-s", "0.02",
                        "--set", "vehicle.speed=1e9")
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "speed" in err and "m/s" in err


def test_an_interrupted_cosim_exits_130_with_a_finished_log(ssp, tmp_path):
    import signal
    import time

    out = tmp_path / "int.mcap"
    process = subprocess.Popen([sys.executable, "-m", "railride", "cosim", str(ssp), "--out",
                                str(out), "--duration-s", "300", "--quiet"],
                               stderr=subprocess.PIPE, text=True)
    # signalled once the log exists (railride's handler is installed by then)
    deadline = time.monotonic() + 120
    while not (out.exists() and out.stat().st_size > 0) and time.monotonic() < deadline:
        time.sleep(0.1)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 130, err
    log = read_log(out)
    assert log.complete and "SIGINT" in log.metadata["railride.stop"]["reason"]
