"""Output paths: inputs never overwritten, folders checked up front, files written atomically;
and the one-line errors and exit codes of :func:`railride.cli.main`."""

import importlib
import os
import signal
import subprocess
import sys
import threading
import time
import types

import pytest

from railride import cli
from railride.errors import Interrupted, RunError, UserError
from railride.files import (
    FIGURE_SUFFIXES,
    MCAP_MAGIC,
    atomic_output,
    check_input_file,
    check_output_dir,
    check_output_file,
    same_file,
    save_figure,
    write_text,
)
from railride.interrupts import interrupt_on_signals, stop_on_signals
from railride.limits import check_memory, memory_limit_bytes
from railride_model.parameters import ParameterError


def test_same_file_by_resolved_path_and_by_identity(tmp_path):
    a = tmp_path / "a.mcap"
    a.write_bytes(b"x")
    os.link(a, tmp_path / "hard.mcap")
    (tmp_path / "soft.mcap").symlink_to(a)
    assert same_file(a, tmp_path / "sub" / ".." / "a.mcap")
    assert same_file(a, tmp_path / "hard.mcap")
    assert same_file(a, tmp_path / "soft.mcap")
    assert not same_file(a, tmp_path / "b.mcap")


def test_an_output_that_is_an_input_is_refused(tmp_path):
    log = tmp_path / "log.mcap"
    log.write_bytes(MCAP_MAGIC)
    os.link(log, tmp_path / "alias.csv")
    with pytest.raises(UserError, match="--csv .* is the log; an output must not overwrite an input"):
        check_output_file(tmp_path / "alias.csv", "--csv", inputs=[("log", log)])
    with pytest.raises(UserError, match="would overwrite the log .* with its log.mcap"):
        check_output_dir(tmp_path, "--out", inputs=[("log", log)], names=["log.mcap"])


def test_logs_and_archives_are_only_replaced_by_their_own_kind(tmp_path):
    log = tmp_path / "old.mcap"
    log.write_bytes(MCAP_MAGIC + b"rest")
    fmu = tmp_path / "v.fmu"
    fmu.write_bytes(b"PK\x03\x04rest")
    with pytest.raises(UserError, match="exists and is an MCAP log; refusing to overwrite"):
        check_output_file(log, "--csv")
    with pytest.raises(UserError, match="exists and is a zip archive"):
        check_output_file(fmu, "--out", kind="mcap")
    assert check_output_file(log, "--out", kind="mcap") == log
    assert check_output_file(fmu, "--out", kind="zip") == fmu


def test_folders_files_and_suffixes(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(UserError, match="is a folder; give a file name"):
        check_output_file(tmp_path, "--csv")
    with pytest.raises(UserError, match=r"cannot be created: .*file is a file, not a folder"):
        check_output_file(tmp_path / "file" / "x.csv", "--csv")
    with pytest.raises(UserError, match="is a file; give a folder"):
        check_output_dir(tmp_path / "file", "--out")
    with pytest.raises(UserError, match=r"must end in .png or .pdf or .svg"):
        check_output_file(tmp_path / "x.txt", "--plot", suffixes=(".png", ".pdf", ".svg"))
    # a missing folder is fine: it is created when the output is written
    assert check_output_file(tmp_path / "new" / "deeper" / "x.csv", "--csv")
    with pytest.raises(UserError, match="does not exist"):
        check_input_file(tmp_path / "missing.mcap", "LOG.mcap")
    with pytest.raises(UserError, match="is a folder; give a file"):
        check_input_file(tmp_path, "LOG.mcap")


def test_unwritable_folder_is_refused_up_front():
    # /proc cannot hold new files, whoever runs the tests (root ignores permission bits)
    with pytest.raises(UserError, match="cannot be written: folder /proc is not writable"):
        check_output_file("/proc/x.csv", "--csv")


def test_atomic_output_leaves_the_old_file_and_no_temporary_on_failure(tmp_path):
    target = tmp_path / "table.csv"
    target.write_text("old\n")
    with pytest.raises(KeyboardInterrupt):
        with atomic_output(target) as temporary:
            assert temporary.parent == tmp_path and temporary.suffix == ".csv"
            temporary.write_text("half")
            raise KeyboardInterrupt
    assert target.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table.csv"]
    write_text(target, "new\n")
    assert target.read_text() == "new\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table.csv"]
    # the mode of a plain open(..., "w"), not mkstemp's 0600
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask


