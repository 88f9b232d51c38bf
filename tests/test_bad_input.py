"""Bad input and faults, tried as a new user would, over every command.

Each case runs ``railride ...`` in this process (subprocesses only where a signal or a file-size
limit needs one) and asserts what issue 10 promises: the exit code (2 bad input, 1 failed run,
130 interrupted), exactly one line on stderr naming what is wrong, no traceback, and every file
of the workspace unchanged with nothing added (no input overwritten, no half-written output,
no temporary file left behind).
"""

from __future__ import annotations

import hashlib
import json
import os
import resource
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from railride import cli
from railride.log.reader import read_log
from railride.log.writer import RIDE_TOPICS, RideLogWriter, output_names

FS = 500.0


# ----------------------------------------------------------------------------- the workspace

def _ride_samples(duration_s: float, fs: float = FS) -> np.ndarray:
    """(n, 20) outputs: sines on the carbody accelerations [m/s^2], small values elsewhere."""
    t = np.arange(int(round(duration_s * fs)) + 1) / fs
    cols = [0.3 * np.sin(2 * np.pi * (1.0 + 0.7 * i) * t) for i in range(len(output_names()))]
    return np.column_stack(cols)


def _write_log(path: Path, samples: np.ndarray, fs: float = FS) -> Path:
    with RideLogWriter(path, 1.0 / fs, chunk_size=64 << 10) as log:
        log.add_metadata("railride.run", {"duration_s": repr((len(samples) - 1) / fs)})
        for first in range(0, len(samples), 1000):
            log.write_samples(first, samples[first:first + 1000])
    return path


def _rewrite_zip(source: Path, out: Path, keep) -> Path:
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(out, "w") as new:
        for info in old.infolist():
            if keep(info.filename):
                new.writestr(info, old.read(info.filename))
    return out


@pytest.fixture(scope="module")
def ws(tmp_path_factory, built_fmu):
    """Every input a case needs, in one folder whose contents no case may change."""
    from railride.fmi.stub import build_stub_fmu

    w = tmp_path_factory.mktemp("workspace")
    fmu = Path(shutil.copy(built_fmu, w / "v.fmu"))
    names = zipfile.ZipFile(fmu).namelist()
    slave = zipfile.ZipFile(fmu).read("resources/slavemodule.txt").decode().strip()
    _rewrite_zip(fmu, w / "nobinary.fmu", lambda n: not n.startswith("binaries/"))
    _rewrite_zip(fmu, w / "noslave.fmu", lambda n: n != f"resources/{slave}.py")
    _rewrite_zip(fmu, w / "nomd.fmu", lambda n: n != "modelDescription.xml")
    (w / "cut.fmu").write_bytes(fmu.read_bytes()[:4000])
    data = bytearray(fmu.read_bytes())
    info = zipfile.ZipFile(fmu).getinfo(next(n for n in names if n.endswith("vehicle.py")))
    at = info.header_offset + 30 + len(info.filename) + len(info.extra) + info.compress_size // 2
    data[at] ^= 0xFF
    (w / "crc.fmu").write_bytes(bytes(data))
    (w / "notazip.fmu").write_text("not an FMU\n")
    foreign = build_stub_fmu(tmp_path_factory.mktemp("foreign"), "noop",
                             outputs=[("position", "m")])
    shutil.copy(foreign, w / "foreign.fmu")

    good = _write_log(w / "good.mcap", _ride_samples(12.0))
    samples = _ride_samples(12.0)
    samples[1234, 0] = np.nan
    samples[2000:2003, 1] = np.inf
    _write_log(w / "nan.mcap", samples)
    _write_log(w / "slow.mcap", _ride_samples(30.0, 50.0), 50.0)
    _write_log(w / "three.mcap", _ride_samples(0.004))
    raw = good.read_bytes()
    for cut in (5, 8, 30, 500):
        (w / f"cut{cut}.mcap").write_bytes(raw[:cut])
    (w / "empty.mcap").write_bytes(b"")
    (w / "notes.txt").write_text("hello\n")
    (w / "text.mcap").write_text("not a log\n")
    (w / "folder").mkdir()
    (w / "folder.mcap").mkdir()
    (w / "folder.fmu").mkdir()
    os.link(good, w / "hardlink.csv")
    (w / "symlink.csv").symlink_to(good)
    t = np.arange(3000) / 250.0
    (w / "table.csv").write_text("time [s],az [m/s2]\n" + "".join(
        f"{a:.6f},{0.2 * np.sin(2 * np.pi * 1.5 * a):.6f}\n" for a in t))
    (w / "profile.csv").write_text("position [m],level [m]\n" + "".join(
        f"{0.25 * k:.3f},{1e-3 * np.sin(0.1 * k):.6e}\n" for k in range(400)))
    return w


def _snapshot(folder: Path) -> dict:
    out = {}
    for path in sorted(folder.rglob("*")):
        rel = str(path.relative_to(folder))
        if path.is_symlink():
            out[rel] = ("link", os.readlink(path))
        elif path.is_dir():
            out[rel] = ("dir",)
        else:
            out[rel] = ("file", hashlib.sha256(path.read_bytes()).hexdigest())
    return out


def _run(capsys, argv) -> tuple[int, str, str]:
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as exc:  # argparse usage errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def _check_one_line(code, err, expected_code, command, message):
    assert code == expected_code, err
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert "Traceback" not in err
    assert err.startswith(f"railride {command}: ") or err.startswith("railride: "), err
    assert message in err, err


# ----------------------------------------------------------------------------- the table

