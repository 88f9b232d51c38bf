"""How every command honours SIGINT and SIGTERM.

Two modes, both used from the main thread:

* :func:`interrupt_on_signals` (installed by :func:`railride.cli.main` around every command):
  SIGINT and SIGTERM raise :class:`~railride.errors.Interrupted`, a ``KeyboardInterrupt``,
  at the next Python instruction, so ``with`` blocks and ``finally`` clauses finish files and
  remove temporary ones on the way out, and the command exits 130 with one line.
* :func:`stop_on_signals`, around code that must not be interrupted at an arbitrary point: a
  loop that calls into an FMU (an exception raised inside the FMU's own Python code would turn
  into a fatal FMU status) or that must finish a file. In the block a signal only sets the
  yielded event; the loop polls it between steps and ends cleanly, and the caller then raises
  :class:`~railride.errors.Interrupted` saying what it kept.

Between the start of the process and :func:`railride.cli.main` (the imports take most of a
second), :func:`defer_signals_until_main` keeps a signal for main to raise as soon as it runs,
so that an early Ctrl-C also ends with one line and 130 rather than a traceback from an import;
main itself imports the command's module under :func:`keep_signals` and raises what was kept
before the command starts.

A long computation outside an FMU needs nothing: Python checks for signals between
instructions, so it is interrupted within a fraction of a second as long as no single numpy
call runs longer (the commands bound their arrays up front, see :mod:`railride.limits`).
"""

from __future__ import annotations

import signal
import threading
import time
from contextlib import contextmanager
from typing import Iterator

from railride.errors import Interrupted

SIGNALS = (signal.SIGINT, signal.SIGTERM)


#: signals that arrived before main() took over (see defer_signals_until_main)
_EARLY: list[int] = []


def _keep_early(signum, _frame) -> None:
    _EARLY.append(signum)


def defer_signals_until_main() -> None:
    """Keep SIGINT and SIGTERM until main runs (for the entry point, before its imports);
    main raises what was kept with :func:`raise_deferred`."""
    for s in SIGNALS:
        signal.signal(s, _keep_early)


@contextmanager
def _handled_by(handler) -> Iterator[None]:
    """While in the block, SIGINT and SIGTERM go to ``handler``; the previous handlers after it.
    Outside the main thread, where no handler can be installed, nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, handler) for s in SIGNALS}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


@contextmanager
def keep_signals() -> Iterator[None]:
    """While in the block, SIGINT and SIGTERM are kept for :func:`raise_deferred` (main imports
    the command's module in such a block: a library that swallows every exception in its
    import, with a bare ``except:``, would otherwise lose an interrupt raised there)."""
    with _handled_by(_keep_early):
        yield


def raise_deferred() -> None:
    """Raise :class:`Interrupted` for a signal kept by :func:`defer_signals_until_main`."""
    if _EARLY:
        raise Interrupted(f"interrupted by {signal.Signals(_EARLY.pop()).name}")


@contextmanager
def interrupt_on_signals() -> Iterator[None]:
    """While in the block, SIGINT and SIGTERM raise :class:`Interrupted` ("interrupted by ...")."""

    def handler(signum, _frame):
        raise Interrupted(f"interrupted by {signal.Signals(signum).name}")

    with _handled_by(handler):
        yield


class SignalStop(threading.Event):
    """A stop event that remembers the signal that set it.

    A signal only marks it (:meth:`mark`), taking no lock: a handler runs in the main thread
    between two of its instructions, and ``Event.set`` takes the event's lock, which the main
    thread holds for a few instructions of every ``wait``; a signal arriving then left the
    process waiting for itself for ever (a paced ``--live`` run waits on its stop about a
    thousand times a second: one Ctrl-C in many hung). :meth:`is_set` reads the mark, and
    :meth:`wait` looks at it every :attr:`POLL_S`.
    """

    signal_name: str | None = None
    #: longest a wait goes without looking at a signal's mark [s]
    POLL_S = 0.05

    def mark(self, signum: int) -> None:
        """What a signal handler does: note the signal, take no lock."""
        self.signal_name = signal.Signals(signum).name

    def is_set(self) -> bool:
        return self.signal_name is not None or super().is_set()

    def wait(self, timeout: float | None = None) -> bool:
        deadline = None if timeout is None else time.monotonic() + timeout
        while not self.is_set():
            left = self.POLL_S if deadline is None else min(self.POLL_S,
                                                            deadline - time.monotonic())
            if left <= 0:
                return False
            super().wait(left)
        return True

    @property
    def reason(self) -> str:
        """"interrupted by SIGINT", or by a stop request when no signal set it."""
        return f"interrupted by {self.signal_name or 'a stop request'}"


@contextmanager
def stop_on_signals(stop: SignalStop | None = None) -> Iterator[SignalStop]:
    """While in the block, SIGINT and SIGTERM set the yielded event instead of raising.

    Outside the main thread (a Dask worker thread) no handler can be installed and the event
    is only set by whoever holds it.
    """
    stop = SignalStop() if stop is None else stop

    def handler(signum, _frame):
        stop.mark(signum)

    with _handled_by(handler):
        yield stop
