"""The master loop's steps in C: ``steps.c``, compiled once per process where a C compiler is
found, with the bridge's compiler and flags (:func:`.bridge.find_compiler`).

:class:`~.runner.FmuRunner` takes its steps through :func:`load` in chunks, one call per chunk
instead of two or three ctypes calls per step (each about half a microsecond, more than the
FMU's own step); where no compiler is found, it takes them one by one in Python. Both call the
FMU's functions with the same arguments, so the samples are the same.
"""

from __future__ import annotations

import atexit
import os
import shutil
import subprocess
import tempfile
import threading
from ctypes import CDLL, POINTER, c_double, c_int, c_long, c_size_t, c_uint, c_void_p
from pathlib import Path

from .bridge import _CFLAGS, _fmi_headers, find_compiler

SOURCE = Path(__file__).resolve().with_name("steps.c")

_lock = threading.Lock()
_loaded: list = []  # [the function, or None where it cannot be built]


def _build():
    compiler = find_compiler()
    if compiler is None:
        return None
    folder = tempfile.mkdtemp(prefix="railride_steps_")
    atexit.register(shutil.rmtree, folder, True)
    target = Path(folder) / "railride_steps.so"
    command = [*compiler.split(), *_CFLAGS, "-shared", "-fPIC", f"-I{_fmi_headers()}", "-o",
               str(target), str(SOURCE)]
    done = subprocess.run(command, cwd=folder, capture_output=True, text=True,
                          env={**os.environ, "TMPDIR": folder})
    if done.returncode != 0:
        return None
    function = CDLL(str(target)).railride_steps
    double_p, refs_p = POINTER(c_double), POINTER(c_uint)
    function.argtypes = [c_void_p, c_void_p, c_void_p, c_void_p, c_long, c_int, c_double,
                         refs_p, c_size_t, double_p, refs_p, c_size_t, double_p,
                         POINTER(c_int), POINTER(c_int)]
    function.restype = c_int
    return function


def load():
    """``railride_steps`` of steps.c (its arguments there), or None without a C compiler."""
    with _lock:
        if not _loaded:
            _loaded.append(_build())
        return _loaded[0]
