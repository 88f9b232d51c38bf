"""Input and output paths of the commands: checked before work starts, written atomically.

Every command checks its paths up front, so a mistake costs no run:

* :func:`check_input_file`: exists, is a regular file (never a FIFO, socket or device, which a
  reader could block on), can be read;
* :func:`check_output_file` / :func:`check_output_dir`: the path is not (and a folder output
  holds no file that is) one of the command's inputs, compared by resolved path and by file
  identity (device and inode, so hard links and symbolic links count); a file output is not a
  folder and a folder output is not a file; an existing output is a regular file (a device
  node, a FIFO or a socket is refused, never replaced nor read); an existing MCAP log or zip
  archive (an FMU) is only replaced by an output of its own kind; no other process is writing
  it (:func:`lock_output`); and the folder it goes to can be written (its nearest existing
  ancestor is a folder in which a file can be created). A loop of symbolic links, as an input
  or an output, is refused in one line naming it.

Every output other than an MCAP log is written through :func:`atomic_output`: to a temporary
name in the target folder, renamed over the target only once complete, so a failure or an
interrupt never leaves a half-written file, and the temporary file is removed on every way
out; two writers of one such file leave the whole file of one of them. Right before the
rename the target is checked again (not a folder, a special file, an MCAP log or a zip
archive), which also covers the files a command writes into a folder under names it does not
list up front. MCAP logs are crash-safe by construction and stream to their own name (see
:mod:`railride.log.writer`); their writer holds :func:`lock_output` on the file for the run,
so that a second writer is refused instead of interleaving its records with the first's.

Paths in messages go through :func:`quote`, so a name with a newline cannot split the line.
"""

from __future__ import annotations

import argparse
import errno
import fcntl
import os
import stat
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


def quote(path: str | os.PathLike) -> str:
    """A path for a one-line message: as it is, or quoted like a Python string (``repr``)
    when it holds a character that is not printable (a newline, a tab, an escape)."""
    text = os.fspath(path)
    if isinstance(text, bytes):
        text = os.fsdecode(text)
    return text if text.isprintable() else repr(text)


