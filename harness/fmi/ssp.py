"""SSP 1.0 archives of FMU systems: the vehicle with its skyhook controller written, any read.

An SSP (System Structure and Parameterization, Modelica Association, version 1.0, 2019) is a
zip with ``SystemStructure.ssd``: the components (each an FMU, by its path in the archive), the
connectors each exposes, the connections between them by variable name and the parameter
values bound to each component. :func:`write_skyhook_ssp` writes the vehicle and its skyhook
controller (``railride build-ssp``); :func:`read_ssp` reads and checks any SSP whose
components are FMUs in the archive (``railride cosim``).

Every SSD is validated against the SSP 1.0 XML schema (``SystemStructureDescription.xsd`` and
the schemas it imports, as fmpy ships them in ``fmpy/ssp/schema``, validated with lxml): the
one railride writes before the archive is written, one it reads before anything else.

What :func:`read_ssp` supports of SSP 1.0: one system (no nested systems, no system-level
connectors or signal dictionaries), components of type ``application/x-fmu-sharedlibrary``
whose ``source`` is a member of the archive, parameter bindings given inline
(``ssd:ParameterValues``) or as an ``.ssv`` file in the archive, no parameter mappings, and
connections without transformations. The default experiment's start and stop times and the
OSP annotation ``osp:FixedStepAlgorithm baseStepSize`` (libcosim's step) give the run's
defaults. Anything else is refused by name (exit 2), never ignored.
"""

from __future__ import annotations

import hashlib
import posixpath
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from railride.errors import UserError

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "osp": "https://opensimulationplatform.com/xsd/OspModelDescription-1.0.0"}
SSD_NAME = "SystemStructure.ssd"
FMU_TYPE = "application/x-fmu-sharedlibrary"
#: the SSP connector and parameter types of FMI 2.0's variable types
TYPES = ("Real", "Integer", "Boolean", "String")
#: the annotation type libcosim reads its algorithm from
OSP_ANNOTATION = "com.opensimulationplatform"


@dataclass(frozen=True)
class Connector:
    """A component's connector: an FMU variable by name, its kind and SSP type."""

    name: str
    kind: str
    type: str
    unit: str | None = None


@dataclass(frozen=True)
class Component:
    """One FMU of the system: its name, its path in the archive, connectors and parameters."""

    name: str
    source: str
    connectors: dict[str, Connector]
    #: parameter name -> (SSP type, value as text)
    parameters: dict[str, tuple[str, str]]


@dataclass(frozen=True)
class Connection:
    """``start_element.start_connector -> end_element.end_connector``."""

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str

    def __str__(self) -> str:
        return (f"{self.start_element}.{self.start_connector} -> "
                f"{self.end_element}.{self.end_connector}")


@dataclass(frozen=True)
class SspSystem:
    """An SSP archive read and checked against the SSP 1.0 schema."""

    path: Path
    sha256: str
    name: str
    components: tuple[Component, ...]
    connections: tuple[Connection, ...]
    ssd: bytes
    start_time_s: float = 0.0
    stop_time_s: float | None = None
    step_size_s: float | None = None


# -- validation -------------------------------------------------------------------------------

def _schema():
    from fmpy.ssp.ssd import validate_tree  # lxml and the SSP 1.0 schemas, as fmpy ships them

    return validate_tree


def validate_ssd(root, where: str) -> None:
    """UserError in one line (the first violation, its line) unless ``root`` (an lxml element)
    is a valid SSP 1.0 SystemStructureDescription."""
    try:
        _schema()(root, "SystemStructureDescription.xsd")
    except Exception as exc:  # noqa: BLE001 - fmpy raises a bare Exception with the error log
        lines = str(exc).splitlines()
        first = lines[1] if len(lines) > 1 else lines[0] if lines else type(exc).__name__
        raise UserError(f"{where}: {SSD_NAME} is not valid SSP 1.0: {first}") from None


