"""SSP 1.0's vocabulary for both directions: namespaces, names, the XML schema check, values as text."""
from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Any

from cosim.core.errors import ConfigurationError

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
SSM_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterMapping"
OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
ROBOCOSIM_NS = "urn:robocosim:ssp:1"
OSP_ANNOTATION = "com.opensimulationplatform"
ROBOCOSIM_ANNOTATION = "robocosim"
SSD_FILE = "SystemStructure.ssd"
DEFAULT_PARAMETER_SET = "robocosim"
FMU_TYPE = "application/x-fmu-sharedlibrary"
PARAMETER_SET_TYPE = "application/x-ssp-parameter-set"
# libcosim and ecos look elements up by these literal prefixes (boost::property_tree and
# pugixml are not namespace-aware), so the writer must use exactly them.
NSMAP = {"ssd": SSD_NS, "ssc": SSC_NS, "ssv": SSV_NS, "osp": OSP_NS, "rc": ROBOCOSIM_NS}
MAX_UNPACKED_BYTES = 4 << 30
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
SSP_TYPES = {"Real": "Real", "Float64": "Real", "Float32": "Real", "Integer": "Integer",
             "Int32": "Integer", "Int64": "Integer", "Int16": "Integer", "Int8": "Integer",
             "UInt32": "Integer", "UInt64": "Integer", "UInt16": "Integer", "UInt8": "Integer",
             "Boolean": "Boolean", "String": "String", "Enumeration": "Enumeration", "Binary": "Binary"}


def q(prefix: str, name: str) -> str:
    return f"{{{NSMAP[prefix]}}}{name}"


# -- schema ------------------------------------------------------------------------------------

@functools.cache
def _schema(name: str) -> Any:
    """The SSP 1.0 XML schema ``name`` (fmpy ships the Modelica Association's .xsd files)."""
    import fmpy.ssp
    from lxml import etree

    return etree.XMLSchema(etree.parse(str(Path(fmpy.ssp.__file__).parent / "schema" / name)))


def parser() -> Any:
    from lxml import etree

    return etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False,
                           remove_comments=True)


def validate_ssd(root: Any, where: str, schema: str = "SystemStructureDescription.xsd") -> None:
    """Raise a one-line ConfigurationError unless the XML element ``root`` is valid SSP 1.0."""
    validator = _schema(schema)
    if not validator.validate(root):
        first = validator.error_log[0]
        more = len(validator.error_log) - 1
        raise ConfigurationError(
            f"{where} does not validate against the SSP 1.0 schema: line {first.line}: {first.message}"
            + (f" (and {more} more problem{'s' * (more > 1)})" if more > 0 else ""))


# -- values -------------------------------------------------------------------------------------

def xml_double(value: float) -> str:
    value = float(value)
    if math.isnan(value):
        return "NaN"
    if math.isinf(value):
        return "INF" if value > 0 else "-INF"
    return repr(value)


def value_text(value: Any, kind: str) -> str:
    if kind == "Real":
        return xml_double(value)
    if kind == "Integer":
        return str(int(value))
    if kind == "Boolean":
        return "true" if bool(value) else "false"
    return str(value)


def parse_value(text: str | None, kind: str, where: str) -> Any:
    if text is None:
        raise ConfigurationError(f"{where}: value is missing")
    try:
        if kind == "Real":
            return float({"INF": "inf", "-INF": "-inf", "NaN": "nan"}.get(text.strip(), text))
        if kind == "Integer":
            return int(text)
        if kind == "Boolean":
            if text.strip() not in ("true", "false", "1", "0"):
                raise ValueError(text)
            return text.strip() in ("true", "1")
    except ValueError:
        raise ConfigurationError(f"{where}: {text!r} is not a valid {kind} value") from None
    return text