#: (argv, exit code, text the one line must contain); {w} is the workspace, {fmu} its FMU
CASES = [
    # -- every command: usage errors (argparse)
    *[((cmd, "--no-such-flag"), 2, "unrecognized arguments")
      for cmd in ("build-fmu", "demo", "paper", "reference", "simulate --out {w}/x.mcap",
                  "sweep --out {w}/s", "validate", "wz {w}/good.mcap", "convert {w}/table.csv "
                  "--out {w}/c.mcap", "track synth --out {w}/p.csv", "study bending", "bench")],
    (("nosuchcommand",), 2, "invalid choice"),

    # -- simulate: outputs
    (("simulate", "--fmu", "{fmu}", "--out", "{fmu}"), 2, "is the FMU; an output must not overwrite"),
    (("simulate", "--fmu", "{fmu}", "--out", "{w}/folder"), 2, "is a folder"),
    (("simulate", "--fmu", "{fmu}", "--out", "{w}/folder.mcap"), 2, "is a folder"),
    (("simulate", "--fmu", "{fmu}", "--out", "{w}/notes.txt/x.mcap"), 2, "is a file, not a folder"),
    (("simulate", "--fmu", "{fmu}", "--out", "/proc/x.mcap"), 2, "is not writable"),
    (("simulate", "--fmu", "{fmu}", "--out", "{w}/foreign.fmu"), 2, "is a zip archive"),
    (("simulate", "--fmu", "{fmu}", "--out", "{w}/new/x.mcap", "--duration-s", "1e9"), 2,
     "of disk"),
    (("simulate", "--fmu", "{fmu}", "--out", "{w}/new/x.mcap", "--duration-s", "1e12"), 2,
     "duration must end before 2262"),
    # -- simulate: the FMU
    (("simulate", "--fmu", "{w}/missing.fmu", "--out", "{w}/x.mcap"), 2, "does not exist"),
    (("simulate", "--fmu", "{w}/folder.fmu", "--out", "{w}/x.mcap"), 2, "is not a file"),
    (("simulate", "--fmu", "{w}/notazip.fmu", "--out", "{w}/x.mcap"), 2, "not a readable zip"),
    (("simulate", "--fmu", "{w}/cut.fmu", "--out", "{w}/x.mcap"), 2, "not a readable zip"),
    (("simulate", "--fmu", "{w}/crc.fmu", "--out", "{w}/x.mcap"), 2, "FMU"),
    (("simulate", "--fmu", "{w}/nobinary.fmu", "--out", "{w}/x.mcap"), 2,
     "has no binary for this platform"),
    (("simulate", "--fmu", "{w}/noslave.fmu", "--out", "{w}/x.mcap"), 2,
     "its slave script resources/"),
    (("simulate", "--fmu", "{w}/nomd.fmu", "--out", "{w}/x.mcap"), 2, "no modelDescription.xml"),
    (("simulate", "--fmu", "{w}/foreign.fmu", "--out", "{w}/x.mcap"), 2,
     "the FMU has no variable 'carbody.acc_centre'"),
    (("simulate", "--fmu", "{w}/good.mcap", "--out", "{w}/x.mcap"), 2, "not a readable zip"),
    # -- simulate: values
    *[(("simulate", "--fmu", "{fmu}", "--out", "{w}/x.mcap", "--speed-kmh", v), 2,
       "--speed-kmh must be from 1 to 500 km/h")
      for v in ("0", "-5", "0.001", "1e9", "nan", "inf", "-inf", "500.1")],
    (("simulate", "--fmu", "{fmu}", "--out", "{w}/x.mcap", "--speed-kmh", "fast"), 2,
     "invalid float value"),
    *[(("simulate", "--fmu", "{fmu}", "--out", "{w}/x.mcap", "--duration-s", v), 2, "duration")
      for v in ("0", "-1", "nan", "inf", "1e-9")],
    *[(("simulate", "--fmu", "{fmu}", "--out", "{w}/x.mcap", "--sample-rate-hz", v), 2,
       "sample rate must be >= 60 Hz") for v in ("10", "0", "-500", "nan", "inf")],
    (("simulate", "--fmu", "{fmu}", "--out", "{w}/x.mcap", "--track", "average"), 2,
     "invalid choice"),
    (("simulate", "--fmu", "{fmu}", "--out", "{w}/x.mcap", "--track", "good", "--track-a",
      "1e-7"), 2, "not allowed with argument"),
    *[(("simulate", "--fmu", "{fmu}", "--out", "{w}/x.mcap", "--track-a", v), 2,
       "track coefficient A must be from 0 to 0.001 m.rad")
      for v in ("-1e-7", "nan", "inf", "1", "1e300")],
    *[(("simulate", "--fmu", "{fmu}", "--out", "{w}/x.mcap", "--seed", v), 2, msg)
      for v, msg in (("-1", "track.seed must be >= 0; got -1"),
                     ("4294967296", "track.seed must be <= 2147483647; got 4294967296"),
                     ("2147483648", "track.seed must be <= 2147483647; got 2147483648"),
                     ("1.5", "invalid int value"))],
    *[(("simulate", "--fmu", "{fmu}", "--out", "{w}/x.mcap", flag, v), 2, msg)
      for flag, v, msg in (("--zeta-secondary", "-0.1", "zeta_secondary must be positive"),
                           ("--zeta-secondary", "0", "zeta_secondary must be positive"),
                           ("--zeta-secondary", "nan", "zeta_secondary must be positive"),
                           ("--zeta-primary", "-1", "zeta_primary must be positive"),
                           ("--zeta-primary", "inf", "zeta_primary must be positive"))],
    *[(("simulate", "--fmu", "{fmu}", "--out", "{w}/x.mcap", *extra), 2, msg)
      for extra, msg in ((("--set", "foo=1"), "unknown FMU parameter 'foo'"),
                         (("--set", "speed"), "--set expects NAME=VALUE"),
                         (("--set", "speed=abc"), "speed must be a real number [m/s]"),
                         (("--set", "speed=nan"), "speed must be finite [m/s]"),
                         (("--set", "speed=1000"), "speed must be"),
                         (("--set", "carbody.mass=-1"), "carbody.mass must be >= 0.0 [kg]"),
                         (("--set", "carbody.mass=0"), "carbody.mass must be positive"),
                         (("--set", "track.seed=4294967296"), "2147483647"),
                         (("--set", "track.seed=x"), "track.seed must be an integer"),
                         (("--set", "carbody.acc_centre=1"), "is an FMU output, not a parameter"),
                         (("--set", "speed=10", "--set", "speed=20"), "--set speed given twice"),
                         (("--speed-kmh", "100", "--set", "speed=3"), "both set speed"),
                         (("--set", "carbody.point_x=100"), "carbody.point_x must be within"),
                         (("--set", "track.normalisation=3"), "track.normalisation must be"),
                         (("--set", "track.external=maybe"), "must be a boolean"),
                         (("--set", "track.A=1e300"), "track.A must be <= 0.001 [m.rad]"))],
    (("simulate", "--fmu", "{fmu}", "--out", "{w}/x.mcap", "--track-profile", "{w}/none.csv"),
     2, "none.csv"),
    (("simulate", "--fmu", "{fmu}", "--out", "{w}/x.mcap", "--start-time", "yesterday"), 2,
     "--start-time"),
    (("simulate", "--fmu", "{fmu}", "--out", "{w}/x.mcap", "--track-spectrum", "fra",
      "--track-class", "9"), 2, "class"),

    # -- wz: the log
    (("wz", "{w}/missing.mcap"), 2, "does not exist"),
    (("wz", "{w}/folder"), 2, "is a folder"),
    (("wz", "{w}/text.mcap"), 2, "not an MCAP file"),
    (("wz", "{w}/notes.txt"), 2, "has no time column"),
    (("wz", "{w}/empty.mcap"), 2, "empty.mcap"),
    (("wz", "{w}/cut5.mcap"), 2, "ends inside the MCAP magic"),
    *[(("wz", f"{{w}}/cut{n}.mcap"), 2, "is damaged (the file ends")
      for n in (8, 30, 500)],
    (("wz", "{w}/good.mcap", "--topic", "/nope"), 2, "topic /nope has no messages"),
    (("wz", "{w}/good.mcap", "--field", "nope"), 2, "field 'nope' not found"),
    (("wz", "{w}/nan.mcap"), 2, "non-finite samples"),
    (("wz", "{w}/slow.mcap"), 2, "sample rate must be >= 60 Hz"),
    (("wz", "{w}/three.mcap"), 2, "holds 0.004 s"),
    *[(("wz", "{w}/good.mcap", "--record-s", v), 2, msg)
      for v, msg in (("0", "--record-s must be positive and finite"),
                     ("-5", "--record-s must be positive and finite"),
                     ("inf", "--record-s must be positive and finite"),
                     ("nan", "--record-s must be positive and finite"),
                     ("1e9", "needs at least one record of 1e+09 s"),
                     ("100", "needs at least one record of 100 s"),
                     ("1e-9", "must hold at least two samples"))],
    *[(("wz", "{w}/good.mcap", "--window-s", v), 2, msg)
      for v, msg in (("0", "--window-s must be positive"), ("-1", "--window-s must be positive"),
                     ("inf", "--window-s must be positive"),
                     ("7", "whole number of records"), ("2", "whole number of records"))],
    (("wz", "{w}/good.mcap", "--method", "median"), 2, "invalid choice"),
    (("wz", "{w}/good.mcap", "--direction", "lateral"), 2, "invalid choice"),
    # -- wz: outputs
    (("wz", "{w}/good.mcap", "--csv", "{w}/good.mcap"), 2, "is the log; an output must not"),
    (("wz", "{w}/good.mcap", "--csv", "{w}/hardlink.csv"), 2, "is the log"),
    (("wz", "{w}/good.mcap", "--csv", "{w}/symlink.csv"), 2, "is the log"),
    (("wz", "{w}/good.mcap", "--csv", "{w}/folder"), 2, "is a folder"),
    (("wz", "{w}/good.mcap", "--csv", "{w}/notes.txt/x.csv"), 2, "is a file, not a folder"),
    (("wz", "{w}/good.mcap", "--csv", "/proc/x.csv"), 2, "is not writable"),
    (("wz", "{w}/good.mcap", "--csv", "{w}/nan.mcap"), 2, "is an MCAP log; refusing"),
    (("wz", "{w}/good.mcap", "--plot", "{w}/x.txt"), 2, "must end in .png or .pdf or .svg"),
    (("wz", "{w}/good.mcap", "--plot", "{w}/good.mcap"), 2, "must end in .png"),
    (("wz", "{w}/good.mcap", "--csv", "{w}/o.png", "--plot", "{w}/o.png"), 2,
     "is the --csv output"),
    (("wz", "{w}/good.mcap", "--plot", "{w}/folder"), 2, "must end in"),
    (("wz", "{w}/good.mcap", "--plot", "/proc/x.png"), 2, "is not writable"),
    (("wz", "{w}/good.mcap", "--annotate", "{w}/good.mcap"), 2, "must not overwrite an input"),
    (("wz", "{w}/good.mcap", "--annotate", "{w}/folder.mcap"), 2, "is a folder"),
    (("wz", "{w}/good.mcap", "--annotate", "{w}/a.mcap", "--csv", "{w}/a.mcap"), 2,
     "is the --annotate output"),
    (("wz", "{w}/good.mcap", "--axes", "q=/x.y"), 2, "axis must be x, y or z"),
    (("wz", "{w}/good.mcap", "--axes", "z=nodot"), 2, "give TOPIC.FIELD"),
    (("wz", "{w}/good.mcap", "--sample-rate-hz", "100"), 2, "apply to tables"),
    (("wz", "{w}/table.csv", "--sample-rate-hz", "-1"), 2, "--sample-rate-hz must be positive"),
    (("wz", "{w}/table.csv", "--field", "nope"), 2, "no column 'nope'"),

    # -- reference
    *[(("reference", "--speed-kmh", v), 2, "--speed-kmh must be from 1 to 500 km/h")
      for v in ("0", "-1", "1e9", "nan", "inf", "0.5")],
    *[(("reference", "--speeds", v), 2, msg)
      for v, msg in (("-5,160", "--speeds must be from 1 to 500 km/h"),
                     ("1:1000000:1", "--speeds must be from 1 to 500 km/h"),
                     ("1:500:1e-9", "gives 499000000000 values; at most 1000000"),
                     ("20:10:5", "STOP >= START"), ("20:300:0", "STEP > 0"),
                     ("20:300:-1", "STEP > 0"), ("abc", "comma-separated list"),
                     ("20:inf:1", "finite numbers"), ("20,nan", "finite numbers"),
                     ("", "comma-separated list"))],
    (("reference", "--speeds", "1:500:0.001", "--zeta-secondary", "0.1", "0.2", "0.3"), 2,
     "of memory; the limit is"),
    (("reference", "--speed-kmh", "100", "--speeds", "20,30"), 2, "not allowed with"),
    *[(("reference", flag, *v), 2, msg)
      for flag, v, msg in (("--zeta-secondary", ("-0.1",), "zeta_secondary must be positive"),
                           ("--zeta-secondary", ("0", "0.2"), "zeta_secondary must be positive"),
                           ("--zeta-secondary", ("nan",), "zeta_secondary must be positive"),
                           ("--zeta-primary", ("-1",), "zeta_primary must be positive"),
                           ("--zeta-primary", ("x",), "invalid float value"))],
    *[(("reference", "--point", v), 2, msg)
      for v, msg in (("middle", "carbody point must be one of"),
                     ("x=abc", "carbody point must be x=METRES"),
                     ("x=100", "must be within the carbody"), ("x=nan", "carbody"),
                     ("x=-1", "must be within the carbody"))],
    *[(("reference", "--record-s", v, "--method", "per-line"), 2, msg)
      for v, msg in (("0", "--record-s must be positive and finite"),
                     ("-5", "--record-s must be positive and finite"),
                     ("inf", "--record-s must be positive and finite"),
                     ("1e9", "of memory; the limit is"))],
    (("reference", "--method", "median"), 2, "invalid choice"),
    (("reference", "--normalisation", "two-sided"), 2, "invalid choice"),
    *[(("reference", "--track-a", v), 2, "--track-a must be from 0 to 0.001 m.rad")
      for v in ("-1e-7", "nan", "inf")],
    (("reference", "--track", "average"), 2, "invalid choice"),
    (("reference", "--track-profile", "{w}/none.csv"), 2, "none.csv"),

    # -- paper
    (("paper", "--out", "{w}/notes.txt"), 2, "is a file; give a folder"),
    (("paper", "--out", "{w}/notes.txt/sub"), 2, "is a file, not a folder"),
    (("paper", "--out", "/proc/paper"), 2, "is not writable"),
    *[(("paper", "--out", "{w}/p", "--track-a", v), 2, "--track-a must be from 0 to 0.001")
      for v in ("-1", "nan", "inf")],
    (("paper", "--track", "bad"), 2, "invalid choice"),

    # -- validate
    (("validate", "--out", "{w}/notes.txt"), 2, "is a file; give a folder"),
    (("validate", "--out", "{w}/notes.txt/sub"), 2, "is a file, not a folder"),
    (("validate", "--out", "/proc/v"), 2, "is not writable"),
    (("validate", "--out", "{w}/v", "--fmu", "{w}/missing.fmu"), 2, "does not exist"),
    (("validate", "--out", "{w}/v", "--fmu", "{w}/nobinary.fmu"), 2, "has no binary"),
    (("validate", "--out", "{w}/v", "--fmu", "{w}/noslave.fmu"), 2, "slave script"),
    *[(("validate", "--out", "{w}/v", "--speeds", v), 2, msg)
      for v, msg in (("0", "--speeds must be from 1 to 500"), ("1e9", "--speeds must be from"),
                     ("-5,160", "--speeds must be from"), ("x", "comma-separated list"))],
    (("validate", "--out", "{w}/v", "--tracks", "average"), 2, "invalid choice"),
    *[(("validate", "--out", "{w}/v", flag, v), 2, msg)
      for flag, v, msg in (("--duration-s", "0", "--duration-s must hold at least one record"),
                           ("--duration-s", "-1", "--duration-s must hold"),
                           ("--duration-s", "inf", "--duration-s must hold"),
                           ("--duration-s", "1", "--duration-s must hold"),
                           ("--duration-s", "1e12", "of disk"),
                           ("--warm-up-s", "-1", "--warm-up-s must be non-negative"),
                           ("--warm-up-s", "nan", "--warm-up-s must be non-negative"),
                           ("--warm-up-s", "0.0011", "whole number of steps"),
                           ("--sample-rate-hz", "10", "--sample-rate-hz must be >= 60 Hz"),
                           ("--sample-rate-hz", "nan", "--sample-rate-hz must be >= 60 Hz"),
                           ("--record-s", "0", "--record-s must be positive"),
                           ("--record-s", "inf", "--record-s must be positive"),
                           ("--seed", "-1", "--seed must be an integer from 0 to 2147483647"),
                           ("--seed", "2147483647", "runs seed 2147483"),
                           ("--seed", "4294967296", "--seed must be an integer from 0"))],

    # -- sweep: up front, before any cluster starts
    (("sweep", "--out", "{w}/notes.txt"), 2, "is a file; give a folder"),
    (("sweep", "--out", "{w}/notes.txt/sub"), 2, "is a file, not a folder"),
    (("sweep", "--out", "/proc/s"), 2, "is not writable"),
    (("sweep", "--out", "{w}/folder", "--fmu", "{w}/folder/../v.fmu", "--speeds", "100",
      "--duration-s", "1e12"), 2, "duration must end before 2262"),
    *[(("sweep", "--out", "{w}/s", "--speeds", v), 2, msg)
      for v, msg in (("-5,160", "speeds must be from 1 to 500 km/h"),
                     ("0", "speeds must be from 1 to 500"), ("1e9", "speeds must be from"),
                     ("abc", "comma-separated list"), ("100,100", "lists 100.0 more than once"))],
    *[(("sweep", "--out", "{w}/s", "--speeds", "100", flag, v), 2, msg)
      for flag, v, msg in (("--zeta-secondary", "-0.1", "zeta_secondary must be positive"),
                           ("--zeta-secondary", "0", "zeta_secondary must be positive"),
                           ("--zeta-primary", "nan", "finite numbers"),
                           ("--seeds", "-1", "seeds must be integers from 0 to 2147483647"),
                           ("--seeds", "4294967296", "never wrapped"),
                           ("--seeds", "1.5", "seeds must be integers"),
                           ("--seeds", "1,1", "lists 1.0 more than once"),
                           ("--duration-s", "0", "duration must hold at least one Wz record"),
                           ("--duration-s", "1", "duration must hold at least one Wz record"),
                           ("--duration-s", "nan", "duration must hold"),
                           ("--sample-rate-hz", "10", "sample rate must be >= 60 Hz"),
                           ("--record-s", "0", "record length must be positive"),
                           ("--method", "median", "invalid choice"),
                           ("--workers", "0", "--workers must be from 1 to"),
                           ("--workers", "100000", "--workers must be from 1 to"),
                           ("--track-a", "-1", "--track-a must be from 0 to 0.001"))],
    *[(("sweep", "--out", "{w}/s", "--speeds", "100", "--fmu", fmu), 2, msg)
      for fmu, msg in (("{w}/missing.fmu", "does not exist"),
                       ("{w}/notazip.fmu", "not a readable zip"),
                       ("{w}/nobinary.fmu", "has no binary"),
                       ("{w}/noslave.fmu", "slave script"),
                       ("{w}/foreign.fmu", "lacks the outputs the log records"))],
    *[(("sweep", "--out", "{w}/s", "--speeds", "100", "--fmu", "{fmu}", "--scheduler", a), 2,
       msg)
      for a, msg in (("notaurl", "--scheduler must be tcp://HOST:PORT"),
                     ("http://localhost:8787", "is a web address"),
                     ("tcp://localhost:0", "with a PORT from 1 to 65535"),
                     ("tcp://localhost:99999", "with a PORT from 1 to 65535"),
                     ("tcp://:8786", "--scheduler must be"),
                     ("tcp://127.0.0.1:1", "no Dask scheduler answers at tcp://127.0.0.1:1"))],
    (("sweep", "--out", "{w}/s", "--speeds", "100", "--fmu", "{fmu}", "--scheduler",
      "tcp://127.0.0.1:8786", "--workers", "2"), 2, "--workers starts a local cluster"),
    (("sweep", "--out", "{w}/s", "--speeds", "100", "--fmu", "{fmu}", "--keep-logs",
      "--duration-s", "1e12"), 2, "of disk"),

    # -- build-fmu
    (("build-fmu", "--out", "{w}/folder"), 2, "must end in .fmu"),
    (("build-fmu", "--out", "{w}/folder.fmu"), 2, "is a folder"),
    (("build-fmu", "--out", "{w}/x.zip"), 2, "must end in .fmu"),
    (("build-fmu", "--out", "{w}/notes.txt/x.fmu"), 2, "is a file, not a folder"),
    (("build-fmu", "--out", "/proc/x.fmu"), 2, "is not writable"),

    # -- the flexible carbody's flags (simulate, reference, sweep, validate) and its study
    *[((cmd, *flag.split(" ")), 2, msg)
      for cmd in ("simulate --fmu {fmu} --out {w}/x.mcap", "reference")
      for flag, msg in (("--bending-frequency-hz -1", "--bending-frequency-hz must be "
                                                      "non-negative and finite"),
                        ("--bending-damping-ratio -0.1", "--bending-damping-ratio must be "
                                                         "non-negative and finite"),
                        ("--bending-damping-ratio nan", "--bending-damping-ratio must be"),
                        ("--damper-series-stiffness -1", "--damper-series-stiffness must be "
                                                         "non-negative and finite"),
                        ("--damper-series-stiffness inf", "--damper-series-stiffness must be"))],
    (("reference", "--bending-frequency-hz", "nan"), 2, "finite numbers [Hz]"),
    # a carbody's first bending mode: at most 50 Hz, refused with the value, limit and unit
    *[((*cmd.split(" "), "--bending-frequency-hz", value), 2,
       f"--bending-frequency-hz must be from 0 to 50 Hz (0 = rigid carbody), the range of a "
       f"carbody's first bending mode (above it the mode is beyond the Wz band's reach) [Hz]; "
       f"got {got}")
      for cmd, value, got in (("simulate --fmu {fmu} --out {w}/x.mcap", "50.5", "50.5"),
                              ("reference", "1e9", "1000000000.0"),
                              ("reference", "40:60:10", "60.0"),
                              ("sweep --out {w}/s --speeds 100", "60", "60.0"),
                              ("validate --out {w}/v", "8,60", "60.0"))],
    (("simulate", "--fmu", "{fmu}", "--out", "{w}/x.mcap", "--set",
      "carbody.bending_frequency=60"), 2, "carbody.bending_frequency must be <= 50.0 [Hz]"),
    (("reference", "--bending-frequency-hz", "0:1e9:1e-3"), 2, "at most 1000000 [Hz]"),
    (("sweep", "--out", "{w}/s", "--speeds", "100", "--bending-frequency-hz", "-1"), 2,
     "--bending-frequency-hz must be non-negative"),
    (("validate", "--out", "{w}/v", "--bending-frequency-hz", "-1"), 2,
     "--bending-frequency-hz must be non-negative"),
    (("validate", "--out", "{w}/v", "--bending-frequency-hz", "x"), 2, "finite numbers [Hz]"),
    (("validate", "--out", "{w}/v", "--bending-speeds", "0"), 2,
     "--bending-speeds must be from 1 to 500 km/h"),
    (("study", "bending", "--out", "{w}/notes.txt"), 2, "is a file; give a folder"),
    (("study", "bending", "--out", "/proc/b"), 2, "is not writable"),
    (("study", "bending", "--out", "{w}/b", "--track-a", "-1"), 2, "--track-a must be from 0"),
    (("study", "nope"), 2, "invalid choice"),
    (("bench", "--section", "everything"), 2, "invalid choice"),

    # -- convert and track
    (("convert", "{w}/missing.csv", "--out", "{w}/c.mcap"), 2, "does not exist"),
    (("convert", "{w}/table.csv", "--out", "{w}/table.csv"), 2, "must not overwrite an input"),
    (("convert", "{w}/table.csv", "--out", "{w}/folder.mcap"), 2, "is a folder"),
    (("convert", "{w}/table.csv", "--out", "{w}/v.fmu"), 2, "zip archive"),
    (("convert", "{w}/table.csv", "--out", "{w}/c.mcap", "--sample-rate-hz", "0"), 2,
     "--sample-rate-hz must be positive"),
    (("track", "synth", "--out", "{w}/folder"), 2, "{w}/folder"),
    (("track", "synth", "--out", "{w}/p.txt"), 2, "p.txt"),
    (("track", "synth", "--out", "{w}/p.csv", "--seed", "-1"), 2, "seed"),
    (("track", "synth", "--out", "{w}/p.csv", "--length-m", "1e12"), 2, "of memory; the limit is"),
    (("track", "synth", "--out", "{w}/p.csv", "--spacing-m", "1e-9"), 2, "of memory; the limit"),
    (("track", "analyse", "{w}/missing.csv"), 2, "missing.csv"),
    (("track", "analyse", "{w}/profile.csv", "--plot", "{w}/profile.csv"), 2, "profile.csv"),
]


