"""Build the RailVehicle FMU from fmu_src/ with pythonfmu and the native bridge.

pythonfmu builds the FMU from the slave class; :mod:`.bridge` then compiles the native
bridge into it and packs it reproducibly (GUID from the sources). The model package is embedded in the FMU under a name that carries the hash of
its sources (``railride_model_<hash>``), next to a one-line slave script
``railride_fmu_<hash>.py``. pythonfmu imports the slave by module name through
``sys.modules`` (PythonFMU issue 228), so a process that already imported another
version of the model, or loads two different builds, can never pick up the
wrong code: equal names mean equal sources. The same hash tells whether an FMU
on disk is stale.
"""

from __future__ import annotations

import hashlib
import shutil
import tempfile
import zipfile
from pathlib import Path

import railride_model

from .bridge import Warn, bridge_hash, build_with_bridge, print_warning

SOURCE_DIR = Path(railride_model.__file__).resolve().parent
DEFAULT_FMU = Path("artifacts") / "RailVehicle.fmu"
_SCRIPT_PREFIX = "railride_fmu_"
# pythonfmu 0.7's findClass() releases a borrowed reference to the slave module's
# globals on every fmi2Instantiate; once the count reaches zero the module loses its
# dict and the next instantiation in the process fails ("module has no attribute").
# The guard holds enough references for that many instantiations per process.
_SCRIPT = '''"""RailVehicle FMU slave, model sources {tag}."""
from railride_model_{tag}.fmi import RailVehicle  # noqa: F401

_PYTHONFMU_REFCOUNT_GUARD = [globals()] * 100_000
'''


def source_hash() -> str:
    """Hash of the model and bridge sources that go into the FMU (12 hex digits)."""
    digest = hashlib.sha256()
    for path in sorted(SOURCE_DIR.rglob("*.py")):
        digest.update(path.relative_to(SOURCE_DIR).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    digest.update(_SCRIPT.encode())
    digest.update(bridge_hash().encode())
    return digest.hexdigest()[:12]


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file (an FMU as it lies on disk), hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def build_fmu(out: str | Path = DEFAULT_FMU, *, native: bool | None = None,
              runtime: str = "bundled", warn: Warn = print_warning) -> Path:
    """Build the FMU at ``out`` from the current sources and return its path.

    ``native``, ``runtime`` and ``warn`` as for :func:`.bridge.build_with_bridge`: by default
    the native bridge where a C compiler is found (else pythonfmu's binary with a warning),
    carrying its own Python (``runtime="machine"``: this machine's).
    """
    tag = source_hash()
    with tempfile.TemporaryDirectory(prefix="railride_fmu_") as tmp:
        tmp = Path(tmp)
        package = tmp / f"railride_model_{tag}"
        shutil.copytree(SOURCE_DIR, package, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        script = tmp / f"{_SCRIPT_PREFIX}{tag}.py"
        script.write_text(_SCRIPT.format(tag=tag))
        return build_with_bridge(script, Path(out), tag=tag, project_files=[package],
                                 native=native, runtime=runtime, warn=warn,
                                 canGetAndSetFMUstate=True)


def embedded_hash(fmu: str | Path) -> str | None:
    """The model-source hash an FMU was built from, or None if it is not ours."""
    try:
        with zipfile.ZipFile(fmu) as z:
            for name in z.namelist():
                stem = Path(name).stem
                if name.startswith("resources/") and stem.startswith(_SCRIPT_PREFIX):
                    return stem[len(_SCRIPT_PREFIX):]
    except (OSError, zipfile.BadZipFile):
        return None
    return None


def ensure_fmu(path: str | Path | None = None) -> Path:
    """The default FMU, (re)built when it is missing or older than the sources in fmu_src/.

    An explicit ``path`` is used as it is, without rebuilding.
    """
    if path is not None:
        return Path(path)
    if embedded_hash(DEFAULT_FMU) != source_hash():
        from railride.files import check_output_file

        check_output_file(DEFAULT_FMU, "the default FMU", kind="zip")
        build_fmu(DEFAULT_FMU)
    return DEFAULT_FMU
