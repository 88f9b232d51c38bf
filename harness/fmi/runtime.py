"""The CPython runtime carried by the FMU: what goes into ``resources/python/`` and why.

This module owns the runtime's *contents*: which files, where they lie (:class:`Layout`,
which the launcher relies on), and how they are made reproducible. It does not start
Python; the FMU's launcher does (see ``fmu_src/railride_bridge``).

What goes in is found by a probe, not a hand list: :func:`probe` runs
``runtime_probe.py`` in a subprocess of the building Python (``-I -S``, ``sys.path`` the
standard library, the environment's site-packages and the model's and bridge's folders),
which imports the server's modules (:data:`SERVER_MODULES`) and drives the slave through
the bridge over every code path the FMU has. :func:`runtime_entries` then bundles

- the interpreter's shared library, stripped of debug symbols;
- the pure-Python standard-library modules imported, as sourceless ``.pyc`` in a zip
  (stored, not deflated: zipimport then needs no zlib, and the FMU's own deflate compresses
  it), plus the whole of :data:`WHOLE_STDLIB_PACKAGES`;
- the standard-library extension modules imported (``lib-dynload``);
- of each site-packages distribution imported (numpy; scipy while the model imports it;
  pythonfmu), the modules imported as sourceless ``.pyc``, every extension module in the
  folders of the imported packages but the test modules (:data:`TEST_EXTENSIONS`), and the
  libraries they need (``numpy.libs/``);
- every other non-glibc library a bundled ELF file needs (``DT_NEEDED``), under ``lib/``,
  found through ``LD_LIBRARY_PATH`` (:attr:`Runtime.preload`) since no ``RUNPATH`` points
  there.

glibc's own libraries and GCC's C++ runtime (:data:`SYSTEM_SONAMES`) come from the machine; :func:`required_glibc`
reads which version the bundled files need.

The build adds the runtime to the FMU's entries and writes :meth:`Runtime.bridge_lines`
into ``resources/bridge.txt``::

    runtime = runtime_entries()
    entries.update(runtime.entries)
    lines += runtime.bridge_lines()

Every step is deterministic (sorted entries, fixed zip times, hash-based ``.pyc`` that are
never checked against a source, ``strip`` on a copy), so the same environment gives the
same bytes.
"""

from __future__ import annotations

import ast
import importlib.util
import os
import py_compile
import re
import shutil
import site
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

_ZIP_TIME = (1980, 1, 1, 0, 0, 0)
PROBE_SCRIPT = Path(__file__).resolve().with_name("runtime_probe.py")
#: the bridge's server loop, imported by the probe with everything it imports
SERVER_MODULES = ("railride_bridge.server",)
#: standard-library packages bundled whole: codecs are looked up by name at run time
#: (``str.encode("latin-1")``, a host's locale), so the probe cannot see which are needed
WHOLE_STDLIB_PACKAGES = ("encodings",)
#: extension modules in an imported package's folder that only tests import
TEST_EXTENSIONS = re.compile(r"(_tests?|^_simd)$")
#: glibc's libraries, taken from the machine that runs the FMU
GLIBC_SONAMES = frozenset({"libc.so.6", "libm.so.6", "libdl.so.2", "libpthread.so.0",
                           "librt.so.1", "libutil.so.1", "libresolv.so.2", "libanl.so.1",
                           "libmvec.so.1", "ld-linux-x86-64.so.2", "ld-linux-aarch64.so.1"})
#: GCC's C++ runtime, also taken from the machine (every Linux with apt or dnf has it, since
#: they are C++ programs): bundled, this machine's libstdc++ would set the oldest glibc the FMU
#: runs with to its own (2.36 on Debian 12, for arc4random) instead of libpython's (2.35)
SYSTEM_SONAMES = GLIBC_SONAMES | {"libstdc++.so.6", "libgcc_s.so.1"}
_EXTENSION = re.compile(r"\.(cpython-[^.]*\.)?so$|\.so\.[0-9.]+$")


