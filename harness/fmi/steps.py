"""The master loop's steps in C: ``steps.c``, compiled where a C compiler is found, with the
bridge's compiler and flags (:func:`.bridge.find_compiler`), once per machine: the library is kept
in the user's cache folder (``$XDG_CACHE_HOME/railride``, else ``~/.cache/railride``) under a
name made of the hash of its source, compiler and flags, since compiling it costs about 0.3 s,
which every command would otherwise pay. Where that folder cannot be written it is compiled into
a temporary folder of the process; where the library cannot be loaded either (a cache or temporary
folder mounted noexec), the steps are taken in Python.

:class:`~.runner.FmuRunner` takes its steps through :func:`load` in chunks, one call per chunk
instead of two or three ctypes calls per step (each about half a microsecond, more than the
FMU's own step); where no compiler is found, it takes them one by one in Python. Both call the
FMU's functions with the same arguments, so the samples are the same.
"""

from __future__ import annotations

import atexit
import hashlib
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


def _cache_folder() -> Path:
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "railride"


def _compile(compiler: str, folder: Path, target: Path) -> bool:
    command = [*compiler.split(), *_CFLAGS, "-shared", "-fPIC", f"-I{_fmi_headers()}", "-o",
               str(target), str(SOURCE)]
    try:
        done = subprocess.run(command, cwd=folder, capture_output=True, text=True,
                              env={**os.environ, "TMPDIR": str(folder)})
    except OSError:
        return False
    return done.returncode == 0


def _cached(compiler: str) -> Path | None:
    """The library in the cache folder, compiled there first if it is not (None if the folder
    cannot be written): built under a name of this process's, then renamed, so that two
    processes never load a half-written file."""
    key = hashlib.sha256(b"\0".join([SOURCE.read_bytes(), compiler.encode(),
                                      " ".join(_CFLAGS).encode(),
                                      str(_fmi_headers()).encode()])).hexdigest()[:16]
    folder = _cache_folder()
    target = folder / f"railride_steps-{key}.so"
    if target.is_file():
        return target
    try:
        folder.mkdir(parents=True, exist_ok=True)
        scratch = Path(tempfile.mkdtemp(prefix=".railride_steps_", dir=folder))
    except OSError:
        return None
    try:
        built = scratch / target.name
        if not _compile(compiler, scratch, built):
            return None
        os.replace(built, target)
        return target
    except OSError:
        return None
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _temporary(compiler: str) -> Path | None:
    folder = Path(tempfile.mkdtemp(prefix="railride_steps_"))
    atexit.register(shutil.rmtree, folder, True)
    target = folder / "railride_steps.so"
    return target if _compile(compiler, folder, target) else None


def _build():
    compiler = find_compiler()
    if compiler is None:
        return None
    function = None
    for make in (_cached, _temporary):
        target = make(compiler)
        if target is None:
            continue
        try:
            function = CDLL(str(target)).railride_steps
            break
        except OSError:  # a folder mounted noexec
            continue
    if function is None:
        return None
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