def _argv(case, ws: Path) -> list[str]:
    """The case's words with the workspace filled in (an item with spaces is several words)."""
    return [word for item in case for word in item.format(w=ws, fmu=ws / "v.fmu").split(" ")]


def _id(case) -> str:
    argv, code, _ = case
    return " ".join(a.replace("{w}/", "").replace("{fmu}", "v.fmu") for a in argv)[:90]


@pytest.fixture(scope="module")
def silent_port():
    """A TCP port where something listens and never answers (not a Dask scheduler)."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    held = []

    def accept():
        while True:
            try:
                held.append(server.accept()[0])
            except OSError:
                return

    threading.Thread(target=accept, daemon=True).start()
    yield server.getsockname()[1]
    server.close()


@pytest.mark.parametrize("case", CASES, ids=[_id(c) for c in CASES])
def test_bad_input_is_one_line_and_changes_nothing(ws, capsys, case):
    argv, code, message = case
    argv = _argv(argv, ws)
    command = argv[0] if argv[0] in cli.COMMANDS else None
    before = _snapshot(ws)
    got, out, err = _run(capsys, argv)
    _check_one_line(got, err, code, command or "", message.format(w=ws))
    assert _snapshot(ws) == before


def test_a_silent_port_is_refused_within_the_deadline(ws, capsys, silent_port, monkeypatch):
    # dask.distributed's own connection would wait for ever here
    monkeypatch.setattr("railride.studies.sweep.CONNECT_TIMEOUT_S", 1.0)
    before = _snapshot(ws)
    code, _, err = _run(capsys, ["sweep", "--out", ws / "s", "--speeds", "100", "--fmu",
                                 ws / "v.fmu", "--scheduler", f"tcp://127.0.0.1:{silent_port}"])
    _check_one_line(code, err, 2, "sweep", f"no Dask scheduler answers at "
                                           f"tcp://127.0.0.1:{silent_port}: something listens")
    assert _snapshot(ws) == before


def test_debug_shows_the_traceback_and_still_ends_with_the_line(ws, capsys):
    code, _, err = _run(capsys, ["wz", ws / "text.mcap", "--debug"])
    assert code == 2 and err.startswith("Traceback (most recent call last):")
    assert err.splitlines()[-1].startswith("railride wz: error: ") and "not an MCAP file" in err
    code, _, err = _run(capsys, ["--debug", "reference", "--speed-kmh", "0"])
    assert code == 2 and "Traceback" in err and err.splitlines()[-1].startswith(
        "railride reference: error: --speed-kmh must be from 1 to 500 km/h")


def test_demo_names_its_own_paths(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "artifacts").mkdir()
    (tmp_path / "artifacts" / "demo").write_text("a file where the demo's folder goes")
    cases = [("the demo's folder artifacts/demo is a file; give a folder", None)]
    code, _, err = _run(capsys, ["demo"])
    _check_one_line(code, err, 2, "demo", cases[0][0])
    (tmp_path / "artifacts" / "demo").unlink()
    (tmp_path / "artifacts" / "demo" / "demo.mcap").mkdir(parents=True)
    code, _, err = _run(capsys, ["demo"])
    _check_one_line(code, err, 2, "demo", "the demo's log artifacts/demo/demo.mcap is a folder")
    shutil.rmtree(tmp_path / "artifacts" / "demo")
    (tmp_path / "artifacts" / "RailVehicle.fmu").mkdir()
    code, _, err = _run(capsys, ["demo"])
    _check_one_line(code, err, 2, "demo", "the default FMU artifacts/RailVehicle.fmu is a folder")
    assert sorted(p.name for p in (tmp_path / "artifacts").iterdir()) == ["RailVehicle.fmu"]


# ----------------------------------------------------------------------------- signals, full disk

def _spawn(argv, cwd, tmpdir, limit=None):
    """``python -m railride ARGV`` in ``cwd``, temporary files in ``tmpdir``; optionally under a
    file-size limit (``ulimit -f``) of ``limit`` bytes."""
    # numpy's floating-point warnings fail the command, as in-process runs fail their test
    # (pyproject.toml's filterwarnings): -W matches the start of the message
    env = {**os.environ, "TMPDIR": str(tmpdir), "PYTHONUNBUFFERED": "1",
           "PYTHONWARNINGS": ",".join(f"error:{m} encountered:RuntimeWarning"
                                      for m in ("overflow", "invalid value", "divide by zero"))}
    preexec = None
    if limit is not None:
        # coverage's own data file (under `coverage run`) would not fit either
        env = {k: v for k, v in env.items() if not k.startswith("COVERAGE")}
        def preexec():
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return subprocess.Popen([sys.executable, "-m", "railride", *map(str, argv)], cwd=cwd,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=preexec)


def _temporaries(tmpdir: Path, *outputs: Path) -> list[str]:
    """Files a command leaves behind that are not its outputs: anything of railride's in the
    temporary folder (extracted FMUs, validate's logs), temporary names next to outputs.
    Dask's own scratch folder (dask-scratch-space, emptied by its workers) is not ours."""
    found = [str(p) for p in tmpdir.rglob("*") if "dask-scratch-space" not in p.parts
             and not (p.is_dir() and not any(p.iterdir()))]
    for folder in outputs:
        found += [str(p) for p in Path(folder).rglob("*")
                  if ".tmp" in p.name or p.name.endswith(".partial")
                  or p.name.startswith(".railride-probe")]
    return found


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A working folder with the default FMU in place (no command rebuilds it), a long log for
    wz and a long table for convert. The FMU is machine-bound, the same sources as the default:
    the file-size limits below must let a command extract it, and the self-contained FMU
    carries a 25 MB OpenBLAS."""
    from railride.fmi.build import build_fmu

    w = tmp_path_factory.mktemp("runs")
    (w / "artifacts").mkdir()
    build_fmu(w / "artifacts" / "RailVehicle.fmu", native=True, runtime="machine")
    _write_log(w / "long.mcap", _ride_samples(900.0))
    t = np.arange(400_000) / 500.0
    np.savetxt(w / "long.csv", np.column_stack([t, 0.1 * np.sin(2 * np.pi * 1.3 * t)]),
               delimiter=",", header="time [s],az [m/s2]", comments="", fmt="%.6f")
    return w


def _keeps_signals(process) -> bool:
    """Whether ``process`` has installed railride's SIGTERM handler (the first thing its entry
    point does, :func:`railride.interrupts.defer_signals_until_main`): the SigCgt mask of
    /proc/PID/status. Before that, a SIGTERM would kill the interpreter outright."""
    try:
        status = Path(f"/proc/{process.pid}/status").read_text()
    except OSError:
        return False
    caught = int(next(line for line in status.splitlines() if line.startswith("SigCgt:"))
                 .split()[1], 16)
    return bool(caught & (1 << (signal.SIGTERM - 1)))


def _when(predicate, process, timeout=60.0, poll_s=0.05):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "the command did not get going"
        time.sleep(poll_s)


def _being_written(path: Path) -> bool:
    """Whether the MCAP file ``path`` is begun and unfinished: it exists, holds more than the
    opening magic, and does not end with the magic bytes that close an MCAP file."""
    try:
        with open(path, "rb") as f:
            size = f.seek(0, os.SEEK_END)
            f.seek(max(size - 8, 0))
            return size > 8 and f.read() != b"\x89MCAP0\r\n"
    except OSError:
        return False


def test_every_command_honours_sigint_and_sigterm(runs, tmp_path):
    """Each command, interrupted while it works, exits 130 with one line, finishes what it
    logs and leaves no temporary file; all run side by side to keep the suite short."""
    w, tmp = runs, tmp_path / "tmp"
    tmp.mkdir()
    fmu = w / "artifacts" / "RailVehicle.fmu"
    jobs = {
        # signalled a moment into the work (imports take most of a second here) ...
        "wz": (["wz", w / "long.mcap", "--json"], signal.SIGINT, 1.5),
        "reference": (["reference", "--speeds", "20:300:0.005", "--json"], signal.SIGTERM, 1.5),
        "build-fmu": (["build-fmu", "--out", tmp_path / "b" / "x.fmu"], signal.SIGTERM, 1.5),
        # (convert is done about 0.3 s after its imports on a quiet machine, so it is signalled
        # during them: the signal kept until main runs ends it like any other; a conversion
        # interrupted while it writes: tests/test_measured.py)
        "convert": (["convert", w / "long.csv", "--out", tmp_path / "c.mcap", "--quiet"],
                    signal.SIGINT, 0.0),
        "track": (["track", "synth", "--out", tmp_path / "p.csv", "--length-m", "2e7"],
                  signal.SIGTERM, 1.5),
        # ... or once their work shows
        "simulate": (["simulate", "--fmu", fmu, "--out", tmp_path / "sim.mcap", "--duration-s",
                      "3000", "--quiet"], signal.SIGTERM,
                     lambda: (tmp_path / "sim.mcap").exists()
                     and (tmp_path / "sim.mcap").stat().st_size > 100_000),
        # (demo simulates 60 s in under a second: signalled as soon as its log is open)
        "demo": (["demo"], signal.SIGINT, lambda: _being_written(w / "artifacts" / "demo" / "demo.mcap")),
        "validate": (["validate", "--out", tmp_path / "val", "--speeds", "160", "--tracks",
                      "good"], signal.SIGTERM, lambda: any(tmp.glob("railride_validate_*/*"))),
        "paper": (["paper", "--out", tmp_path / "paper"], signal.SIGINT,
                  lambda: (tmp_path / "paper").exists()),
        "sweep": (["sweep", "--out", tmp_path / "sweep", "--speeds", "100,120", "--duration-s",
                   "3000", "--workers", "1", "--fmu", fmu, "--quiet"], signal.SIGTERM,
                  lambda: (tmp_path / "sweep" / "points.jsonl").exists()),
    }
    started = {name: (_spawn(argv, w, tmp), sig, ready, time.monotonic())
               for name, (argv, sig, ready) in jobs.items()}

    def interrupt(process, sig, ready, t0):
        # a signal before the entry point's first line would kill the interpreter, not railride:
        # under load the interpreter's own start can take longer than any fixed delay
        _when(lambda: _keeps_signals(process), process)
        if not callable(ready):
            # a moment into the work [s after the start]
            while time.monotonic() < t0 + ready:
                time.sleep(0.05)
        else:
            _when(ready, process, poll_s=0.005)
        process.send_signal(sig)

    # each command is watched on its own thread: one after the other, a quick one (demo) was
    # done with its log before its turn came
    with ThreadPoolExecutor(len(started)) as pool:
        for future in [pool.submit(interrupt, *job) for job in started.values()]:
            future.result()
    for name, (process, sig, _, _) in started.items():
        _, err = process.communicate(timeout=120)
        assert process.returncode == 130, (name, err)
        assert err.count("\n") == 1 and "Traceback" not in err, (name, err)
        assert f"interrupted by {sig.name}" in err, (name, err)
    for log in (tmp_path / "sim.mcap", w / "artifacts" / "demo" / "demo.mcap"):
        back = read_log(log)  # finished, indexed, every CRC valid
        assert "interrupted by" in back.metadata["railride.stop"]["reason"]
    assert json.loads((tmp_path / "sweep" / "manifest.json").read_text())["this_run"][
        "interrupted"]
    assert not _temporaries(tmp, tmp_path, w)


def test_a_full_disk_fails_the_run_in_one_line_and_keeps_what_was_written(runs, tmp_path):
    """Under a file-size limit (``ulimit -f``): the run fails (exit 1) with one line naming
    the file; a log is finished with what fits; no partial or temporary file is left."""
    w, tmp = runs, tmp_path / "tmp"
    tmp.mkdir()
    fmu = w / "artifacts" / "RailVehicle.fmu"
    limit = 1_500_000  # above the FMU's largest member, below a minute of log
    jobs = {
        "simulate": ["simulate", "--fmu", fmu, "--out", tmp_path / "sim.mcap", "--quiet"],
        "demo": ["demo"],
        "validate": ["validate", "--out", tmp_path / "val", "--speeds", "160", "--tracks", "good",
                     "--fmu", fmu],
        "paper": ["paper", "--out", tmp_path / "paper"],
        "wz": ["wz", w / "long.mcap", "--plot", tmp_path / "wz.png", "--csv",
               tmp_path / "wz.csv"],
    }
    small = {"paper": 20_000, "wz": 20_000}  # a figure does not fit
    processes = {name: _spawn(argv, w, tmp, small.get(name, limit)) for name, argv in jobs.items()}
    for name, process in processes.items():
        out, err = process.communicate(timeout=300)
        assert process.returncode == 1, (name, err)
        assert err.count("\n") == 1 and "Traceback" not in err, (name, err)
        assert "File too large" in err, (name, err)
    for path in (tmp_path / "sim.mcap", w / "artifacts" / "demo" / "demo.mcap"):
        log = read_log(path)  # finished and indexed within the limit
        assert log.metadata["railride.stop"]["reason"] == "cannot write the log: File too large"
        assert path.stat().st_size <= limit
    assert not (tmp_path / "wz.png").exists() and (tmp_path / "wz.csv").exists()
    assert not _temporaries(tmp, tmp_path)


def test_wz_warns_when_a_field_is_not_an_acceleration(ws, capsys):
    """/carbody/motion holds displacements in m and rad: rated, but not silently."""
    code, out, err = _run(capsys, ["wz", ws / "good.mcap", "--topic", "/carbody/motion"])
    assert code == 0
    warnings = [line for line in err.splitlines() if "not an acceleration" in line]
    assert warnings[:2] == [
        "railride wz: warning: /carbody/motion.bounce is in m by its channel metadata, not an "
        "acceleration in m/s²: the indices take its values as m/s²",
        "railride wz: warning: /carbody/motion.pitch is in rad by its channel metadata, not an "
        "acceleration in m/s²: the indices take its values as m/s²"]
    assert len(warnings) == len(next(t for t in RIDE_TOPICS if t.name == "/carbody/motion").fields)
    code, _, err = _run(capsys, ["wz", ws / "good.mcap"])
    assert code == 0 and "not an acceleration" not in err


def test_wz_on_a_damaged_log_says_so_and_rates_every_intact_chunk(ws, tmp_path, capsys):
    from mcap.reader import make_reader

    data = bytearray((ws / "good.mcap").read_bytes())
    with open(ws / "good.mcap", "rb") as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    victim = chunks[1]
    data[victim.chunk_start_offset + victim.chunk_length // 2] ^= 0xFF
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    code, out, err = _run(capsys, ["wz", damaged, "--json"])
    assert code == 0
    line = next(x for x in err.splitlines() if "log is damaged" in x)
    assert "a chunk fails its CRC check" in line
    assert f"recovered {len(chunks) - 1} of {len(chunks)} complete chunks" in line
    assert "gaps longer than 10 samples" in err  # the lost chunk is left out, not interpolated
    signal = json.loads(out)["signals"][0]
    assert 0 < signal["duration_s"] < 12.0 and signal["wz"]["quality"] > 0


# =============================================================================================
# issue 20, part 1: special files, every input against every output, one writer per output,
# symbolic link loops, a full disk under every MCAP writer, one-line messages
# =============================================================================================
#
# Each case is tagged with its class. A device node, a FIFO or a socket given as an output is
# refused in one line, never replaced nor opened (railride writes regular files only); as an
# input it is refused too (the readers need a file they can seek in). Every check that could
# open a FIFO runs under a deadline (_no_hang), so that a regression fails instead of hanging.

class _Hung(BaseException):
    """Raised by the deadline's alarm: not an Exception, so no handler of the CLI takes it."""