# -- writing ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class ComponentSpec:
    """A component to write: its name, FMU file, connectors (name, kind, type, unit) and
    parameter values (name -> (type, value, unit or None))."""

    name: str
    fmu: Path
    connectors: tuple[tuple[str, str, str, str | None], ...]
    parameters: Mapping[str, tuple[str, object, str | None]]


def _text(kind: str, value) -> str:
    if kind == "Boolean":
        return "true" if value else "false"
    if kind == "Real":
        return repr(float(value))
    return str(value)


def build_ssd(name: str, components: list[ComponentSpec],
              connections: list[Connection], units: Mapping[str, Mapping[str, int]], *,
              step_size_s: float, stop_time_s: float) -> bytes:
    """The text of ``SystemStructure.ssd`` for these components and connections, validated."""
    from lxml import etree

    def sub(parent, tag, **attributes):
        prefix, local = tag.split(":")
        return etree.SubElement(parent, f"{{{NS[prefix]}}}{local}",
                                {k: v for k, v in attributes.items() if v is not None})

    root = etree.Element(f"{{{NS['ssd']}}}SystemStructureDescription",
                         nsmap=NS,
                         version="1.0", name=name, generationTool="railride build-ssp")
    system = sub(root, "ssd:System", name=name)
    elements = sub(system, "ssd:Elements")
    for spec in components:
        component = sub(elements, "ssd:Component", name=spec.name, type=FMU_TYPE,
                        source=f"resources/{spec.fmu.name}")
        connectors = sub(component, "ssd:Connectors")
        for c_name, kind, c_type, unit in spec.connectors:
            connector = sub(connectors, "ssd:Connector", name=c_name, kind=kind)
            sub(connector, f"ssc:{c_type}", unit=unit if c_type == "Real" else None)
        if spec.parameters:
            bindings = sub(component, "ssd:ParameterBindings")
            values = sub(sub(bindings, "ssd:ParameterBinding"), "ssd:ParameterValues")
            parameter_set = sub(values, "ssv:ParameterSet", version="1.0", name=spec.name)
            parameters = sub(parameter_set, "ssv:Parameters")
            for p_name, (p_type, value, unit) in spec.parameters.items():
                parameter = sub(parameters, "ssv:Parameter", name=p_name)
                sub(parameter, f"ssv:{p_type}", value=_text(p_type, value),
                    unit=unit if p_type == "Real" else None)
    links = sub(system, "ssd:Connections")
    for c in connections:
        sub(links, "ssd:Connection", startElement=c.start_element,
            startConnector=c.start_connector, endElement=c.end_element,
            endConnector=c.end_connector)
    unit_list = sub(root, "ssd:Units")
    for u_name, exponents in units.items():
        unit = sub(unit_list, "ssc:Unit", name=u_name)
        sub(unit, "ssc:BaseUnit", **{k: str(v) for k, v in exponents.items()})
    experiment = sub(root, "ssd:DefaultExperiment", startTime="0.0", stopTime=repr(stop_time_s))
    annotation = sub(sub(experiment, "ssd:Annotations"), "ssc:Annotation", type=OSP_ANNOTATION)
    # the osp prefix is declared on the root: libcosim reads the Algorithm element's attributes
    # (an xmlns among them) as an algorithm of its own and refuses it
    sub(sub(annotation, "osp:Algorithm"), "osp:FixedStepAlgorithm", baseStepSize=repr(step_size_s))
    validate_ssd(root, "the system written")
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def write_ssp(out: Path, ssd: bytes, fmus: list[Path]) -> Path:
    """An SSP archive at ``out``: ``SystemStructure.ssd`` and each FMU under ``resources/``,
    written to a temporary name and renamed when complete."""
    from railride.fmi.bridge import write_reproducible_zip

    entries = {SSD_NAME: ssd}
    for fmu in fmus:
        entries[f"resources/{fmu.name}"] = Path(fmu).read_bytes()
    out.parent.mkdir(parents=True, exist_ok=True)
    write_reproducible_zip(entries, out)
    return out


# -- reading ----------------------------------------------------------------------------------

def _local(element) -> str:
    return element.tag.rsplit("}", 1)[-1]


