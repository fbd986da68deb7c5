"""SSP 1.0 archives: write a system (and its FMUs) as an ``.ssp``, read an ``.ssp`` back as a system.

An SSP (System Structure and Parameterization, Modelica Association, version 1.0) is a zip
archive holding ``SystemStructure.ssd`` (components, connectors, connections, parameter
bindings, default experiment) and the FMUs under ``resources/``. It is how a robocosim
experiment travels to other co-simulation engines (libcosim, ecos, fmpy's ``simulate_ssp``)
and how their systems come to ours.

What is written (:func:`write_ssp`)

* one ``ssd:Component`` per component, ``source="resources/<fmu file>"``, with connectors
  for every Real/Integer/Boolean output and every *connected* input (kind, type, unit);
  unconnected inputs are left out because fmpy's ``simulate_ssp`` sets every input
  connector it finds and cannot resolve one without a connection;
* every connection; the units of the connectors in ``ssd:Units`` (SI base-unit exponents
  from the FMU's own ``UnitDefinitions``, else from :mod:`cosim.core.units`);
* the parameter values the system sets (``ComponentSpec.parameters``; defaults are the
  FMU's), as parameter bindings, inline or as ``parameters/<component>.ssv`` files, all in
  one parameter set named ``parameter_set`` (ecos applies a parameter set only by name);
* ``ssd:DefaultExperiment`` with start and stop time and the communication step as the
  Open Simulation Platform's annotation (``osp:FixedStepAlgorithm baseStepSize``, which
  libcosim reads; SSP 1.0 has no step element, and ecos takes the step as an argument);
* robocosim's own annotation (type ``robocosim``, namespace :data:`ROBOCOSIM_NS`): step,
  algorithm and an optional JSON document (``extra_annotation``) -- where a scenario and
  case came from; tracking, paper figures and claims are not part of a system and stay out.

What is read (:func:`read_ssp`): the same subset, from robocosim or any other tool, checked
against the SSP 1.0 XML schema and against each FMU's modelDescription; everything outside
it is refused with a one-line :class:`~cosim.core.errors.ConfigurationError` (docs/ssp.md lists
what and why). Archives are extracted only after every entry name was checked: no absolute
paths, no ``..``, no symbolic links, nothing outside the extraction folder.
"""

from cosim.io.ssp.common import (
                                 DEFAULT_PARAMETER_SET,
                                 OSP_NS,
                                 ROBOCOSIM_NS,
                                 SSC_NS,
                                 SSD_FILE,
                                 SSD_NS,
                                 SSV_NS,
                                 validate_ssd,
)
from cosim.io.ssp.read import LinearTransformation, SspSystem, opened_ssp, read_ssp
from cosim.io.ssp.write import write_ssp

__all__ = [
    "SSD_NS", "SSC_NS", "SSV_NS", "OSP_NS", "ROBOCOSIM_NS", "SSD_FILE", "DEFAULT_PARAMETER_SET",
    "LinearTransformation", "SspSystem", "write_ssp", "read_ssp", "opened_ssp", "validate_ssd",
]