@pytest.fixture
def _no_hang():
    """Fail a case that blocks (on a FIFO, say) instead of waiting for ever: SIGALRM after
    60 s, far beyond the second that a refusal up front takes under load."""
    def alarm(signum, frame):
        raise _Hung("the command blocked for 60 s")

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(60)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def _kind_snapshot(folder: Path) -> dict:
    """As _snapshot, but special files are recorded by their kind, never opened."""
    import stat as st

    out = {}
    for path in sorted(folder.rglob("*")):
        rel = str(path.relative_to(folder))
        mode = path.lstat().st_mode
        if st.S_ISLNK(mode):
            out[rel] = ("link", os.readlink(path))
        elif st.S_ISDIR(mode):
            out[rel] = ("dir",)
        elif st.S_ISREG(mode):
            out[rel] = ("file", hashlib.sha256(path.read_bytes()).hexdigest())
        else:
            out[rel] = ("special", st.S_IFMT(mode), path.lstat().st_ino)
    return out


@pytest.fixture(scope="module")
def sp(tmp_path_factory, ws):
    """Special files, hard and symbolic links, loops, folders holding logs where a command
    writes its files, and names with a newline; no case may change any of them."""
    from railride.track.profile import Profile, write_profile

    s = tmp_path_factory.mktemp("special")
    for name in ("pipe.csv", "pipe.mcap", "pipe.fmu", "pipe.png"):
        os.mkfifo(s / name)
    server = socket.socket(socket.AF_UNIX)
    server.bind(str(s / "sock.csv"))
    server.close()  # the socket file stays
    for name in ("loop", "loop.mcap", "loop.csv", "loop.fmu"):
        (s / name).symlink_to(name)
    os.link(ws / "profile.csv", s / "hard_profile.mcap")
    (s / "soft_profile.mcap").symlink_to(ws / "profile.csv")
    x = np.arange(400) * 0.25
    write_profile(Profile(x, 1e-3 * np.sin(0.4 * x), "sine"), s / "profile.mcap", {})
    os.link(s / "profile.mcap", s / "hard_profile2.mcap")
    # folders where a command would replace an MCAP log with its own file, or write to a FIFO
    for folder, name in (("paper", "summary.md"), ("bending", "summary.md"),
                         ("validate", "validation.md"), ("sweep", "results.csv")):
        (s / folder).mkdir()
        shutil.copy(ws / "good.mcap", s / folder / name)
        (s / f"{folder}_fifo").mkdir()
        os.mkfifo(s / f"{folder}_fifo" / name)
    (s / "paper_link").symlink_to(s / "paper")
    (s / "paper_loop").mkdir()
    (s / "paper_loop" / "summary.md").symlink_to("summary.md")
    (s / "paper_figure").mkdir()
    shutil.copy(ws / "good.mcap", s / "paper_figure" / "fig_geometric_filtering.png")
    (s / "devices").symlink_to("/dev")  # a symbolic link to a folder of devices
    os.link(ws / "table.csv", s / "hard_table.mcap")
    (s / "bad\nname.mcap").write_text("not a log\n")
    shutil.copy(ws / "good.mcap", s / "log\nwith newline.mcap")
    return s


