"""Input and output paths of the commands: checked before work starts, written atomically.

Every command checks its paths up front, so a mistake costs no run:

* :func:`check_input_file`: exists, is a file, can be read;
* :func:`check_output_file` / :func:`check_output_dir`: the path is not (and a folder output
  holds no file that is) one of the command's inputs, compared by resolved path and by file
  identity (device and inode, so hard links and symbolic links count); a file output is not a
  folder and a folder output is not a file; an existing MCAP log or zip archive (an FMU) is
  only replaced by an output of its own kind; and the folder it goes to can be written (its
  nearest existing ancestor is a folder in which a file can be created).

Every output other than an MCAP log is written through :func:`atomic_output`: to a temporary
name in the target folder, renamed over the target only once complete, so a failure or an
interrupt never leaves a half-written file, and the temporary file is removed on every way
out. (MCAP logs are crash-safe by construction and stream to their own name: see
:mod:`railride.log.writer`.)
"""

from __future__ import annotations

import errno
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterable, Iterator

from railride.errors import RunError, UserError

MCAP_MAGIC = b"\x89MCAP0\r\n"
ZIP_MAGIC = b"PK\x03\x04"
#: figure formats the commands write (matplotlib picks the format from the suffix)
FIGURE_SUFFIXES = (".png", ".pdf", ".svg")

#: the mode an output gets: what ``open(path, "w")`` would give under this umask
_UMASK = os.umask(0)
os.umask(_UMASK)


def _sniff(path: Path) -> str | None:
    """"mcap" or "zip" for a file that starts like one, else None."""
    try:
        with open(path, "rb") as stream:
            head = stream.read(len(MCAP_MAGIC))
    except OSError:
        return None
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    if head.startswith(ZIP_MAGIC):
        return "zip"
    return None


def same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """Whether two paths name one file: equal once resolved, or the same device and inode."""
    a, b = Path(a), Path(b)
    try:
        if a.resolve() == b.resolve():
            return True
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def _inputs(inputs: Iterable[tuple[str, str | os.PathLike | None]]):
    return [(label, Path(p)) for label, p in inputs if p is not None]


def check_input_file(path: str | os.PathLike, what: str) -> Path:
    """``path`` as a Path if it is a readable file; :class:`UserError` naming ``what`` otherwise."""
    path = Path(path)
    if not path.exists():
        parent = next((p for p in path.parents if p.exists()), None)
        if parent is not None and not parent.is_dir():
            raise UserError(f"{what} {path} cannot exist: {parent} is a file, not a folder")
        raise UserError(f"{what} {path} does not exist")
    if path.is_dir():
        raise UserError(f"{what} {path} is a folder; give a file")
    try:
        with open(path, "rb"):
            pass
    except OSError as exc:
        raise UserError(f"{what} {path} cannot be read: {exc.strerror}") from None
    return path


