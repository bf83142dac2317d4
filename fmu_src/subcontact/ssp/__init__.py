"""SSP 1.0 and 2.0 export and import of a scenario's system (``subcontact export-ssp SCENARIO OUT.ssp
[--ssp 1|2]``, ``subcontact run SYSTEM.ssp [--scenario FILE]``).

The archive holds ``SystemStructure.ssd`` (components reference -> controller -> plant with their
connectors and units, the connections, DefaultExperiment with the OSP fixed-step annotation that
libcosim reads), the FMUs under ``resources/``, and the scenario's parameter values as one SSV parameter
set per component (``resources/<component>.ssv``), bound to its component with a ParameterBinding.
Written with lxml; validated in the tests against the SSP 1.0 and 2.0 schemas shipped by
``pyssp-standard``. SSP 2.0 also describes FMI 3.0 components (arrays, clocks, their types; :mod:`.v2`).
What SSP has no element for is written as annotations of type ``org.subcontact`` (ignored by other
tools): a connection's ``delayed`` flag, a component's role and own step, the run's name.

Import (:func:`read_ssp`) runs an SSP 1.0 or 2.0 archive in our master: components (FMUs inside the
archive), connections, parameter sets (``.ssv`` files and inline ParameterValues bound with
ParameterBinding), DefaultExperiment (start, stop; the step from the OSP FixedStepAlgorithm annotation).
What we cannot do is refused by name, never skipped: nested systems, signal dictionaries, parameter
mappings, connection transformations (LinearTransformation and the mappings), connections to the
system's own connectors (but for a component's clock to a System clock connector, SSP 2.0), components
that are not FMUs, parameter bindings with a prefix, parameter values whose unit differs from the FMU's
(no unit conversion).

The package: ``common`` (namespaces, annotations, the error), ``export`` and ``load`` (import), ``v2``
(what SSP 2.0 adds).
"""

from __future__ import annotations

from .common import ANNOTATION, NS, SC_NS, SspError
from .export import export_ssp, ssd_tree, ssv_tree
from .load import SSP_LIMIT, XML_LIMIT, read_ssp, ssp_scenario, ssv_values

__all__ = ["export_ssp", "NS", "ssd_tree", "ssv_tree", "read_ssp", "SspError", "ssp_scenario", "ssv_values",
           "ANNOTATION", "SC_NS", "SSP_LIMIT", "XML_LIMIT"]