#: (class, argv, exit code, text the one line must contain); {w} the workspace, {s} sp
CASES_20 = [
    # -- special files as outputs: refused, never replaced, never opened
    *[("special", (*cmd.split(" "), dev), 2, f"{dev} is a character device, not a regular file")
      for dev in ("/dev/null", "/dev/full")
      for cmd in ("wz {w}/good.mcap --csv", "wz {w}/good.mcap --annotate",
                  "simulate --fmu {fmu} --out", "convert {w}/table.csv --out")],
    *[("special", (*cmd.split(" "), out), 2, "is a FIFO (named pipe), not a regular file")
      for cmd, out in (("wz {w}/good.mcap --csv", "{s}/pipe.csv"),
                       ("wz {w}/good.mcap --annotate", "{s}/pipe.mcap"),
                       ("simulate --fmu {fmu} --out", "{s}/pipe.mcap"),
                       ("convert {w}/table.csv --out", "{s}/pipe.mcap"),
                       ("track synth --out", "{s}/pipe.csv"),
                       ("track synth --out", "{s}/pipe.mcap"),
                       ("track analyse {w}/profile.csv --plot", "{s}/pipe.png"),
                       ("wz {w}/good.mcap --plot", "{s}/pipe.png"),
                       ("build-fmu --out", "{s}/pipe.fmu"))],
    ("special", ("wz", "{w}/good.mcap", "--csv", "{s}/sock.csv"), 2,
     "is a socket, not a regular file"),
    # ... inside an output folder
    *[("special", (*cmd.split(" "), "{s}/" + folder), 2,
       f"{name} is a FIFO (named pipe), not a regular file")
      for cmd, folder, name in (("paper --out", "paper_fifo", "summary.md"),
                                ("study bending --out", "bending_fifo", "summary.md"),
                                ("validate --fmu {fmu} --speeds 160 --tracks good --out",
                                 "validate_fifo", "validation.md"),
                                ("sweep --fmu {fmu} --speeds 100 --out", "sweep_fifo",
                                 "results.csv"))],
    # ... and as inputs: refused, never opened (a FIFO's open blocks until a writer comes)
    *[("special", tuple(argv.split(" ")), 2, "is a FIFO (named pipe), not a regular file; "
                                             "railride reads regular files only")
      for argv in ("wz {s}/pipe.mcap", "wz {s}/pipe.csv", "convert {s}/pipe.csv --out {w}/c.mcap",
                   "simulate --fmu {fmu} --out {w}/x.mcap --track-profile {s}/pipe.csv",
                   "reference --track-profile {s}/pipe.csv", "track analyse {s}/pipe.csv "
                   "--plot {w}/a.png")],
    ("special", ("wz", "/dev/null"), 2, "/dev/null is a character device"),
    *[("special", (*cmd.split(" "), "{s}/devices/null"), 2, "devices/null is a character device")
      for cmd in ("wz {w}/good.mcap --csv", "convert {w}/table.csv --out",
                  "simulate --fmu {fmu} --out")],
    *[("special", tuple(argv.split(" ")), 2, "pipe.fmu is not a file")
      for argv in ("simulate --fmu {s}/pipe.fmu --out {w}/x.mcap",
                   "validate --speeds 160 --tracks good --fmu {s}/pipe.fmu --out {w}/v",
                   "sweep --speeds 100 --fmu {s}/pipe.fmu --out {w}/s")],

    # -- every input against every output, by file identity
    *[("identity", ("simulate", "--fmu", "{fmu}", "--track-profile", profile, "--out", out), 2,
       "is the --track-profile; an output must not overwrite an input")
      for profile, out in (("{w}/profile.csv", "{s}/hard_profile.mcap"),
                           ("{w}/profile.csv", "{s}/soft_profile.mcap"),
                           ("{s}/profile.mcap", "{s}/hard_profile2.mcap"),
                           ("{s}/hard_profile2.mcap", "{s}/profile.mcap"))],
    *[("identity", tuple(argv.split(" ")), 2, "an output must not overwrite an input")
      for argv in ("convert {w}/table.csv --out {s}/hard_table.mcap",
                   "wz {w}/table.csv --annotate {s}/hard_table.mcap")],
    # ... and the files a command writes inside an output folder (here: MCAP logs)
    *[("identity", (*cmd.split(" "), "{s}/" + folder), 2,
       f"{name} exists and is an MCAP log; refusing to overwrite it")
      for cmd, folder, name in (("paper --out", "paper", "summary.md"),
                                ("paper --out", "paper_link", "summary.md"),
                                ("paper --out", "paper_figure", "fig_geometric_filtering.png"),
                                ("study bending --out", "bending", "summary.md"),
                                ("validate --fmu {fmu} --speeds 160 --tracks good --out",
                                 "validate", "validation.md"),
                                ("sweep --fmu {fmu} --speeds 100 --out", "sweep",
                                 "results.csv"))],

    # -- symbolic link loops, as inputs and as outputs: exit 2, one line
    *[("loop", tuple(argv.split(" ")), 2, "is a loop of symbolic links")
      for argv in ("wz {s}/loop.mcap", "wz {w}/good.mcap --csv {s}/loop.csv",
                   "wz {w}/good.mcap --annotate {s}/loop.mcap",
                   "wz {w}/good.mcap --csv {s}/loop/x.csv",
                   "simulate --fmu {s}/loop.fmu --out {w}/x.mcap",
                   "simulate --fmu {fmu} --out {s}/loop.mcap",
                   "simulate --fmu {fmu} --out {w}/x.mcap --track-profile {s}/loop.csv",
                   "convert {s}/loop.csv --out {w}/c.mcap", "convert {w}/table.csv --out "
                   "{s}/loop.mcap", "track synth --out {s}/loop.csv",
                   "track analyse {s}/loop.csv", "reference --track-profile {s}/loop.csv",
                   "paper --out {s}/loop", "paper --out {s}/paper_loop",
                   "study bending --out {s}/loop",
                   "sweep --speeds 100 --fmu {fmu} --out {s}/loop",
                   "sweep --speeds 100 --fmu {s}/loop.fmu --out {w}/s",
                   "validate --speeds 160 --tracks good --fmu {s}/loop.fmu --out {w}/v",
                   "build-fmu --out {s}/loop.fmu")],

    # -- a path with a newline stays on the one line, quoted
    ("message", ("wz", "{s}/bad\nname.mcap"), 2, "not an MCAP file"),
    ("message", ("wz", "{w}/good.mcap", "--csv", "{s}/log\nwith newline.mcap"), 2,
     "log\\nwith newline.mcap' exists and is an MCAP log"),
    ("message", ("convert", "{s}/no\nsuch.csv", "--out", "{w}/c.mcap"), 2,
     "no\\nsuch.csv' does not exist"),
    ("message", ("track", "synth", "--out", "{s}/a\nb.txt"), 2, "a\\nb.txt' must end in .csv"),

    # -- a file output whose name ends in a slash is a folder, never a file of that name
    *[("slash", (*cmd.split(" "), "{s}/newdir/"), 2, "newdir/ names a folder; give a file name")
      for cmd in ("convert {w}/table.csv --out", "simulate --fmu {fmu} --out",
                  "track synth --out", "wz {w}/good.mcap --csv", "wz {w}/good.mcap --annotate")],
]


