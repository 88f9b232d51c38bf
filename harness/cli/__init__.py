"""railride: ride quality of a railway vehicle FMU, from simulation to Sperling Wz.

Each subcommand lives in its own module, which provides ``add_arguments(parser)``
and ``run(args) -> int``; its docstring's first line is the help text. Only the
module of the subcommand being run is imported (the others bring fmpy, scipy,
matplotlib or dask.distributed, seconds of start-up together).

:func:`main` ends every command with an exit code and, when it fails, one line on
stderr (``railride CMD: error: ...``), never a traceback (``--debug`` shows one):
a :class:`~railride.errors.UserError` or a model parameter error is bad input
(exit 2), a :class:`~railride.errors.RunError` a failed run (exit 1), SIGINT or
SIGTERM an interrupt (exit 130; see :mod:`railride.interrupts`). An error of the
environment (a path that cannot be read or written, a full disk) is reported with
the path: exit 2 for a path the user gave, 1 for a write that failed during the
run; a write to stdout that fails (a full disk under a redirection) says so, naming
stdout. Anything else is a bug, reported in one line with its type (exit 1). The line
stays one line: paths are quoted where they hold control characters
(:func:`railride.files.quote`), and any control character left in a message is escaped.
"""

from __future__ import annotations

import argparse
import atexit
import errno
import importlib
import os
import re
import sys
import traceback

from railride.errors import RunError, UserError
from railride.files import is_write_error, quote
from railride.interrupts import interrupt_on_signals, keep_signals, raise_deferred
from railride_model.parameters import ParameterError

#: subcommand name -> module implementing it
COMMANDS = {
    "bench": "railride.cli.bench",
    "build-fmu": "railride.cli.build_fmu",
    "build-ssp": "railride.cli.build_ssp",
    "convert": "railride.cli.convert",
    "cosim": "railride.cli.cosim",
    "demo": "railride.cli.demo",
    "merge-logs": "railride.cli.merge_logs",
    "paper": "railride.cli.paper",
    "reference": "railride.cli.reference",
    "simulate": "railride.cli.simulate",
    "study": "railride.cli.study",
    "sweep": "railride.cli.sweep",
    "track": "railride.cli.track",
    "validate": "railride.cli.validate",
    "wz": "railride.cli.wz",
}


DEBUG_HELP = "on an error, also print the Python traceback"


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (argparse already exits 2 on bad usage).

    A value that starts with a minus and a digit or a point is a value, not an option:
    ``--speeds -5,160``, ``--track-a -1e-7`` and ``--zeta-secondary -0.1`` reach the
    command, which says what is wrong with them (no railride option looks like a number).
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(\.?\d|inf|nan)", re.IGNORECASE)

    def error(self, message):  # noqa: D102 - argparse API
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; with ``command``, only that subcommand's module is imported."""
    parser = _Parser(prog="railride", description=__doc__.splitlines()[0])
    from railride import __version__

    parser.add_argument("--version", action="version", version=f"railride {__version__}")
    parser.add_argument("--debug", action="store_true", help=DEBUG_HELP)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, module_name in COMMANDS.items():
        if command not in (None, name):
            sub.add_parser(name)
            continue
        module = importlib.import_module(module_name)
        summary = (module.__doc__ or "").strip().splitlines()[0]
        p = sub.add_parser(name, help=summary, description=module.__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(p)
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=DEBUG_HELP)
        p.set_defaults(_run=module.run)
    return parser


#: errno values of a path the user gave that cannot be used (exit 2); others are run failures
_PATH_ERRORS = {errno.ENOENT, errno.ENOTDIR, errno.EISDIR, errno.EACCES, errno.EPERM,
                errno.EEXIST, errno.ENAMETOOLONG, errno.ELOOP, errno.EROFS}


def describe_os_error(exc: OSError) -> str:
    """One line for an error of the environment: what failed, on which path."""
    text = exc.strerror or str(exc)
    if exc.filename is not None:
        text = f"{quote(exc.filename)}: {text}"
    if getattr(exc, "filename2", None) is not None:
        text += f" ({quote(exc.filename2)})"
    return text