@dataclass(frozen=True)
class Layout:
    """Where the runtime's parts lie in the FMU; the launcher relies on these paths.

    All paths are FMU zip entry names; :meth:`relative` gives them relative to
    ``resources/``, as ``bridge.txt`` states them.
    """

    version: tuple[int, int] = sys.version_info[:2]
    #: libpython's file name: its soname (``INSTSONAME``), e.g. ``libpython3.11.so.1.0``
    library_name: str = sysconfig.get_config_var("INSTSONAME") or ""
    root: str = "resources/python"

    @property
    def lib(self) -> str:
        """The folder of libpython and of the other bundled non-glibc libraries."""
        return f"{self.root}/lib"

    @property
    def library(self) -> str:
        return f"{self.lib}/{self.library_name}"

    @property
    def stdlib_zip(self) -> str:
        return f"{self.lib}/python{self.version[0]}{self.version[1]}.zip"

    @property
    def dynload(self) -> str:
        return f"{self.lib}/python{self.version[0]}.{self.version[1]}/lib-dynload"

    @property
    def site_packages(self) -> str:
        return f"{self.root}/site-packages"

    @property
    def module_search_paths(self) -> tuple[str, str, str]:
        """``PyConfig.module_search_paths``, in order; the launcher adds ``resources/``
        after them, where the build puts the model and the bridge's package."""
        return (self.stdlib_zip, self.dynload, self.site_packages)

    @staticmethod
    def relative(name: str) -> str:
        return name.removeprefix("resources/")


@dataclass(frozen=True)
class ElfFile:
    """What the dynamic loader reads from one ELF file (``readelf --dynamic --version-info``)."""

    soname: str | None
    needed: tuple[str, ...]
    rpath: tuple[str, ...]
    runpath: tuple[str, ...]
    #: the symbol versions needed, by library: {"libc.so.6": ("GLIBC_2.2.5", ...)}
    version_needs: dict[str, tuple[str, ...]]


@dataclass(frozen=True)
class Probe:
    """What the probe saw: module name -> file (None: built in), the files mapped, outputs."""

    modules: dict[str, str | None]
    maps: tuple[str, ...]
    outputs: dict[str, list[list[float]]]


@dataclass
class Runtime:
    """The runtime's FMU entries and what the build and the README need to know of them."""

    layout: Layout
    entries: dict[str, bytes]
    #: entry names of the bundled non-glibc libraries under ``lib/``, which no ``RUNPATH``
    #: points to: the runtime's loader finds them through ``LD_LIBRARY_PATH`` (bridge.txt's
    #: ``library_path``); dependencies first, the order a launcher would preload them in
    preload: tuple[str, ...]
    #: entry name -> DT_NEEDED of every bundled ELF file
    needed: dict[str, tuple[str, ...]]
    #: entry name -> the file it was made from (for :func:`required_glibc`)
    sources: dict[str, Path] = field(repr=False)

    def bridge_lines(self) -> list[str]:
        """The ``bridge.txt`` lines that say where the runtime is, relative to ``resources/``:
        libpython, its home, the module search path and the library path (:attr:`preload`)."""
        layout = self.layout
        return ["runtime bundled",
                f"python_library {layout.relative(layout.library)}",
                f"python_home {layout.relative(layout.root)}",
                *(f"python_path {layout.relative(p)}" for p in layout.module_search_paths),
                f"library_path {layout.relative(layout.lib)}"]

    def sizes(self) -> dict[str, tuple[int, int]]:
        """Part -> (bytes, bytes deflated as the FMU's zip does it: level 6), largest first.

        A part is a site-packages distribution folder (``numpy``, ``numpy.libs``), the
        standard-library zip, ``lib-dynload``, or one file of ``lib/``.
        """
        parts: dict[str, list[int]] = {}
        for name, data in self.entries.items():
            relative = name.removeprefix(self.layout.site_packages + "/")
            if relative != name:
                part = relative.split("/")[0] if "/" in relative else "site-packages (modules)"
            elif name.startswith(self.layout.dynload + "/"):
                part = "lib-dynload"
            else:
                part = name.removeprefix(self.layout.lib + "/")
            deflate = zlib.compressobj(6, zlib.DEFLATED, -15)
            compressed = len(deflate.compress(data)) + len(deflate.flush())
            total = parts.setdefault(part, [0, 0])
            total[0] += len(data)
            total[1] += compressed
        return {part: (size, packed) for part, (size, packed)
                in sorted(parts.items(), key=lambda item: -item[1][1])}