def _parameter_set(node, where: str) -> dict[str, tuple[str, str]]:
    out = {}
    for parameter in node.findall("ssv:Parameters/ssv:Parameter", NS):
        name = parameter.get("name")
        typed = [child for child in parameter if _local(child) in TYPES]
        if not typed:
            raise UserError(f"{where}: parameter {name!r} has a type railride cannot set "
                            f"(one of {', '.join(TYPES)})")
        out[name] = (_local(typed[0]), typed[0].get("value"))
    return out


def read_ssp(path: str | Path) -> SspSystem:
    """Read and check an SSP archive (see the module docstring for what is supported).

    Raises :class:`~railride.errors.UserError` in one line naming the element at fault: a
    file that is no SSP, an SSD that is not valid SSP 1.0, a component whose FMU is not in the
    archive, a connection to a component or connector the SSD does not declare. The FMUs
    themselves are checked against the connectors by :func:`railride.fmi.cosim.open_system`.
    """
    from lxml import etree

    path = Path(path)
    where = str(path)
    try:
        with zipfile.ZipFile(path) as archive:
            members = set(archive.namelist())
            if SSD_NAME not in members:
                raise UserError(f"{where}: not an SSP archive: it has no {SSD_NAME}")
            ssd = archive.read(SSD_NAME)
            ssv_texts = {name: archive.read(name) for name in members if name.endswith(".ssv")}
    except zipfile.BadZipFile:
        raise UserError(f"{where}: not an SSP archive (not a zip file)") from None
    try:
        root = etree.fromstring(ssd)
    except etree.XMLSyntaxError as exc:
        raise UserError(f"{where}: {SSD_NAME} is not XML: {exc}") from None
    validate_ssd(root, where)
    system = root.find("ssd:System", NS)
    if system.find("ssd:Connectors", NS) is not None:
        raise UserError(f"{where}: system {system.get('name')!r} has connectors of its own; "
                        "railride cosim runs closed systems of FMUs")
    components = []
    for element in system.findall("ssd:Elements/*", NS):
        kind, name = _local(element), element.get("name")
        if kind != "Component":
            raise UserError(f"{where}: element {name!r} is a {kind}; railride cosim runs "
                            "components only (no nested systems)")
        if element.get("type", FMU_TYPE) != FMU_TYPE:
            raise UserError(f"{where}: component {name!r} is of type {element.get('type')!r}; "
                            f"railride cosim runs FMUs ({FMU_TYPE})")
        source = element.get("source")
        member = posixpath.normpath(source)
        if member not in members:
            raise UserError(f"{where}: component {name!r}: its FMU {source!r} is not in the "
                            "archive")
        connectors = {}
        for c in element.findall("ssd:Connectors/ssd:Connector", NS):
            typed = [child for child in c if _local(child) in TYPES + ("Enumeration", "Binary")]
            c_type = _local(typed[0]) if typed else None
            connectors[c.get("name")] = Connector(c.get("name"), c.get("kind"), c_type,
                                                  typed[0].get("unit") if typed else None)
        parameters: dict[str, tuple[str, str]] = {}
        for binding in element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            b_where = f"{where}: component {name!r}"
            if binding.find("ssd:ParameterMapping", NS) is not None:
                raise UserError(f"{b_where}: parameter mappings are not supported")
            prefix = binding.get("prefix")
            if prefix:
                raise UserError(f"{b_where}: parameter binding prefixes are not supported")
            ssv_source = binding.get("source")
            if ssv_source is not None:
                ssv_member = posixpath.normpath(ssv_source)
                if ssv_member not in ssv_texts:
                    raise UserError(f"{b_where}: its parameter values {ssv_source!r} are not in "
                                    "the archive")
                parameters.update(_parameter_set(etree.fromstring(ssv_texts[ssv_member]), b_where))
            else:
                for p_set in binding.findall("ssd:ParameterValues/ssv:ParameterSet", NS):
                    parameters.update(_parameter_set(p_set, b_where))
        components.append(Component(name, member, connectors, parameters))
    names = [c.name for c in components]
    if len(set(names)) != len(names):
        raise UserError(f"{where}: two components named {next(n for n in names if names.count(n) > 1)!r}")
    by_name = {c.name: c for c in components}
    connections = []
    for link in system.findall("ssd:Connections/ssd:Connection", NS):
        c = Connection(link.get("startElement"), link.get("startConnector"),
                       link.get("endElement"), link.get("endConnector"))
        if any(_local(child).endswith("Transformation") for child in link):
            raise UserError(f"{where}: connection {c}: transformations are not supported")
        for element, connector in ((c.start_element, c.start_connector),
                                   (c.end_element, c.end_connector)):
            if element is None:
                raise UserError(f"{where}: connection {c}: connections to the system's own "
                                "connectors are not supported")
            if element not in by_name:
                raise UserError(f"{where}: connection {c}: no component {element!r}")
            if connector not in by_name[element].connectors:
                raise UserError(f"{where}: connection {c}: component {element!r} has no "
                                f"connector {connector!r}")
        connections.append(c)
    start, stop, step = 0.0, None, None
    experiment = root.find("ssd:DefaultExperiment", NS)
    if experiment is not None:
        start = float(experiment.get("startTime", "0"))
        stop = float(experiment.get("stopTime")) if experiment.get("stopTime") else None
        fixed = experiment.find("ssd:Annotations/ssc:Annotation/osp:Algorithm/"
                                "osp:FixedStepAlgorithm", NS)
        if fixed is not None:
            step = float(fixed.get("baseStepSize"))
    return SspSystem(path, hashlib.sha256(path.read_bytes()).hexdigest(), root.get("name"),
                     tuple(components), tuple(connections), ssd, start, stop, step)