#: what a path that is not a regular file or a folder is, by its mode
_SPECIAL_KINDS = ((stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                  (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISSOCK, "a socket"))


def _special_kind(st: os.stat_result) -> str | None:
    """"a FIFO (named pipe)" etc. for a special file, None for a regular file or a folder."""
    return next((kind for test, kind in _SPECIAL_KINDS if test(st.st_mode)), None)


def _stat(path: Path, label: str) -> os.stat_result | None:
    """``os.stat`` of ``path`` (links followed); None if it does not exist (or cannot be
    looked at: the checks after this one say why); a loop of symbolic links is refused."""
    try:
        return os.stat(path)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise UserError(f"{label} is a loop of symbolic links (or lies under one); give a "
                            f"path that leads to a file") from None
        return None


def _refuse_special(st: os.stat_result, label: str, role: str) -> None:
    kind = _special_kind(st)
    if kind is not None:
        raise UserError(f"{label} is {kind}, not a regular file; railride {role} regular files "
                        f"only (give a file name)")


def _sniff(path: Path) -> str | None:
    """"mcap" or "zip" for a regular file that starts like one, else None (never blocks: a
    FIFO or a device is never opened here)."""
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            return None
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
    # os.path.realpath, unlike Path.resolve on Python 3.11, does not raise on a link loop
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except (OSError, ValueError):
        return False


def _inputs(inputs: Iterable[tuple[str, str | os.PathLike | None]]):
    return [(label, Path(p)) for label, p in inputs if p is not None]


def check_input_file(path: str | os.PathLike, what: str) -> Path:
    """``path`` as a Path if it is a readable regular file; :class:`UserError` naming ``what``
    otherwise (a FIFO, a socket or a device is refused without being opened)."""
    path = Path(path)
    label = f"{what} {quote(path)}"
    st = _stat(path, label)
    if st is None:
        parent = next((p for p in path.parents if p.exists()), None)
        if parent is not None and not parent.is_dir():
            raise UserError(f"{label} cannot exist: {quote(parent)} is a file, not a folder")
        raise UserError(f"{label} does not exist")
    if stat.S_ISDIR(st.st_mode):
        raise UserError(f"{label} is a folder; give a file")
    _refuse_special(st, label, "reads")
    try:
        with open(path, "rb"):
            pass
    except OSError as exc:
        raise UserError(f"{label} cannot be read: {exc.strerror}") from None
    return path


def _check_writable(folder: Path, what: str, path: Path) -> None:
    """The folder ``path`` goes to exists or can be created, and a file can be made in it."""
    label = f"{what} {quote(path)}"
    existing = next((p for p in (folder, *folder.parents) if os.path.lexists(p)), None)
    if existing is None:  # pragma: no cover - the root always exists
        raise UserError(f"{label}: no folder of it exists")
    st = _stat(existing, label)
    if st is None or not stat.S_ISDIR(st.st_mode):
        kind = "a file" if st is None else _special_kind(st) or "a file"
        raise UserError(f"{label} cannot be created: {quote(existing)} is {kind}, not a folder")
    try:
        fd, probe = tempfile.mkstemp(dir=existing, prefix=".railride-probe-")
    except OSError as exc:
        raise UserError(f"{label} cannot be written: folder {quote(existing)} is not writable "
                        f"({exc.strerror})") from None
    os.close(fd)
    os.unlink(probe)


def _writer_of(st: os.stat_result) -> int | None:
    """The pid holding a write lock on the file of ``st``, from /proc/locks (Linux), or None."""
    inode = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
    try:
        with open("/proc/locks") as locks:
            for line in locks:
                words = line.split()
                if "->" not in words and len(words) > 5 and words[5] == inode \
                        and words[3] == "WRITE" and words[4].isdigit() and int(words[4]) > 0:
                    return int(words[4])
    except OSError:
        return None
    return None


def _busy(label: str, st: os.stat_result) -> UserError:
    pid = _writer_of(st)
    who = f"another process (pid {pid})" if pid is not None else "another process"
    return UserError(f"{label} is being written by {who}; wait until it is done or write "
                     f"elsewhere")


def _check_not_busy(path: Path, label: str) -> None:
    """Refuse an existing regular file that a writer holds :func:`lock_output` on."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError:
        return  # unreadable: the writer's own open says why
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        raise _busy(label, os.fstat(fd)) from None
    finally:
        os.close(fd)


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
    label = f"{what} {quote(path)}"
    if suffixes is not None:
        suffixes = tuple(suffixes)
        if path.suffix.lower() not in suffixes:
            raise UserError(f"{label} must end in {' or '.join(suffixes)}; its suffix sets the "
                            f"format")
    st = _stat(path, label)
    for source_label, source in _inputs(inputs):
        if same_file(path, source):
            raise UserError(f"{label} is the {source_label}; an output must not overwrite an "
                            f"input")
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise UserError(f"{label} is a folder; give a file name")
        _refuse_special(st, label, "writes")
        found = _sniff(path)
        if found is not None and found != kind:
            name = "an MCAP log" if found == "mcap" else "a zip archive (an FMU?)"
            raise UserError(f"{label} exists and is {name}; refusing to overwrite it with "
                            f"another kind of file")
        _check_not_busy(path, label)
    _check_writable(path.parent, what, path)
    return path


def check_output_dir(path: str | os.PathLike, what: str, *,
                     inputs: Iterable[tuple[str, str | os.PathLike | None]] = (),
                     names: Iterable[str] = ()) -> Path:
    """Check a folder the command will write ``names`` into; ``path`` as a Path.

    The folder may exist (its files of those names are replaced) or not (it is created). No
    input may be the folder or one of the files the command writes into it, and each of those
    files passes :func:`check_output_file` (not a folder, a special file, an MCAP log or a zip
    archive, nor being written).
    """
    path = Path(path)
    label = f"{what} {quote(path)}"
    st = _stat(path, label)
    if st is not None and not stat.S_ISDIR(st.st_mode):
        raise UserError(f"{label} is {_special_kind(st) or 'a file'}; give a folder")
    inputs = _inputs(inputs)
    for source_label, source in inputs:
        if same_file(path, source):
            raise UserError(f"{label} is the {source_label}; an output must not overwrite an "
                            f"input")
        for name in names:
            if same_file(path / name, source):
                raise UserError(f"{label} would overwrite the {source_label} {quote(source)} "
                                f"with its {quote(name)}")
    _check_writable(path, what, path)
    if st is not None:
        for name in names:
            if os.path.lexists(path / name):
                check_output_file(path / name, what, inputs=inputs)
    return path


def lock_output(path: str | os.PathLike) -> int:
    """Open ``path`` for writing in place (created if missing, never truncated here) and hold
    an exclusive ``flock`` on it; the descriptor, whose closing releases the lock.

    The one writer of a file that is written in place (an MCAP log) holds it for the run: a
    second writer is refused (:class:`UserError` naming the file and, from /proc/locks, the
    first writer's pid) before it has truncated anything. The lock belongs to the open file,
    not the process, so it holds however the writer reopens the file, and it goes with the
    process, a killed one included: nothing is left to clean up. A path that is not a regular
    file is refused (opening a FIFO must not block).
    """
    path = Path(path)
    label = quote(path)
    st = _stat(path, label)
    if st is not None:
        _refuse_special(st, label, "writes")
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NONBLOCK | os.O_CLOEXEC, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return fd
    except BlockingIOError:
        error = _busy(label, os.fstat(fd))
    except BaseException:
        os.close(fd)
        raise
    os.close(fd)
    raise error from None


@contextmanager
def hold_output(path: str | os.PathLike) -> Iterator[Path]:
    """:func:`lock_output` on ``path`` for the block, for a writer that replaces the file by
    renaming a complete one over it (``build-fmu``): a second such writer is refused while
    the first works. A file the lock had to create is removed again unless the block put
    something there."""
    path = Path(path)
    existed = os.path.lexists(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = lock_output(path)
    try:
        yield path
    finally:
        try:
            if not existed:
                placeholder = os.fstat(fd)
                current = _stat(path, quote(path))
                if current is not None and os.path.samestat(current, placeholder) \
                        and current.st_size == 0:
                    os.unlink(path)
        finally:
            os.close(fd)


def file_argument(text: str) -> Path:
    """argparse type of a file output: a Path, refusing a name that ends in a slash (a folder,
    which ``Path`` would silently turn into a file of that name)."""
    if text.endswith(("/", os.sep, "/.", "/..")) or text in (".", ".."):
        raise argparse.ArgumentTypeError(f"{quote(text)} names a folder; give a file name")
    return Path(text)


def _check_replaceable(path: Path) -> None:
    """Right before a rename over ``path``: refuse a folder, a special file, an MCAP log or a
    zip archive there (an output written by name that no check up front covered)."""
    label = quote(path)
    st = _stat(path, label)
    if st is None:
        return
    if stat.S_ISDIR(st.st_mode):
        raise UserError(f"{label} is a folder; refusing to replace it with a file")
    _refuse_special(st, label, "writes")
    found = _sniff(path)
    if found is not None:
        name = "an MCAP log" if found == "mcap" else "a zip archive (an FMU?)"
        raise UserError(f"{label} exists and is {name}; refusing to overwrite it with another "
                        f"kind of file")


def make_dir(path: str | os.PathLike, what: str) -> Path:
    """Create a folder (and its parents) for output; :class:`UserError` if it cannot be."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise UserError(f"{what} {quote(path)} is a file; give a folder") from None
    except OSError as exc:
        raise UserError(f"{what} {quote(path)} cannot be created: {exc.strerror}") from None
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
            _check_replaceable(path)
            os.replace(temporary, path)
        except OSError as exc:
            if exc.filename not in (None, str(temporary), str(path)):
                raise
            raise RunError(f"cannot write {quote(path)}: {exc.strerror or exc}") from exc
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