#: characters that would break the one line of a message (C0 and C1 controls, line and
#: paragraph separators), escaped as Python writes them in a string
_CONTROL = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029]")


def _one_line(text: str) -> str:
    return _CONTROL.sub(lambda m: repr(m.group())[1:-1], text)


class _Stdout:
    """``sys.stdout`` for the duration of a command: a write that the environment refuses
    (full disk, file-size limit) becomes a :class:`RunError` naming stdout, and what is still
    buffered is dropped, so that the interpreter's last flush does not fail a second time."""

    def __init__(self, stream):
        self._stream = stream

    def _failed(self, exc: OSError) -> RunError:
        try:
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, self._stream.fileno())
            os.close(null)
        except (OSError, ValueError, AttributeError):  # not a file descriptor (captured)
            pass
        return RunError(f"cannot write stdout: {exc.strerror or exc}")

    def write(self, text):
        try:
            return self._stream.write(text)
        except OSError as exc:
            if not is_write_error(exc):
                raise
            raise self._failed(exc) from exc

    def flush(self):
        try:
            return self._stream.flush()
        except OSError as exc:
            if not is_write_error(exc):
                raise
            raise self._failed(exc) from exc

    def __getattr__(self, name):
        return getattr(self._stream, name)


def main(argv: list[str] | None = None) -> int:
    """Run one command; its exit code (see the module docstring)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    debug = "--debug" in argv
    # the first word that is not an option names the subcommand
    command = next((a for a in argv if not a.startswith("-")), None)
    name = f"railride {command}" if command in COMMANDS else "railride"

    def fail(kind: str, message: object, code: int) -> int:
        if debug:
            traceback.print_exc()
        print(_one_line(f"{name}: {kind}{message}"), file=sys.stderr)
        return code

    stdout = sys.stdout
    sys.stdout = _Stdout(stdout)
    try:
        with keep_signals():
            parser = build_parser(command if command in COMMANDS else None)
            args = parser.parse_args(argv)
        with interrupt_on_signals():
            raise_deferred()
            code = int(args._run(args) or 0)
            sys.stdout.flush()
            return code
    except (UserError, ParameterError) as exc:
        return fail("error: ", exc, 2)
    except RunError as exc:
        return fail("error: ", exc, 1)
    except KeyboardInterrupt as exc:
        return fail("", str(exc) or "interrupted by SIGINT", 130)
    except BrokenPipeError:
        # the reader of stdout went away (railride reference | head): nothing left to say
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except OSError as exc:
        return fail("error: ", describe_os_error(exc), 2 if exc.errno in _PATH_ERRORS else 1)
    except MemoryError:
        return fail("error: ", "out of memory", 1)
    except Exception as exc:  # noqa: BLE001 - a bug: one line, the traceback on --debug
        return fail("internal error: ", f"{type(exc).__name__}: {exc} (--debug shows the "
                    f"traceback)", 1)
    finally:
        sys.stdout = stdout


def leave(code: int) -> None:
    """Exit the process with ``code``, safely also after an FMU on pythonfmu's binary was loaded.

    The FMUs railride builds carry their own native bridge, whose exit is clean. An FMU on
    pythonfmu 0.7's prebuilt binary (built where no C compiler was found, or someone else's)
    cannot be unloaded and its finaliser reads a static object that the C++ exit handlers have
    already destroyed, which now and then aborts the process after the job is done (SIGABRT
    instead of the exit code). When such a binary is mapped, the Python exit functions run here
    and the process then leaves without the C-level exit handlers; every file a job wrote is
    closed by then.
    """
    from railride.fmi.bridge import foreign_fmu_binary_loaded

    if foreign_fmu_binary_loaded():
        atexit._run_exitfuncs()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


def console() -> None:
    """Entry point of the ``railride`` script: :func:`main`, then :func:`leave` with its code."""
    leave(main())

