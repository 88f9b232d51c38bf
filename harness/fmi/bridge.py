"""The native bridge built into a pythonfmu FMU, and the reproducible packing of the FMU.

:func:`build_with_bridge` runs pythonfmu's builder on a slave script, then repacks its FMU:

- ``binaries/linux64/<model>.so`` (the library a host loads) and ``<model>_runtime`` (the
  process the model runs in) compiled from ``fmu_src/railride_bridge`` with the system C
  compiler (``$CC``, else ``cc`` or ``gcc``), replacing pythonfmu's binary; with no compiler
  (or no Python headers) pythonfmu's binary stays, with a warning saying what that costs;
- the bridge's package as ``resources/railride_bridge_<hash>/`` and ``resources/bridge.txt``,
  which tells the runtime which Python to start: the FMU's own (``runtime="bundled"``, the
  default: :mod:`.runtime` puts a Python with the packages the model imports into
  ``resources/python/``) or the building machine's (``runtime="machine"``: its libpython,
  ``sys.base_prefix``, standard library and site directories, by absolute path);
- ``modelDescription.xml`` with a GUID derived from the sources and without pythonfmu's build
  time, and a zip with fixed order, times and permissions: the same sources in the same
  environment give the same bytes.

The design of the bridge and its protocol with the slave are documented in
``fmu_src/railride_bridge/__init__.py``.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import re
import shutil
import site
import subprocess
import sys
import sysconfig
import tempfile
import uuid
import zipfile
from ctypes import CDLL
from pathlib import Path
from typing import Callable, Iterable

# found, not imported: the package imports numpy, and railride.cli.leave needs this module
BRIDGE_DIR = Path(importlib.util.find_spec("railride_bridge").origin).resolve().parent
BRIDGE_SOURCES = ("__init__.py", "bridge.py", "server.py", "bridge.h", "loader.c", "runtime.c")
#: where the model's Python comes from: the FMU's own, or the building machine's
RUNTIMES = ("bundled", "machine")
PLATFORM = "linux64"
_CFLAGS = ("-O2", "-fvisibility=hidden", "-std=gnu11", "-Wall")
#: the bridge's binaries by the suffix of their name: (source, flags, whether it includes
#: Python.h, libraries); the runtime includes Python.h for PyConfig's layout and loads
#: libpython with dlopen, so neither binary links Python
_TARGETS = {".so": ("loader.c", ("-shared", "-fPIC"), False, ()),
            "_runtime": ("runtime.c", ("-fPIE", "-pie"), True, ("-ldl",))}
_GUID_NAMESPACE = uuid.uuid5(uuid.NAMESPACE_URL, "railride FMU")
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)

Warn = Callable[[str], None]


def print_warning(message: str) -> None:
    """The default ``warn``: one line on stderr."""
    print(f"railride: warning: {message}", file=sys.stderr)


def bridge_hash() -> str:
    """Hash of the bridge's sources and compiler flags (12 hex digits)."""
    digest = hashlib.sha256()
    for name in BRIDGE_SOURCES:
        digest.update(name.encode() + b"\0" + (BRIDGE_DIR / name).read_bytes() + b"\0")
    digest.update(repr((_CFLAGS, _TARGETS)).encode())
    return digest.hexdigest()[:12]


def find_compiler() -> str | None:
    """The C compiler the build uses: ``$CC``, else ``cc``, else ``gcc``; None if there is none."""
    for candidate in (os.environ.get("CC"), "cc", "gcc"):
        if candidate and shutil.which(candidate.split()[0]):
            return candidate
    return None


def _fmi_headers() -> Path:
    import fmpy

    return Path(fmpy.__file__).parent / "c-code"


def _compile(compiler: str, out_dir: Path, model_identifier: str) -> list[Path]:
    """Compile loader and runtime into ``out_dir``; raises RuntimeError with the reason."""
    include = Path(sysconfig.get_paths()["include"])
    if not (include / "Python.h").exists():
        raise RuntimeError(f"no Python headers (Python.h) in {include}; install the Python "
                           "development package")
    with tempfile.TemporaryDirectory(prefix="railride_bridge_") as tmp:
        for name in BRIDGE_SOURCES[3:]:
            shutil.copy(BRIDGE_DIR / name, Path(tmp) / name)
        built = []
        for suffix, (source, kind, python_headers, libs) in _TARGETS.items():
            target = model_identifier + suffix
            includes = [f"-I{include}"] if python_headers else []
            # relative names in a scratch folder: no path of this machine ends up in the binary
            command = [*compiler.split(), *_CFLAGS, *kind, f"-frandom-seed={target}",
                       f"-I{_fmi_headers()}", *includes, "-o", target, source, *libs]
            # the compiler's own temporary files go into the scratch folder too, so that an
            # interrupted build leaves none behind
            done = subprocess.run(command, cwd=tmp, capture_output=True, text=True,
                                  env={**os.environ, "TMPDIR": tmp})
            if done.returncode != 0:
                raise RuntimeError(f"{' '.join(command)} failed:\n{done.stderr.strip()}")
            out = out_dir / target
            shutil.copy(Path(tmp) / target, out)
            built.append(out)
    return built