def _devices() -> dict:
    """/dev/null and /dev/full as they are: still the same device nodes."""
    return {name: (os.lstat(name).st_mode, os.lstat(name).st_rdev, os.lstat(name).st_ino)
            for name in ("/dev/null", "/dev/full")}


def _check_line20(code, err, expected_code, command, message):
    """_check_one_line, for a command whose argparse errors name a subcommand too
    ("railride track synth: error: ...")."""
    assert code == expected_code, err
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert "Traceback" not in err and "internal error" not in err, err
    assert err.startswith(f"railride {command}"), err
    assert message in err, err


def _argv20(argv, ws: Path, sp: Path) -> list[str]:
    """The words of a case, {w}, {s} and {fmu} filled in (one word may hold a newline)."""
    return [word.format(w=ws, s=sp, fmu=ws / "v.fmu") for word in argv]


@pytest.mark.parametrize("case", CASES_20, ids=[f"{c[0]}: " + " ".join(
    a.replace("{w}/", "").replace("{s}/", "").replace("{fmu}", "v.fmu").replace("\n", "\\n")
    for a in c[1])[:90] for c in CASES_20])
def test_special_files_links_loops_and_names_are_refused_in_one_line(ws, sp, capsys, _no_hang,
                                                                     case):
    _, argv, code, message = case
    argv = _argv20(argv, ws, sp)
    before = (_kind_snapshot(ws), _kind_snapshot(sp), _devices())
    got, _, err = _run(capsys, argv)
    _check_line20(got, err, code, argv[0], message)
    assert (_kind_snapshot(ws), _kind_snapshot(sp), _devices()) == before


def test_proc_self_fd_of_a_pipe_is_refused_and_never_read(ws, capsys, _no_hang):
    """/proc/self/fd/N of a pipe whose reader is this process: reading its first bytes to learn
    its kind would wait for ever."""
    read, write = os.pipe()
    try:
        for argv in (["wz", ws / "good.mcap", "--csv", f"/proc/self/fd/{write}"],
                     ["wz", ws / "good.mcap", "--annotate", f"/proc/self/fd/{read}"],
                     ["simulate", "--fmu", ws / "v.fmu", "--out", f"/proc/self/fd/{write}"],
                     ["convert", ws / "table.csv", "--out", f"/proc/self/fd/{write}"],
                     ["wz", f"/proc/self/fd/{read}"]):
            code, _, err = _run(capsys, argv)
            _check_line20(code, err, 2, argv[0], "is a FIFO (named pipe), not a regular file")
    finally:
        os.close(read)
        os.close(write)


def test_demo_refuses_fifos_and_link_loops_where_its_log_and_plot_go(tmp_path, capsys, monkeypatch, built_fmu,
                                                      _no_hang):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "artifacts" / "demo").mkdir(parents=True)
    shutil.copy(built_fmu, tmp_path / "artifacts" / "RailVehicle.fmu")
    for name in ("demo.mcap", "demo.png"):
        os.mkfifo(tmp_path / "artifacts" / "demo" / name)
        code, _, err = _run(capsys, ["demo"])
        _check_line20(code, err, 2, "demo", f"artifacts/demo/{name} is a FIFO (named pipe)")
        os.unlink(tmp_path / "artifacts" / "demo" / name)
        (tmp_path / "artifacts" / "demo" / name).symlink_to(name)
        code, _, err = _run(capsys, ["demo"])
        _check_line20(code, err, 2, "demo", f"artifacts/demo/{name} is a loop of symbolic links")
        os.unlink(tmp_path / "artifacts" / "demo" / name)
    assert sorted(p.name for p in (tmp_path / "artifacts").rglob("*")) == ["RailVehicle.fmu",
                                                                          "demo"]


def test_a_file_written_by_name_never_replaces_a_log_or_a_special_file(ws, tmp_path, _no_hang):
    """The check right before the rename of every file but a log, which also covers the files a
    command writes into its folder under names that no check up front lists (the paper's
    figures): a log or a FIFO there is refused, kept, and no temporary file is left."""
    import re

    from railride.errors import UserError
    from railride.files import write_text

    shutil.copy(ws / "good.mcap", tmp_path / "fig4.png")
    os.mkfifo(tmp_path / "fig5.png")
    before = _kind_snapshot(tmp_path)
    for name, what in (("fig4.png", "exists and is an MCAP log"),
                       ("fig5.png", "is a FIFO (named pipe), not a regular file")):
        with pytest.raises(UserError, match=re.escape(f"{name} {what}")):
            write_text(tmp_path / name, "a figure")
    assert _kind_snapshot(tmp_path) == before


# -- one writer per output

def _held_log(path: Path) -> RideLogWriter:
    """A writer of ``path`` in the middle of its run (another run, for the command under test)."""
    log = RideLogWriter(path, 1.0 / FS)
    log.start()
    log.add_metadata("railride.run", {"writer": "the first"})
    log.write_samples(0, _ride_samples(1.0))
    log.flush()
    return log