def _check_writable(folder: Path, what: str, path: Path) -> None:
    """The folder ``path`` goes to exists or can be created, and a file can be made in it."""
    existing = next((p for p in (folder, *folder.parents) if os.path.lexists(p)), None)
    if existing is None:  # pragma: no cover - the root always exists
        raise UserError(f"{what} {path}: no folder of it exists")
    if not existing.is_dir():
        raise UserError(f"{what} {path} cannot be created: {existing} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(dir=existing, prefix=".railride-probe-")
    except OSError as exc:
        raise UserError(f"{what} {path} cannot be written: folder {existing} is not writable "
                        f"({exc.strerror})") from None
    os.close(fd)
    os.unlink(probe)


def check_output_file(path: str | os.PathLike, what: str, *,
                      inputs: Iterable[tuple[str, str | os.PathLike | None]] = (),
                      kind: str | None = None, suffixes: Iterable[str] | None = None) -> Path:
    """Check a file the command will write; ``path`` as a Path.

    Parameters
    ----------
    path
        The output file.
    what
        How the user gave it, for the messages (e.g. ``"--csv"``).
    inputs
        (label, path) of every file the command reads; ``None`` paths are skipped.
    kind
        "mcap" or "zip" when the output is one: an existing file of the other kind is refused.
    suffixes
        Accepted suffixes (lower case, with the dot), e.g. :data:`FIGURE_SUFFIXES`.
    """
    path = Path(path)
    if suffixes is not None:
        suffixes = tuple(suffixes)
        if path.suffix.lower() not in suffixes:
            raise UserError(f"{what} {path} must end in {' or '.join(suffixes)}; its suffix "
                            f"sets the format")
    for label, source in _inputs(inputs):
        if same_file(path, source):
            raise UserError(f"{what} {path} is the {label}; an output must not overwrite an "
                            f"input")
    if path.is_dir():
        raise UserError(f"{what} {path} is a folder; give a file name")
    if path.exists():
        found = _sniff(path)
        if found is not None and found != kind:
            name = "an MCAP log" if found == "mcap" else "a zip archive (an FMU?)"
            raise UserError(f"{what} {path} exists and is {name}; refusing to overwrite it with "
                            f"another kind of file")
    _check_writable(path.parent, what, path)
    return path


def check_output_dir(path: str | os.PathLike, what: str, *,
                     inputs: Iterable[tuple[str, str | os.PathLike | None]] = (),
                     names: Iterable[str] = ()) -> Path:
    """Check a folder the command will write ``names`` into; ``path`` as a Path.

    The folder may exist (its files of those names are replaced) or not (it is created). No
    input may be the folder or one of the files the command writes into it.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UserError(f"{what} {path} is a file; give a folder")
    for label, source in _inputs(inputs):
        if same_file(path, source):
            raise UserError(f"{what} {path} is the {label}; an output must not overwrite an "
                            f"input")
        for name in names:
            if same_file(path / name, source):
                raise UserError(f"{what} {path} would overwrite the {label} {source} with its "
                                f"{name}")
    _check_writable(path, what, path)
    return path


def make_dir(path: str | os.PathLike, what: str) -> Path:
    """Create a folder (and its parents) for output; :class:`UserError` if it cannot be."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise UserError(f"{what} {path} is a file; give a folder") from None
    except OSError as exc:
        raise UserError(f"{what} {path} cannot be created: {exc.strerror}") from None
    return path


@contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path next to ``path``, renamed to it when the block completes.

    The temporary name keeps the suffix (matplotlib and pandas pick the format from it). On
    any exception, an interrupt included, the temporary file is removed and ``path`` is left
    as it was. A write error (full disk, file-size limit) becomes a :class:`RunError` naming
    ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.",
                                suffix=f".tmp{path.suffix}")
    os.close(fd)
    temporary = Path(name)
    try:
        try:
            yield temporary
            os.chmod(temporary, 0o666 & ~_UMASK)
            os.replace(temporary, path)
        except OSError as exc:
            if exc.filename not in (None, str(temporary), str(path)):
                raise
            raise RunError(f"cannot write {path}: {exc.strerror or exc}") from exc
    finally:
        if os.path.lexists(temporary):
            os.unlink(temporary)


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write a text file (UTF-8) atomically; ``path`` as a Path."""
    with atomic_output(path) as temporary:
        temporary.write_text(text, encoding="utf-8")
    return Path(path)


#: metadata left out of a figure so that the same figure gives the same bytes: PDF and SVG
#: carry the time they were written (PNG carries none)
_UNDATED = {".pdf": {"CreationDate": None}, ".svg": {"Date": None}}


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (figures go to files; no screen is needed),
    imported when a command first draws."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write_csv(frame, path: str | os.PathLike, float_format: str | None = "%.6g") -> Path:
    """A pandas DataFrame as CSV without its index, written atomically; floats to 6
    significant digits unless ``float_format`` says otherwise (None: every digit)."""
    path = Path(path)
    with atomic_output(path) as temporary:
        frame.to_csv(temporary, index=False, float_format=float_format)
    return path


def save_figure(fig, path: str | os.PathLike, **kwargs) -> Path:
    """``fig.savefig`` atomically and reproducibly (no creation date; SVG element ids from a
    fixed salt, not a random one); ``path`` as a Path."""
    import matplotlib

    path = Path(path)
    kwargs.setdefault("metadata", _UNDATED.get(path.suffix.lower(), {}))
    with matplotlib.rc_context({"svg.hashsalt": "railride"}), atomic_output(path) as temporary:
        fig.savefig(temporary, **kwargs)
    return path


def is_write_error(exc: OSError) -> bool:
    """Whether an error is the environment refusing a write (full disk, size limit, quota)."""
    return exc.errno in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT, errno.EIO, errno.EROFS)
