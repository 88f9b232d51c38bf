"""The no-op FMU in C (``noop.c``) with a given interface: the floor ``railride bench`` measures
the RailVehicle FMU against.

Its model description has the Real outputs and inputs it is given (names and units, value
references 0, 1, ... in that order) and nothing else; its binary is compiled with the bridge's
compiler and flags (:func:`.bridge.find_compiler`), so that the two differ by what the FMU does.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import uuid
from pathlib import Path
from typing import Sequence
from xml.sax.saxutils import quoteattr

from .bridge import PLATFORM, find_compiler, write_reproducible_zip

SOURCE = Path(__file__).resolve().with_name("noop.c")
MODEL_IDENTIFIER = "NoOpC"


def _model_description(outputs: Sequence[tuple[str, str]], inputs: Sequence[tuple[str, str]],
                       guid: str) -> str:
    variables, structure = [], []
    for vr, (name, unit) in enumerate([*outputs, *inputs]):
        causality = "output" if vr < len(outputs) else "input"
        start = ' start="0.0"' if causality == "input" else ""
        variables.append(f'    <ScalarVariable name={quoteattr(name)} valueReference="{vr}" '
                         f'causality="{causality}" variability="continuous">'
                         f'<Real unit={quoteattr(unit)}{start}/></ScalarVariable>')
        if causality == "output":
            structure.append(f'      <Unknown index="{vr + 1}"/>')
    units = sorted({unit for _, unit in [*outputs, *inputs]})
    return "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="2.0" modelName="{MODEL_IDENTIFIER}" guid="{guid}" '
        'generationTool="railride bench" variableNamingConvention="structured">',
        f'  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" '
        'canHandleVariableCommunicationStepSize="true"/>',
        "  <UnitDefinitions>", *(f"    <Unit name={quoteattr(u)}/>" for u in units),
        "  </UnitDefinitions>",
        "  <ModelVariables>", *variables, "  </ModelVariables>",
        "  <ModelStructure>", "    <Outputs>", *structure, "    </Outputs>",
        "    <InitialUnknowns>", *structure, "    </InitialUnknowns>",
        "  </ModelStructure>", "</fmiModelDescription>", ""])


def build_noop_c_fmu(out: str | Path, outputs: Sequence[tuple[str, str]],
                     inputs: Sequence[tuple[str, str]] = ()) -> Path:
    """Build the no-op C FMU with these Real outputs and inputs ((name, unit) each) at ``out``.

    Raises RuntimeError where no C compiler is found or the compilation fails.
    """
    from .bridge import _CFLAGS, _fmi_headers

    compiler = find_compiler()
    if compiler is None:
        raise RuntimeError("no C compiler found (set CC, or install cc/gcc)")
    out = Path(out)
    guid = str(uuid.uuid5(uuid.NAMESPACE_URL, f"railride noop {outputs} {inputs}"))
    with tempfile.TemporaryDirectory(prefix="railride_noop_") as tmp:
        shutil.copy(SOURCE, Path(tmp) / SOURCE.name)
        target = f"{MODEL_IDENTIFIER}.so"
        command = [*compiler.split(), *_CFLAGS, "-shared", "-fPIC",
                   f"-DN_REALS={len(outputs) + len(inputs)}", f"-I{_fmi_headers()}", "-o",
                   target, SOURCE.name]
        done = subprocess.run(command, cwd=tmp, capture_output=True, text=True,
                              env={**os.environ, "TMPDIR": tmp})
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(command)} failed:\n{done.stderr.strip()}")
        entries = {"modelDescription.xml": _model_description(outputs, inputs, guid).encode(),
                   f"binaries/{PLATFORM}/{target}": (Path(tmp) / target).read_bytes()}
    out.parent.mkdir(parents=True, exist_ok=True)
    write_reproducible_zip(entries, out)
    return out