def _python_library() -> str:
    """The shared libpython of this interpreter, or '' for a statically linked one."""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return ""
    for name in (sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")):
        path = Path(sysconfig.get_config_var("LIBDIR") or "") / (name or "")
        if name and path.is_file():
            return str(path)
    return ""


def _site_directories() -> list[str]:
    """Where this environment's packages are, in import order."""
    dirs = list(site.getsitepackages())
    user = site.getusersitepackages()
    if site.ENABLE_USER_SITE and os.path.isdir(user):
        dirs.insert(0, user)
    return [d for d in dirs if os.path.isdir(d)]


def _standard_library() -> list[str]:
    """This interpreter's own module folders (standard library, lib-dynload), in import order."""
    base = os.path.realpath(sys.base_prefix)
    return [d for d in sys.path if d and os.path.realpath(d).startswith(base + os.sep)
            and "site-packages" not in Path(d).parts and os.path.exists(d)]


def machine_config() -> list[str]:
    """The lines of ``resources/bridge.txt`` that name this machine's Python (``runtime="machine"``)."""
    if not _python_library():
        raise RuntimeError("this Python has no shared library (libpython) for the FMU's runtime "
                           "to load; use one configured with --enable-shared")
    return ["runtime machine",
            f"python_library {_python_library()}",
            f"python_home {sys.base_prefix}",
            *(f"python_path {d}" for d in _standard_library() + _site_directories())]


def bridge_config(python: list[str], guid: str, slave_module: str, slave_class: str,
                  bridge_module: str) -> str:
    """The text of ``resources/bridge.txt``: the Python to start (``python``, its lines) and
    the slave."""
    lines = ["# railride FMI bridge: the Python the FMU's runtime starts, and the slave it runs",
             *python,
             f"python_version {sys.version_info.major}.{sys.version_info.minor}",
             f"bridge_module {bridge_module}",
             f"slave_module {slave_module}",
             f"slave_class {slave_class}",
             f"guid {guid}"]
    return "\n".join(lines) + "\n"


def derive_guid(tag: str, model_description: str) -> str:
    """A GUID that changes exactly when the sources or the model description change."""
    return str(uuid.uuid5(_GUID_NAMESPACE, f"{tag}\n{model_description}"))


def _fix_model_description(text: str, tag: str, needs_execution_tool: bool) -> tuple[str, str]:
    """(modelDescription.xml with a derived GUID, no build time and the given
    ``needsExecutionTool``, the GUID)."""
    text = re.sub(r'needsExecutionTool="[^"]*"',
                  f'needsExecutionTool="{str(needs_execution_tool).lower()}"', text, count=1)
    head = re.search(r"<fmiModelDescription\b[^>]*>", text)
    root = re.sub(r'\s+generationDateAndTime="[^"]*"', "", head.group(0))
    stripped = re.sub(r'\s+guid="[^"]*"', "", root)
    guid = derive_guid(tag, text[:head.start()] + stripped + text[head.end():])
    root = re.sub(r'guid="[^"]*"', f'guid="{guid}"', root)
    return text[:head.start()] + root + text[head.end():], guid


def write_reproducible_zip(entries: dict[str, bytes], out: Path) -> None:
    """A zip of ``entries`` in name order with fixed times and permissions, written to a
    temporary file of its own beside ``out`` and renamed when complete (two processes
    building one FMU at once each rename a whole one)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent)
    try:
        with os.fdopen(fd, "wb") as stream, zipfile.ZipFile(stream, "w") as z:
            for name in sorted(entries):
                info = zipfile.ZipInfo(name, date_time=_ZIP_TIME)
                info.create_system = 3
                executable = name.startswith("binaries/") or name.endswith(".so")
                info.external_attr = (0o755 if executable else 0o644) << 16
                info.compress_type = zipfile.ZIP_DEFLATED
                z.writestr(info, entries[name], compresslevel=6)
        umask = os.umask(0o022)  # mkstemp makes 0600; a file written as usual follows the umask
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, out)
    except BaseException:
        os.unlink(tmp)
        raise


def _package_entries(source: Path, prefix: str) -> dict[str, bytes]:
    return {f"{prefix}/{p.relative_to(source).as_posix()}": p.read_bytes()
            for p in sorted(source.rglob("*"))
            if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc"}


def build_with_bridge(script: Path, out: Path, *, tag: str,
                      project_files: Iterable[Path] = (), native: bool | None = None,
                      runtime: str = "machine", warn: Warn = print_warning, **options) -> Path:
    """Build a pythonfmu slave script into an FMU at ``out`` with the native bridge.

    Parameters
    ----------
    script
        The pythonfmu slave script (its module name is the file's stem).
    out
        The ``.fmu`` to write.
    tag
        Hash of everything the FMU is built from; goes into the GUID.
    project_files
        Further files and folders for ``resources/``, as pythonfmu takes them.
    native
        True: the bridge must be compiled (RuntimeError if it cannot); False: pythonfmu's
        binary; None: the bridge where a C compiler is found, else pythonfmu's binary and
        a warning.
    runtime
        ``"machine"``: the FMU runs the building machine's Python, found by absolute paths,
        so only there (small and quick to build); ``"bundled"``: it carries the Python it
        runs (:mod:`.runtime`, whose probe drives the RailVehicle slave), runs where the
        building machine's Python is absent and declares ``needsExecutionTool="false"``.
        pythonfmu's binary is always ``"machine"``.
    options
        pythonfmu's model options (``canGetAndSetFMUstate=True``, ...).
    """
    from pythonfmu.builder import FmuBuilder, get_model_class

    from railride.interrupts import keep_signals, raise_deferred

    if runtime not in RUNTIMES:
        raise ValueError(f"runtime must be one of {', '.join(RUNTIMES)}; got {runtime!r}")
    script, out = Path(script), Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="railride_fmu_") as tmp:
        tmp = Path(tmp)
        try:
            # an interrupt is kept until pythonfmu's builder is done, so that the temporary
            # folder of its own is always removed (an interrupted build-fmu left it behind)
            with keep_signals():
                built = FmuBuilder.build_FMU(script, dest=tmp / "pythonfmu",
                                             project_files=list(project_files), **options)
            raise_deferred()
            slave_class = get_model_class(script).__name__
        finally:
            # the builder leaves the script's folder on sys.path
            while str(script.parent) in sys.path:
                sys.path.remove(str(script.parent))
        with zipfile.ZipFile(built) as z:
            entries = {name: z.read(name) for name in z.namelist() if not name.endswith("/")}
        text = entries["modelDescription.xml"].decode("utf-8")
        model_identifier = re.search(r'modelIdentifier="([^"]*)"', text).group(1)
        binaries = _native_binaries(tmp, model_identifier, native, warn)
        bundled = bool(binaries) and runtime == "bundled"
        model_description, guid = _fix_model_description(text, tag, not bundled)
        entries["modelDescription.xml"] = model_description.encode("utf-8")
        if binaries:
            for path in binaries:
                entries[f"binaries/{PLATFORM}/{path.name}"] = path.read_bytes()
            bridge_module = f"railride_bridge_{bridge_hash()}"
            entries.update(_package_entries(BRIDGE_DIR, f"resources/{bridge_module}"))
            if bundled:
                from .runtime import required_glibc, runtime_entries

                bundle = runtime_entries()
                glibc = required_glibc({**{n: bundle.sources[n] for n in bundle.needed},
                                        **{p.name: p for p in binaries}}).minimum
                python = [*bundle.bridge_lines(), f"glibc {glibc[0]}.{glibc[1]}"]
                # the runtime's own pythonfmu (compiled) replaces the copy of pythonfmu's
                # builder, and the FMU runs by itself on this platform only
                entries = {name: data for name, data in entries.items()
                           if not name.startswith("resources/pythonfmu/") and
                           (not name.startswith("binaries/") or
                            name.startswith(f"binaries/{PLATFORM}/"))}
                entries.update(bundle.entries)
            else:
                python = machine_config()
            entries["resources/bridge.txt"] = bridge_config(
                python, guid, script.stem, slave_class, bridge_module).encode("utf-8")
        write_reproducible_zip(entries, out)
    return out


def _native_binaries(tmp: Path, model_identifier: str, native: bool | None,
                     warn: Warn) -> list[Path]:
    """The compiled bridge, or [] for pythonfmu's binary (with a warning when not asked for)."""
    if native is False:
        return []
    compiler = find_compiler()
    try:
        if not sys.platform.startswith("linux"):
            raise RuntimeError(f"the native bridge is built on Linux only, not {sys.platform}")
        if compiler is None:
            raise RuntimeError("no C compiler found (set CC, or install cc/gcc)")
        return _compile(compiler, tmp, model_identifier)
    except RuntimeError as exc:
        if native:
            raise
        warn(f"the FMU uses pythonfmu's prebuilt binary instead of the native bridge: {exc}. "
             "With it a C host must preload libpython and set PYTHONHOME/PYTHONPATH, the "
             "host may abort at exit, and errors arrive as fmi2Fatal or fmi2Discard")
        return []


def is_bridge_binary(path: str) -> bool:
    """Whether a shared library mapped into this process is the bridge's (not pythonfmu's)."""
    try:
        library = CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_LAZY)
    except OSError:
        return False
    return hasattr(library, "railride_fmi_bridge")


def foreign_fmu_binary_loaded() -> bool:
    """Whether an FMU binary other than the bridge (pythonfmu's) is mapped into this process."""
    try:
        with open("/proc/self/maps") as maps:
            paths = {line.split(None, 5)[5].strip() for line in maps
                     if f"/binaries/{PLATFORM}/" in line and len(line.split(None, 5)) == 6}
    except OSError:
        return False
    return any(not is_bridge_binary(p.removesuffix(" (deleted)")) for p in paths)