def test_a_failed_write_names_the_file(tmp_path):
    target = tmp_path / "summary.md"
    with pytest.raises(RunError, match=r"cannot write .*summary.md: No space left on device"):
        with atomic_output(target):
            raise OSError(28, "No space left on device")
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("suffix", FIGURE_SUFFIXES)
def test_a_figure_saved_twice_is_the_same_bytes(tmp_path, monkeypatch, suffix):
    """A day apart (SOURCE_DATE_EPOCH is the clock matplotlib reads), in a fresh random state:
    no date and no random id in the file."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(3, 2))
    ax.plot([0, 1, 2], [1, 0, 2], label="Wz")
    ax.set(title="a figure", xlabel="t [s]")
    ax.legend()
    renders = []
    for epoch in ("0", "86400"):
        monkeypatch.setenv("SOURCE_DATE_EPOCH", epoch)
        renders.append(save_figure(fig, tmp_path / f"figure{epoch}{suffix}").read_bytes())
    plt.close(fig)
    assert renders[0] == renders[1]


def test_memory_estimate_is_refused_with_the_estimate_and_the_limit():
    check_memory(1e6, "a small grid")
    with pytest.raises(UserError, match=r"the grid needs about 1.0 TiB of memory; the limit is "
                                        r"[\d.]+ GiB .*: use fewer speeds"):
        check_memory(2**40, "the grid", "use fewer speeds")
    assert 0 < memory_limit_bytes() <= 8 * 2**30


def test_signals_raise_interrupted_or_set_the_stop_event():
    with interrupt_on_signals():
        with pytest.raises(Interrupted, match="interrupted by SIGTERM"):
            os.kill(os.getpid(), signal.SIGTERM)
            signal.sigtimedwait([], 0.5)  # let the handler run
        with stop_on_signals() as stop:
            os.kill(os.getpid(), signal.SIGINT)
            signal.sigtimedwait([], 0.5)
        assert stop.is_set() and stop.reason == "interrupted by SIGINT"
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


def test_a_signal_while_the_stop_is_waited_on_sets_it_without_a_deadlock():
    """A signal that arrives while the main thread is inside the stop event's own bookkeeping
    (``Event.wait`` holds the event's lock for a few instructions, about a thousand times a
    second in a paced --live run) marks the stop and wakes the wait. A handler that called
    ``Event.set`` waited there for a lock its own thread held: the process hung for ever (one
    Ctrl-C in many). Run in a child, so that such a hang fails the test after 60 s instead of
    holding the suite; the lock taken is CPython's ``Event._cond``, what ``wait`` takes."""
    code = """
import os, signal
from railride.interrupts import stop_on_signals
with stop_on_signals() as stop:
    with stop._cond:  # where the main thread is for a moment of every wait()
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(1000):  # the handler runs between these instructions
            pass
    assert stop.wait(5.0) and stop.is_set(), "the stop was not set"
    assert stop.reason == "interrupted by SIGINT"
print("ok")
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0 and done.stdout == "ok\n", done.stderr


def test_a_stop_event_waits_for_its_timeout_or_its_set():
    """The stop's wait looks at a signal's mark in slices: it still returns False after its
    timeout when nothing stops it, and True at once after a plain ``set``."""
    from railride.interrupts import SignalStop

    stop = SignalStop()
    t0 = time.monotonic()
    assert stop.wait(0.12) is False and not stop.is_set()
    assert time.monotonic() - t0 >= 0.12  # the whole timeout, not one slice of it
    threading.Timer(0.05, stop.set).start()
    assert stop.wait(10.0) is True and stop.is_set() and stop.reason == (
        "interrupted by a stop request")


def _command(error):
    def run(args):
        raise error
    return types.SimpleNamespace(__doc__="A command that fails.\n", add_arguments=lambda p: None,
                                 run=run)


@pytest.mark.parametrize("error, code, line", [
    (UserError("--x must be positive [s]; got -1"), 2,
     "railride fail: error: --x must be positive [s]; got -1"),
    (ParameterError("speed", -1.0, "m/s", "positive"), 2,
     "railride fail: error: speed must be positive [m/s]; got -1.0"),
    (RunError("the run stopped"), 1, "railride fail: error: the run stopped"),
    (Interrupted("interrupted by SIGTERM; log finished"), 130,
     "railride fail: interrupted by SIGTERM; log finished"),
    (KeyboardInterrupt(), 130, "railride fail: interrupted by SIGINT"),
    (FileNotFoundError(2, "No such file or directory", "x.mcap"), 2,
     "railride fail: error: x.mcap: No such file or directory"),
    (OSError(28, "No space left on device"), 1, "railride fail: error: No space left on device"),
    (MemoryError(), 1, "railride fail: error: out of memory"),
    (ZeroDivisionError("division by zero"), 1,
     "railride fail: internal error: ZeroDivisionError: division by zero (--debug shows the "
     "traceback)"),
])
def test_main_ends_every_failure_with_one_line_and_its_exit_code(monkeypatch, capsys, error,
                                                                code, line):
    monkeypatch.setattr(cli, "COMMANDS", {"fail": "fake"})
    monkeypatch.setattr(cli.importlib, "import_module", lambda name: _command(error))
    assert cli.main(["fail"]) == code
    out, err = capsys.readouterr()
    assert err == line + "\n" and out == ""
    assert cli.main(["fail", "--debug"]) == code
    err = capsys.readouterr().err
    assert err.startswith("Traceback (most recent call last):") and err.endswith(line + "\n")


def test_a_signal_during_the_imports_ends_main_with_one_line(capsys):
    """The entry point keeps a signal that arrives before main() runs; main raises it first."""
    from railride.interrupts import defer_signals_until_main

    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        defer_signals_until_main()
        os.kill(os.getpid(), signal.SIGTERM)
        signal.sigtimedwait([], 0.2)
        assert cli.main(["reference", "--speed-kmh", "160"]) == 130
    finally:
        for s, h in saved.items():
            signal.signal(s, h)
    out, err = capsys.readouterr()
    assert (out, err) == ("", "railride reference: interrupted by SIGTERM\n")


def test_a_signal_while_main_imports_the_command_is_not_lost(monkeypatch, capsys):
    """main imports the command's module with signals kept: an interrupt that arrives there
    ends the command before it starts even if the library being imported swallows every
    exception (a bare ``except:``, as some do), where it would have been lost and the
    command run to its end (seen once: a SIGTERMed ``reference`` that went on computing)."""
    real_import = importlib.import_module

    def import_module(name, *args):
        try:
            os.kill(os.getpid(), signal.SIGTERM)  # Python runs the handler as kill returns
        except BaseException:  # noqa: BLE001 - the library's bare except
            pass
        return real_import(name, *args)

    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    monkeypatch.setattr(importlib, "import_module", import_module)
    assert cli.main(["reference", "--speed-kmh", "160"]) == 130
    assert {s: signal.getsignal(s) for s in saved} == saved
    out, err = capsys.readouterr()
    assert (out, err) == ("", "railride reference: interrupted by SIGTERM\n")