# -- the vehicle with its skyhook controller ---------------------------------------------------

#: the system's component names
VEHICLE, CONTROLLER = "vehicle", "controller"


def skyhook_connections() -> list[Connection]:
    """Velocities above the pivots to the controller, its forces to the vehicle's actuators."""
    from railride_model.skyhook import SKYHOOK_INPUTS, SKYHOOK_OUTPUTS

    return ([Connection(VEHICLE, name, CONTROLLER, name) for name in SKYHOOK_INPUTS]
            + [Connection(CONTROLLER, name, VEHICLE, name) for name in SKYHOOK_OUTPUTS])


def write_skyhook_ssp(out: Path, vehicle_fmu: Path, skyhook_fmu: Path,
                      vehicle_parameters: Mapping[str, object],
                      controller_parameters: Mapping[str, object], *,
                      step_size_s: float, stop_time_s: float) -> Path:
    """The SSP of the vehicle and its skyhook controller, with these parameter values bound.

    The components declare every output of their FMU and the inputs that are connected; each
    parameter value carries its FMU variable's type and unit.
    """
    from fmpy import read_model_description

    from railride_model.fmi import UNIT_DEFINITIONS

    connections = skyhook_connections()
    specs = []
    for name, fmu, values in ((VEHICLE, vehicle_fmu, vehicle_parameters),
                              (CONTROLLER, skyhook_fmu, controller_parameters)):
        variables = {v.name: v for v in read_model_description(str(fmu)).modelVariables}
        connected = {c.end_connector for c in connections if c.end_element == name}
        connectors = tuple((v.name, v.causality, "Integer" if v.type == "Enumeration" else v.type,
                            v.unit) for v in variables.values()
                           if v.causality == "output" or v.name in connected)
        parameters = {p: (variables[p].type, value, variables[p].unit)
                      for p, value in values.items()}
        specs.append(ComponentSpec(name, Path(fmu), connectors, parameters))
    if Path(vehicle_fmu).name == Path(skyhook_fmu).name:
        raise UserError(f"the vehicle's and the controller's FMUs must have different file "
                        f"names (both go to resources/); both are {Path(vehicle_fmu).name}")
    ssd = build_ssd("vehicle_with_skyhook", specs, connections, UNIT_DEFINITIONS,
                    step_size_s=step_size_s, stop_time_s=stop_time_s)
    return write_ssp(out, ssd, [vehicle_fmu, skyhook_fmu])