@pytest.mark.parametrize("command", [
    "simulate --fmu {fmu} --quiet --duration-s 1 --out {out}",
    "convert {w}/table.csv --quiet --out {out}",
    "track synth --length-m 100 --out {out}",
    "wz {w}/good.mcap --annotate {out}",
])
def test_a_second_writer_of_a_log_is_refused_naming_the_first(ws, tmp_path, capsys, command):
    """While a log is being written, every MCAP writer refuses it in one line naming the file
    and the pid of its writer (this process here), and the first run's log is left whole."""
    out = tmp_path / "busy.mcap"
    first = _held_log(out)
    try:
        argv = command.format(w=ws, fmu=ws / "v.fmu", out=out).split(" ")
        code, _, err = _run(capsys, argv)
        _check_line20(code, err, 2, argv[0], f"{out} is being written by another process "
                                             f"(pid {os.getpid()})")
    finally:
        first.finish()
    log = read_log(out)  # the first run's, finished and indexed
    assert log.metadata["railride.run"] == {"writer": "the first"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["busy.mcap"]


def test_two_simulate_runs_into_one_log(runs, tmp_path, capsys):
    """The issue's case: a second simulate into the --out of a running one is refused with the
    first one's pid; the first, stopped by SIGTERM, leaves its whole log."""
    out = tmp_path / "sim.mcap"
    fmu = runs / "artifacts" / "RailVehicle.fmu"
    first = _spawn(["simulate", "--fmu", fmu, "--out", out, "--duration-s", "3000", "--quiet"],
                   runs, tmp_path)
    try:
        _when(lambda: out.exists() and out.stat().st_size > 100_000, first)
        code, _, err = _run(capsys, ["simulate", "--fmu", fmu, "--out", out, "--duration-s", "1"])
        _check_line20(code, err, 2, "simulate", f"{out} is being written by another process "
                                                f"(pid {first.pid})")
    finally:
        first.send_signal(signal.SIGTERM)
        first.communicate(timeout=120)
    assert first.returncode == 130
    assert "interrupted by SIGTERM" in read_log(out).metadata["railride.stop"]["reason"]


def test_a_second_build_fmu_into_one_file_is_refused(tmp_path, capsys):
    import fcntl

    out = tmp_path / "x.fmu"
    with open(out, "wb") as first:  # what a first build-fmu holds while it builds
        fcntl.flock(first, fcntl.LOCK_EX)
        code, _, err = _run(capsys, ["build-fmu", "--out", out])
    _check_line20(code, err, 2, "build-fmu", f"{out} is being written by another process "
                                             f"(pid {os.getpid()})")
    assert out.read_bytes() == b"" and list(tmp_path.iterdir()) == [out]


def test_a_failed_build_fmu_leaves_no_placeholder(tmp_path, capsys, monkeypatch):
    """The lock of build-fmu creates --out when it is missing; a build that fails removes it."""
    from railride.errors import RunError

    def fail(out, **options):
        raise RunError("the compiler is gone")

    monkeypatch.setattr("railride.cli.build_fmu.build_fmu", fail)
    code, _, err = _run(capsys, ["build-fmu", "--out", tmp_path / "new" / "x.fmu"])
    _check_line20(code, err, 1, "build-fmu", "the compiler is gone")
    assert list((tmp_path / "new").iterdir()) == []


# -- a full disk under every MCAP writer, and on stdout

def test_a_full_disk_under_every_mcap_writer_finishes_the_log_and_names_it(runs, tmp_path):
    """Under a file-size limit each MCAP writer fails (exit 1) in one line naming its log,
    which is finished and indexed with what fits; stdout on /dev/full is named as stdout."""
    w, tmp = runs, tmp_path / "tmp"
    tmp.mkdir()
    limit = 60_000  # a few chunks of each log
    jobs = {
        "track": (["track", "synth", "--out", tmp_path / "p.mcap"], tmp_path / "p.mcap"),
        "convert": (["convert", w / "long.csv", "--out", tmp_path / "c.mcap", "--quiet"],
                    tmp_path / "c.mcap"),
        "wz": (["wz", w / "long.mcap", "--annotate", tmp_path / "a.mcap"], tmp_path / "a.mcap"),
    }
    processes = {name: _spawn(argv, w, tmp, limit) for name, (argv, _) in jobs.items()}
    for name, process in processes.items():
        _, err = process.communicate(timeout=300)
        log = jobs[name][1]
        assert process.returncode == 1, (name, err)
        assert err.count("\n") == 1 and "Traceback" not in err, (name, err)
        assert f"cannot write {log}: File too large" in err, (name, err)
        assert "File too large" in read_log(log).metadata["railride.stop"]["reason"]
        assert log.stat().st_size <= limit
    assert not _temporaries(tmp, tmp_path)


def test_stdout_on_a_full_disk_is_named(tmp_path):
    with open("/dev/full", "w") as full:
        process = subprocess.run([sys.executable, "-m", "railride", "reference", "--speeds",
                                  "20:300:1", "--json"], stdout=full, stderr=subprocess.PIPE,
                                 text=True, cwd=tmp_path, timeout=300)
    assert process.returncode == 1
    assert process.stderr == "railride reference: error: cannot write stdout: No space left on " \
                             "device\n"


# ============================================================================= issue 20, part 2
# Values that pass a range check but break the model, "internal error"s that are bad input,
# implausible units and the smaller cases. {x} is this section's own workspace (ws20), {w} and
# {fmu} the one above.

def _profile_csv(path: Path, header: str, amplitude: float, n: int = 4000) -> Path:
    """A sine profile every 0.25 m: ``amplitude`` in the header's unit, a 15.7 m wavelength (D1)."""
    path.write_text(f"position [m],{header}\n" + "".join(
        f"{0.25 * k:.3f},{amplitude * np.sin(0.1 * k):.6e}\n" for k in range(n)))
    return path


def _json_log(path: Path, value) -> Path:
    """/carbody/acceleration as JSON messages at 500 Hz for 6 s, one of them ``value``."""
    from mcap.writer import Writer

    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start()
        schema = writer.register_schema("A", "jsonschema", b'{"type": "object"}')
        channel = writer.register_channel("/carbody/acceleration", "json", schema)
        for k in range(3001):
            data = ('{"centre": %s}' % (value if k == 1500 else "0.1")).encode()
            writer.add_message(channel, log_time=k * 2_000_000, publish_time=k * 2_000_000,
                               data=data)
        writer.finish()
    return path


@pytest.fixture(scope="module")
def ws20(tmp_path_factory):
    w = tmp_path_factory.mktemp("workspace20")
    _profile_csv(w / "huge.csv", "level [m]", 1e300)
    _profile_csv(w / "km.csv", "level [km]", 1.5e-6)
    _profile_csv(w / "nounit.csv", "level", 1.5e-3)
    _profile_csv(w / "grams.csv", "level [g]", 1.5e-3)
    _json_log(w / "bigint.mcap", "1" + "0" * 400)
    t = np.arange(3000) / 250.0
    for name, t0 in (("negative", -1.0), ("late", 1e12), ("ancient", -1e12)):
        (w / f"{name}.csv").write_text("time [s],az [m/s2]\n" + "".join(
            f"{float(t0 + a)!r},{0.2 * np.sin(2 * np.pi * 1.5 * a):.6f}\n" for a in t))
    (w / "furlong.csv").write_text("time [s],az [furlong]\n" + "".join(
        f"{a:.6f},{0.1 * np.sin(a):.6f}\n" for a in t))
    (w / "nounit_t.csv").write_text("time [s],az\n" + "".join(
        f"{a:.6f},{0.1 * np.sin(a):.6f}\n" for a in t))
    for name, garbage in (("latin1", "caf\xe9".encode("latin-1")), ("binary", b"\xff\xfe\x00\x01")):
        (w / name).mkdir()
        (w / name / "points.jsonl").write_bytes(b'{"key": "a", "status": "ok"}\n' + garbage
                                                + b"\n")
    return w


_SIM = "simulate --fmu {fmu} --out {x}/x.mcap"
_SET = _SIM + " --set"

#: class -> [(argv, exit code, text the one line must contain)]
CASES_20_VALUES = {
    # -- values that pass a range check but break the model (the model's own checks)
    "model values": [
        *[((f"{_SET} {setting}",), 2, message) for setting, message in (
            # magnitudes beyond 1e9 of the reference: products would leave the float range
            ("secondary.stiffness=1e300", "secondary.stiffness must be from 0.0012 to 1.2e+15 N/m"),
            ("secondary.stiffness=1e-300", "secondary.stiffness must be from 0.0012"),
            ("secondary.damping=1e308", "secondary.damping must be from 3.44e-05 to 3.44e+13"),
            ("primary.stiffness=1e300", "primary.stiffness must be from"),
            ("primary.damping=1e-300", "primary.damping must be from"),
            ("carbody.mass=1e-300", "carbody.mass must be from 3.4e-05 to 3.4e+13 kg"),
            ("carbody.mass=1e300", "carbody.mass must be from"),
            ("bogie.mass=1e-300", "bogie.mass must be from"),
            ("carbody.pitch_inertia=1e300", "carbody.pitch_inertia must be from"),
            ("bogie.pitch_inertia=1e-300", "bogie.pitch_inertia must be from"),
            ("carbody.length=1e300", "carbody.length must be from"),
            ("bogie.wheelbase=1e-300", "bogie.wheelbase must be from 2.56e-09 to 2.56e+09 m"),
            ("secondary.damper_series_stiffness=1e300",
             "secondary.damper_series_stiffness must be from 0 to 5e+15 N/m"),
            ("carbody.bending_damping_ratio=1e300",
             "carbody.bending_damping_ratio must be from 0 to 2e+07, within a factor"),
            # within the magnitudes, but rates the model cannot mean
            ("secondary.stiffness=1e-2", "secondary.stiffness must be large enough that the "
             "carbody_bounce coordinate's stiffness rate"),
            # a bogie's bounce: sqrt((2 k_zc + 4 k_zb) / m_b) = sqrt((1.2e6 + 1e13) / 3200)
            ("primary.stiffness=1e13", "primary.stiffness must be small enough that the "
             "front_bogie_bounce coordinate's stiffness rate sqrt(K_ii / M_ii), here 5.59e+04 "
             "rad/s, is at most 10000 rad/s"),
            # sqrt(2 k_zc a_c^2 / J_c) = sqrt(1.2e6 * 2 * 9.5^2 / 1) = 1.47e4 rad/s
            ("carbody.pitch_inertia=1", "carbody.pitch_inertia must be large enough that the "
             "carbody_pitch coordinate's stiffness rate sqrt(K_ii / M_ii), here 1.47e+04 rad/s"),
            ("bogie.wheelbase=1e-8", "bogie.wheelbase must be large enough that the "
             "front_bogie_pitch coordinate's stiffness rate"),
            # (2 c_zc + 4 c_zb) / m_b = (34440 + 1e13) / 3200 = 3.1e9 1/s
            ("primary.damping=1e13", "primary.damping must be small enough that the "
             "front_bogie_bounce coordinate's damping rate C_ii / M_ii, here 3.13e+09 1/s, is "
             "at most 1e+09 1/s"),
            ("bogie.mass=1e-2", "bogie.mass must be large enough that the front_bogie_bounce "
             "coordinate's stiffness rate"),  # the mass, not the springs, is furthest off
            # k_s / c = 5e6 / 1e-3 = 5e9 1/s: the damper, furthest off, is named
            ("secondary.damping=1e-3 --set secondary.damper_series_stiffness=5e6",
             "secondary.damping must be large enough that the Maxwell damper's relaxation rate "
             "k_s / c, here 5e+09 1/s, is at most 1e+09 1/s"))],
        ((f"{_SET} carbody.bending_frequency=1e-300",), 2, "carbody.bending_frequency must be 0 "
         "(rigid carbody) or large enough that the bending mode's own rate 2 pi f_v is at least "
         "0.01 rad/s (0.00159 Hz"),
        (("reference --speed-kmh 100 --bending-frequency-hz 1e-300",), 2,
         "carbody_bending_frequency must be 0 (rigid carbody) or large enough"),
        ((f"{_SET} carbody.bending_frequency=10 --set carbody.bending_damping_ratio=1e7",), 2,
         "carbody.bending_damping_ratio must be small enough that the carbody_bending "
         "coordinate's damping rate"),
        (("reference --speed-kmh 100 --damper-series-stiffness 1e300",), 2,
         "secondary_damper_series_stiffness must be from 0 to 5e+15 N/m"),
        *[((f"{cmd} --sample-rate-hz {fs}",), 2, "must be <= 1e+06 Hz, a step of at least 1 us")
          for cmd, fs in ((_SIM, "1e308"), (_SIM, "2e6"),
                          ("sweep --out {x}/s --speeds 100", "1e308"),
                          ("validate --out {x}/v", "1e7"))],
        ((f"{_SIM} --track-profile {{x}}/huge.csv",), 2,
         "the level must stay within +-10000 m of its reference"),
        (("track analyse {x}/huge.csv",), 2, "got 1e+300 m at position"),
        (("reference --speed-kmh 100 --track-profile {x}/huge.csv",), 2,
         "the level must stay within +-10000 m"),
    ],
    # -- what was an "internal error" is bad input
    "internal errors": [
        (("sweep --out {x}/latin1 --speeds 100 --fmu {fmu}",), 2,
         "points.jsonl is not a sweep's record: line 2 holds the byte 0xe9"),
        (("sweep --out {x}/binary --speeds 100 --fmu {fmu}",), 2, "holds the byte 0xff"),
        (("wz {x}/bigint.mcap",), 2, "a message on /carbody/acceleration holds a number beyond "
         "the range of a float64"),
        (("wz {x}/bigint.mcap --json",), 2, "beyond the range of a float64"),
        (("convert {x}/negative.csv --out {x}/c.mcap",), 2,
         "negative.csv: times must be from 0 to 9.223e+09 s (log times are int64 nanoseconds) "
         "[s]; got -1 s at data row 1"),
        (("convert {x}/late.csv --out {x}/c.mcap",), 2, "got 1e+12 s at data row 1"),
        (("wz {x}/late.csv",), 2, "late.csv: times must be from -9.223e+09 to 9.223e+09 s"),
        (("wz {x}/ancient.csv",), 2, "got -1e+12 s at data row 1"),
    ],
    # -- units: one parser for wz and convert, plausible levels
    "units": [
        (("track analyse {x}/km.csv",), 2, "a track level must be in m, mm, cm; got 'km'"),
        (("track analyse {x}/nounit.csv --profile-unit km",), 2, "got 'km'"),
        (("track analyse {x}/grams.csv",), 2, "unit 'g' is not a unit of length"),
        ((f"{_SIM} --track-profile {{x}}/km.csv",), 2, "a track level must be in m, mm, cm"),
        (("convert {x}/furlong.csv --out {x}/c.mcap",), 2,
         "column 'az': unit 'furlong' is not a unit railride knows"),
        (("wz {x}/furlong.csv",), 2, "unit 'furlong' is not a unit of acceleration"),
        (("convert {x}/nounit_t.csv --out {x}/c.mcap --unit furlong",), 2,
         "--unit: unit 'furlong' is not a unit of acceleration"),
        (("convert {x}/nounit_t.csv --out {x}/c.mcap --unit m",), 2,
         "--unit: unit 'm' is not a unit of acceleration"),
        (("wz {x}/nounit_t.csv --unit m",), 2, "--unit: unit 'm' is not a unit of acceleration"),
    ],
    # -- smaller cases
    "smaller": [
        ((f"{_SIM} --duration-s 0.0015",), 2,
         "duration must last at least one step of 0.002 s [s]; got 0.0015"),
        ((f"{_SIM} --duration-s 0.001 --sample-rate-hz 600",), 2, "one step of 0.00166667 s"),
        (("wz", "{w}/good.mcap", "--topic", ""), 2, "--topic must name a topic"),
        (("wz", "{w}/good.mcap", "--topic", " "), 2, "--topic must name a topic"),
        (("wz", "{x}/nounit_t.csv", "--unit", ""), 2, "--unit: unit '' is not a unit of "
         "acceleration"),
        (("convert", "{x}/nounit_t.csv", "--out", "{x}/c.mcap", "--unit", ""), 2,
         "--unit: unit ''"),
    ],
}


def _argv20_values(words, ws: Path, ws20: Path) -> list[str]:
    """A case's words: one item with spaces is split (``""`` and ``" "`` items are kept)."""
    if len(words) == 1:
        words = words[0].split(" ")
    return [word.format(w=ws, x=ws20, fmu=ws / "v.fmu") for word in words]


_CASES_20_VALUES = [(kind, *case) for kind, cases in CASES_20_VALUES.items() for case in cases]


@pytest.mark.parametrize("kind, words, code, message", _CASES_20_VALUES,
                         ids=[f"{kind}: {' '.join(words)}"[:100]
                              for kind, words, *_ in _CASES_20_VALUES])
def test_issue20_bad_input_is_one_line_and_changes_nothing(ws, ws20, capsys, kind, words, code,
                                                           message):
    argv = _argv20_values(words, ws, ws20)
    before = (_snapshot(ws), _snapshot(ws20))
    got, _, err = _run(capsys, argv)
    _check_one_line(got, err, code, argv[0], message)
    assert (_snapshot(ws), _snapshot(ws20)) == before


def test_issue20_a_sweep_signalled_at_any_moment_exits_130_with_the_resume_line(runs, tmp_path):
    """SIGINT or SIGTERM while the cluster starts (its scratch folder exists), while
    points run, and while the tables are written and the cluster shuts down: 130 and the one
    line that says how to resume, every time (a signal used to be swallowed in a Dask callback,
    or end the shutdown without a word). A process that ended before the signal reached it must
    have finished the sweep. (A signal during the imports, before the command starts: the test
    of every command above.)"""
    w, tmp = runs, tmp_path / "tmp"
    tmp.mkdir()
    fmu = w / "artifacts" / "RailVehicle.fmu"
    moments = {
        # Dask makes its scratch folder in the process's own TMPDIR as the cluster starts
        "starting": (signal.SIGINT, lambda out: (tmp / "starting" / "dask-scratch-space").exists()),
        "running": (signal.SIGTERM, lambda out: (out / "points.jsonl").exists()),
        "ending": (signal.SIGINT, lambda out: (out / "results.csv").exists()),
    }
    started = {}
    for name, (sig, ready) in moments.items():
        out = tmp_path / name
        argv = ["sweep", "--out", out, "--speeds", "100,120", "--duration-s", "20", "--workers",
                "1", "--fmu", fmu, "--quiet"]
        (tmp / name).mkdir()
        started[name] = (_spawn(argv, w, tmp / name), sig, ready, out)
    for name, (process, sig, ready, out) in started.items():
        _when(lambda: _keeps_signals(process), process)
        _when(lambda: ready(out), process, timeout=120)
        process.send_signal(sig)
    for name, (process, sig, _, out) in started.items():
        _, err = process.communicate(timeout=120)
        if process.returncode == 0:  # the sweep was over when the signal came
            assert name == "ending" and err == "", err
            continue
        assert process.returncode == 130, (name, err)
        assert err.count("\n") == 1 and "Traceback" not in err, (name, err)
        assert err.startswith(f"railride sweep: interrupted by {sig.name}; {out} holds the "
                              f"points finished so far, re-run the command to resume"), (name, err)


@pytest.mark.parametrize("variable, value, message", [
    ("DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT", "garbage", "Invalid time unit: garbage"),
    ("DASK_DISTRIBUTED__WORKER__MEMORY__TARGET", "garbage", "Nanny failed to start"),
])
def test_issue20_a_dask_variable_dask_cannot_parse_is_bad_input(runs, tmp_path, variable, value,
                                                                 message):
    """Read by Dask when the cluster starts (in a child: dask reads its environment once, at
    import): exit 2, one line naming the variable, and no sweep folder."""
    fmu = runs / "artifacts" / "RailVehicle.fmu"
    out = tmp_path / "s"
    env = {**os.environ, "TMPDIR": str(tmp_path), variable: value}
    done = subprocess.run([sys.executable, "-m", "railride", "sweep", "--out", str(out),
                           "--speeds", "100", "--duration-s", "5", "--workers", "1", "--fmu",
                           str(fmu)], env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr
    assert done.stderr.startswith("railride sweep: error: Dask cannot start with the "
                                  f"configuration of the environment ({variable}={value!r}")
    assert message in done.stderr and not out.exists()


def test_issue20_a_profile_in_mm_under_an_m_header_is_warned_about(tmp_path, capsys):
    """Levels of +-1.5 'm' (mm read as m): D1 is 1.06 m, beyond any track's (25 mm), and the
    warning names mm; the same profile in mm, and a rough but real one in m, are not warned
    about. (Before: D1 = 1.06 m without a word.)"""
    # a 15.7 m sine of amplitude a: D1 = a / sqrt 2
    cases = {"mm_as_m.csv": ("level [m]", 1.5, True), "mm.csv": ("level [mm]", 1.5, False),
             "rough.csv": ("level [m]", 0.03, False)}
    for name, (header, amplitude, warned) in cases.items():
        profile = _profile_csv(tmp_path / name, header, amplitude)
        code, out, err = _run(capsys, ["track", "analyse", profile, "--plot",
                                       tmp_path / f"{name}.png"])
        assert code == 0, err
        warnings = [line for line in err.splitlines() if "warning" in line]
        if warned:
            assert warnings == [
                f"railride track analyse: warning: {profile} (column 'level'): the level's "
                f"standard deviation in D1 (3-25 m) is 1.06 m, beyond any track's (at most 25 "
                f"mm); the levels are likely in mm (D1 1.06 mm): state the unit in the header or "
                f"give --profile-unit mm"], err
        else:
            assert warnings == [], err