def read_elf(path: str | Path) -> ElfFile:
    """The dynamic section and version needs of an ELF file, as ``readelf`` prints them.

    ``readelf`` (binutils, installed with the C compiler the bridge needs) rather than a
    Python ELF parser: it is the reference reader of these sections, and no dependency.
    """
    readelf = shutil.which("readelf")
    if readelf is None:
        raise RuntimeError("no readelf found: the runtime's assembly reads the bundled ELF "
                           "files with binutils' readelf; install binutils")
    done = subprocess.run([readelf, "--wide", "--dynamic", "--version-info", str(path)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"readelf cannot read {path} (an ELF shared library is expected): "
                           f"{done.stderr.strip()}")
    text = done.stdout
    needed = tuple(re.findall(r"\(NEEDED\)\s+Shared library: \[([^\]]+)\]", text))
    soname = re.search(r"\(SONAME\)\s+Library soname: \[([^\]]+)\]", text)

    def paths(tag: str) -> tuple[str, ...]:
        return tuple(p for found in re.findall(rf"\({tag}\)\s+Library r\w*: \[([^\]]*)\]", text)
                     for p in found.split(":"))
    needs: dict[str, list[str]] = {}
    section = text.split("Version needs section", 1)
    if len(section) == 2:
        library = None
        for line in section[1].splitlines():
            file = re.search(r"File: (\S+)", line)
            name = re.search(r"Name: (\S+)", line)
            if file:
                library = file.group(1)
                needs[library] = []
            elif name and library is not None:
                needs[library].append(name.group(1))
    return ElfFile(soname.group(1) if soname else None, needed, paths("RPATH"), paths("RUNPATH"),
                   {lib: tuple(names) for lib, names in needs.items()})


@dataclass(frozen=True)
class GlibcRequirement:
    """The glibc version a set of ELF files needs: per file, and the highest."""

    by_file: dict[str, tuple[int, ...] | None]

    @property
    def minimum(self) -> tuple[int, ...] | None:
        versions = [v for v in self.by_file.values() if v is not None]
        return max(versions) if versions else None

    @property
    def set_by(self) -> list[str]:
        """The files that need :attr:`minimum`."""
        return [name for name, v in self.by_file.items() if v == self.minimum]


def required_glibc(files: dict[str, str | Path]) -> GlibcRequirement:
    """The highest ``GLIBC_x.y[.z]`` symbol version each file (name -> path) needs, as a
    tuple of ints.

    Read from the ELF version needs (``.gnu.version_r``): the loader refuses a file whose
    needed version the machine's glibc does not define, so the highest one over the bundle
    and the bridge's binaries is the oldest glibc the FMU runs with. A file needing
    ``GLIBC_PRIVATE`` would tie the FMU to one glibc build: that raises.
    """
    by_file = {}
    for name, path in files.items():
        versions = []
        for library, names in read_elf(path).version_needs.items():
            for version in names:
                if version == "GLIBC_PRIVATE":
                    raise RuntimeError(f"{name} ({path}) needs GLIBC_PRIVATE of {library}: it "
                                       "runs with the building machine's glibc only; leave "
                                       "it out of the runtime")
                if re.fullmatch(r"GLIBC_\d+(\.\d+)+", version):
                    versions.append(tuple(int(n) for n in version[6:].split(".")))
        by_file[name] = max(versions) if versions else None
    return GlibcRequirement(by_file)


def _package_folder(name: str) -> Path:
    """The folder holding a package, found without importing it."""
    return Path(importlib.util.find_spec(name).origin).resolve().parent.parent


def site_directories() -> list[str]:
    """This environment's site-packages folders, in import order (no user site)."""
    return [d for d in site.getsitepackages() if os.path.isdir(d)]


def probe(server_modules: tuple[str, ...] = SERVER_MODULES) -> Probe:
    """Run the probe in a subprocess of this interpreter with an empty environment.

    The probe's ``sys.path`` is the standard library (``-I -S``), the site directories and
    the folders of ``railride_model`` and ``railride_bridge``. Raises RuntimeError with the
    probe's stderr if it fails.
    """
    paths = [*site_directories(),
             *sorted({str(_package_folder(n)) for n in ("railride_model", "railride_bridge")})]
    with tempfile.TemporaryDirectory(prefix="railride_probe_") as tmp:
        report = Path(tmp) / "report.txt"
        command = [sys.executable, "-I", "-S", "-B", "-X", "utf8", str(PROBE_SCRIPT), str(report),
                   *paths, "--", *server_modules]
        done = subprocess.run(command, capture_output=True, text=True, env={}, cwd=tmp)
        if done.returncode != 0:
            raise RuntimeError(f"the runtime probe failed ({' '.join(command)}):\n"
                               f"{done.stderr.strip()}")
        found = ast.literal_eval(report.read_text(encoding="utf-8"))
    return Probe(found["modules"], tuple(found["maps"]), found["outputs"])


_COMPILE = """import py_compile, sys
jobs = sys.argv[1:]
for source, shown, target in zip(jobs[0::3], jobs[1::3], jobs[2::3]):
    py_compile.compile(source, cfile=target, dfile=shown, doraise=True,
                       invalidation_mode=py_compile.PycInvalidationMode.UNCHECKED_HASH)
"""


def _compile(jobs: list[tuple[Path, str]], scratch: Path) -> list[bytes]:
    """Sourceless, unchecked hash-based bytecode of each (source, name shown in tracebacks).

    In a fresh interpreter with a fixed hash seed: marshal writes an object by reference where
    its reference count is above one, and a set's items in hash order, so that bytecode
    compiled in a process with another history (a test session's, say) has other bytes.
    """
    targets = [scratch / f"{i}.pyc" for i in range(len(jobs))]
    arguments = [str(a) for (source, shown), target in zip(jobs, targets)
                 for a in (source, shown, target)]
    done = subprocess.run([sys.executable, "-I", "-S", "-c", _COMPILE, *arguments],
                          capture_output=True, text=True, env={"PYTHONHASHSEED": "0"})
    if done.returncode != 0:
        raise RuntimeError(f"compiling the runtime's modules failed: {done.stderr.strip()}")
    return [target.read_bytes() for target in targets]


def _stored_zip(members: dict[str, bytes]) -> bytes:
    """A zip (stored, not deflated) of ``members`` in name order with fixed times."""
    with tempfile.TemporaryFile() as stream:
        with zipfile.ZipFile(stream, "w", zipfile.ZIP_STORED) as z:
            for name in sorted(members):
                info = zipfile.ZipInfo(name, date_time=_ZIP_TIME)
                info.create_system, info.external_attr = 3, 0o644 << 16
                z.writestr(info, members[name])
        stream.seek(0)
        return stream.read()


def _stripped(path: Path, scratch: Path) -> bytes:
    """The bytes of ``path`` without debug symbols (``strip --strip-unneeded`` on a copy),
    or as they are if ``strip`` is not installed."""
    strip = shutil.which("strip")
    if strip is None:
        return path.read_bytes()
    target = scratch / path.name
    done = subprocess.run([strip, "--strip-unneeded", "-o", str(target), str(path)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"strip --strip-unneeded {path} failed: {done.stderr.strip()}")
    return target.read_bytes()


def _python_library() -> Path:
    for name in (sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")):
        path = Path(sysconfig.get_config_var("LIBDIR") or "") / (name or "")
        if name and path.is_file() and ".so" in path.name:
            return path.resolve()
    raise RuntimeError(f"Python {sys.version.split()[0]} at {sys.base_prefix} has no shared "
                       f"libpython in {sysconfig.get_config_var('LIBDIR')} (Py_ENABLE_SHARED = "
                       f"{sysconfig.get_config_var('Py_ENABLE_SHARED')}): the FMU's runtime "
                       "needs one; use a Python built with --enable-shared")


def _system_library(soname: str, maps: tuple[str, ...]) -> Path:
    """Where the machine's loader finds ``soname``: a file the probe mapped, else ldconfig's."""
    for mapped in maps:
        if Path(mapped).name.startswith(soname.split(".so")[0] + ".so") \
                and read_elf(mapped).soname == soname:
            return Path(mapped)
    listed = subprocess.run(["ldconfig", "-p"], capture_output=True, text=True).stdout
    found = re.search(rf"^\s*{re.escape(soname)} \(([^)]*)\) => (\S+)", listed, re.M)
    if found:
        return Path(found.group(2)).resolve()
    raise RuntimeError(f"the library {soname}, needed by a bundled module, is not on this "
                       "machine (neither mapped by the probe nor in ldconfig -p): install it "
                       "or leave the module that needs it out of the model")


def runtime_entries(python_probe: Probe | None = None, *, sourceless: bool = True) -> Runtime:
    """The FMU entries (name -> bytes) of the Python runtime the model needs.

    Parameters
    ----------
    python_probe
        What the model imports; by default :func:`probe` of this interpreter.
    sourceless
        True: site-packages modules as sourceless ``.pyc``; False: as ``.py``. Python does
        not write bytecode in the FMU's folder, so ``.py`` are compiled on every start:
        measured with tests/benchmarks/bench_runtime.py, that doubles the time to import
        numpy, pythonfmu and the model (0.42 s -> 0.98 s; with scipy 1.6 s -> 6.5 s), so
        every package goes as ``.pyc``. Their tracebacks show file and line, not the source
        line (the model itself ships as ``.py``).
    """
    found = python_probe or probe()
    layout = Layout()
    stdlib = Path(sysconfig.get_paths()["stdlib"]).resolve()
    dynload = Path(sysconfig.get_config_var("DESTSHARED")).resolve()
    sites = [Path(d).resolve() for d in site_directories()]
    shipped_by_build = [_package_folder(n) / n for n in ("railride_model", "railride_bridge")]
    entries: dict[str, bytes] = {}
    sources: dict[str, Path] = {}
    stdlib_members: dict[str, bytes] = {}
    compiled: list[tuple[dict, str, Path, str]] = []  # (where, entry name, source, shown as)
    package_dirs: set[tuple[Path, Path]] = set()  # (site dir, package folder)
    files = {Path(f).resolve() for name, f in found.modules.items()
             if f is not None and name != "__main__"}
    for package in WHOLE_STDLIB_PACKAGES:
        files.update((stdlib / package).rglob("*.py"))

    with tempfile.TemporaryDirectory(prefix="railride_runtime_") as tmp:
        scratch = Path(tmp)
        for file in sorted(files):
            if any(file.is_relative_to(p) for p in shipped_by_build):
                continue
            if file.is_relative_to(dynload):
                name = f"{layout.dynload}/{file.name}"
                entries[name], sources[name] = _stripped(file, scratch), file
            elif file.is_relative_to(stdlib) and file.suffix == ".py" \
                    and "site-packages" not in file.relative_to(stdlib).parts:
                shown = file.relative_to(stdlib).as_posix()
                compiled.append((stdlib_members, shown[:-3] + ".pyc", file, shown))
            elif (base := next((s for s in sites if file.is_relative_to(s)), None)) is not None:
                relative = file.relative_to(base).as_posix()
                if file.parent != base:  # a package's folder, not site-packages itself
                    package_dirs.add((base, file.parent))
                if file.suffix == ".py" and sourceless:
                    name = f"{layout.site_packages}/{relative[:-3]}.pyc"
                    compiled.append((entries, name, file, relative))
                else:
                    name = f"{layout.site_packages}/{relative}"
                    entries[name], sources[name] = file.read_bytes(), file
            else:
                raise RuntimeError(f"the model imports {file}, which is neither in the standard "
                                   f"library ({stdlib}) nor in site-packages ({sites}): the "
                                   "runtime cannot bundle it; install it into the environment")
        for base, folder in package_dirs:
            for extension in folder.glob("*.so"):
                if not TEST_EXTENSIONS.search(extension.name.split(".")[0]):
                    name = f"{layout.site_packages}/{extension.relative_to(base).as_posix()}"
                    entries[name], sources[name] = extension.read_bytes(), extension
        codes = _compile([(source, shown) for _, _, source, shown in compiled], scratch)
        for (where, name, _, _), code in zip(compiled, codes):
            where[name] = code
        entries[layout.stdlib_zip] = _stored_zip(stdlib_members)
        library = _python_library()
        entries[layout.library], sources[layout.library] = _stripped(library, scratch), library

    needed, preload = _bundle_needed(entries, sources, layout, found.maps, library)
    return Runtime(layout, dict(sorted(entries.items())), preload, needed, sources)


def _bundle_needed(entries: dict[str, bytes], sources: dict[str, Path], layout: Layout,
                   maps: tuple[str, ...], library: Path
                   ) -> tuple[dict[str, tuple[str, ...]], tuple[str, ...]]:
    """Add the libraries the bundled ELF files need; (DT_NEEDED by entry, preload order).

    Each is looked up as the loader does: first in the ``$ORIGIN``-relative ``DT_RPATH`` of
    the file and of the files that load it (an ``RPATH``, unlike a ``RUNPATH``, is inherited:
    that is how ``scipy.libs/libgfortran`` finds its libquadmath) and the file's ``RUNPATH``;
    what is found there is bundled at the same place relative to the file. Then among the
    libraries already bundled (the loader matches a loaded library by its soname); any other
    non-glibc library comes from the machine into ``lib/``, to be preloaded.
    """
    by_soname = {read_elf(library).soname or library.name: layout.library}
    needed: dict[str, tuple[str, ...]] = {}
    preload: list[str] = []
    # (entry, the RPATH folders its loaders pass on)
    pending = [(n, ()) for n in sorted(entries) if _EXTENSION.search(n)]
    while pending:
        name, inherited = pending.pop(0)
        elf, origin = read_elf(sources[name]), sources[name].parent

        def local(paths):
            return [Path(p.replace("$ORIGIN", str(origin))) for p in paths
                    if p.startswith("$ORIGIN")]
        passed_on = (*local(elf.rpath), *inherited) if not elf.runpath else ()
        folders = (*local(elf.rpath), *inherited) if not elf.runpath else local(elf.runpath)
        needed[name] = elf.needed
        for soname in elf.needed:
            if soname in SYSTEM_SONAMES:
                continue
            beside = next((f / soname for f in folders if (f / soname).is_file()), None)
            if beside is not None:
                found = beside.resolve()
                entry = os.path.normpath(Path(name).parent / os.path.relpath(found, origin))
            elif soname in by_soname:
                continue
            else:
                found, entry = _system_library(soname, maps), f"{layout.lib}/{soname}"
                preload.append(entry)
            if entry not in entries:
                entries[entry], sources[entry] = found.read_bytes(), found
                pending.append((entry, passed_on))
            by_soname.setdefault(soname, entry)
    # dependencies first: a library after every bundled library it needs
    order: list[str] = []

    def visit(entry: str) -> None:
        if entry not in order:
            for soname in needed.get(entry, ()):
                if by_soname.get(soname) in preload:
                    visit(by_soname[soname])
            order.append(entry)

    for entry in preload:
        visit(entry)
    return needed, tuple(order)
