"""Build the RailVehicle FMU (and the Skyhook controller's) from fmu_src/ with pythonfmu and the native bridge.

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
DEFAULT_SKYHOOK_FMU = Path("artifacts") / "Skyhook.fmu"
#: the FMUs fmu_src/ builds: model -> (slave script prefix, module of railride_model, slave class)
MODELS = {"vehicle": ("railride_fmu_", "fmi", "RailVehicle"),
          "skyhook": ("railride_skyhook_", "skyhook_fmi", "Skyhook")}
# pythonfmu 0.7's findClass() releases a borrowed reference to the slave module's
# globals on every fmi2Instantiate; once the count reaches zero the module loses its
# dict and the next instantiation in the process fails ("module has no attribute").
# The guard holds enough references for that many instantiations per process.
_SCRIPT = '''"""{slave} FMU slave, model sources {tag}."""
from railride_model_{tag}.{module} import {slave}  # noqa: F401

_PYTHONFMU_REFCOUNT_GUARD = [globals()] * 100_000
'''


def source_hash(model: str = "vehicle") -> str:
    """Hash of the model and bridge sources that go into the FMU of ``model`` (12 hex digits)."""
    digest = hashlib.sha256()
    for path in sorted(SOURCE_DIR.rglob("*.py")):
        digest.update(path.relative_to(SOURCE_DIR).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    _, module, slave = MODELS[model]
    digest.update(_SCRIPT.format(tag="{tag}", module=module, slave=slave).encode())
    digest.update(bridge_hash().encode())
    return digest.hexdigest()[:12]


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file (an FMU as it lies on disk), hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def build_fmu(out: str | Path = DEFAULT_FMU, *, model: str = "vehicle",
              native: bool | None = None, runtime: str = "bundled",
              warn: Warn = print_warning) -> Path:
    """Build the FMU of ``model`` (a key of :data:`MODELS`) at ``out`` from the current
    sources and return its path.

    ``native``, ``runtime`` and ``warn`` as for :func:`.bridge.build_with_bridge`: by default
    the native bridge where a C compiler is found (else pythonfmu's binary with a warning),
    carrying its own Python (``runtime="machine"``: this machine's). The vehicle can get and
    set its FMU state; the skyhook controller cannot.
    """
    if model not in MODELS:
        raise ValueError(f"model must be one of {', '.join(MODELS)}; got {model!r}")
    prefix, module, slave = MODELS[model]
    tag = source_hash(model)
    with tempfile.TemporaryDirectory(prefix="railride_fmu_") as tmp:
        tmp = Path(tmp)
        package = tmp / f"railride_model_{tag}"
        shutil.copytree(SOURCE_DIR, package, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        script = tmp / f"{prefix}{tag}.py"
        script.write_text(_SCRIPT.format(tag=tag, module=module, slave=slave))
        return build_with_bridge(script, Path(out), tag=tag, project_files=[package],
                                 native=native, runtime=runtime, warn=warn,
                                 canGetAndSetFMUstate=model == "vehicle")


def embedded_hash(fmu: str | Path, model: str = "vehicle") -> str | None:
    """The model-source hash an FMU of ``model`` was built from, or None if it is not ours."""
    prefix = MODELS[model][0]
    try:
        with zipfile.ZipFile(fmu) as z:
            for name in z.namelist():
                stem = Path(name).stem
                if name.startswith("resources/") and stem.startswith(prefix):
                    return stem[len(prefix):]
    except (OSError, zipfile.BadZipFile):
        return None
    return None


def ensure_fmu(path: str | Path | None = None, model: str = "vehicle") -> Path:
    """The default FMU of ``model``, (re)built when it is missing or older than the sources in
    fmu_src/.

    An explicit ``path`` is used as it is, without rebuilding.
    """
    if path is not None:
        return Path(path)
    default = DEFAULT_FMU if model == "vehicle" else DEFAULT_SKYHOOK_FMU
    if embedded_hash(default, model) != source_hash(model):
        from railride.files import check_output_file

        check_output_file(default, "the default FMU", kind="zip")
        build_fmu(default, model=model)
    return default
