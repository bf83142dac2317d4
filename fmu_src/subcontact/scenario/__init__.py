"""Scenario files (TOML): load, validate, resolve. The schema is documented in scenarios/README.md.

Every error is a :class:`ScenarioError` listing every problem found, one line each, naming the file
(or the ``--set`` that gave the value), the key and the problem. Unknown keys are rejected. Angles are
radians inside; in the file, angle values carry a ``_deg`` suffix (degrees) or are given in radians
under the plain key, never both.

The package: ``model`` (the dataclasses and the schema's names), ``load`` (reading and validating, with
the one input reader :mod:`subcontact.reader`), ``systems`` (components and connections),
``overrides`` (``--set`` and dict overrides), ``stability`` (the sampled force loop and the step
check), ``texts`` (figure texts checked as matplotlib lays them out).
"""

from __future__ import annotations

from .load import check_text, load_scenario, scenario_from_data, with_overrides
from .model import (
                    BUILTIN_FMUS,
                    CHANNELS,
                    CONTROLLERS,
                    MAX_DESCRIPTION,
                    MAX_LABEL,
                    MAX_NAME,
                    MAX_RESULT_BYTES,
                    PITCH_LIMIT,
                    ROLES,
                    SLIDING_FORCE_LOOP,
                    ComponentSpec,
                    ConnectionSpec,
                    DictOverride,
                    RunSpec,
                    Scenario,
                    ScenarioError,
                    SystemSpec,
)
from .overrides import apply_overrides, apply_overrides_dict
from .stability import (
                    check_step,
                    compliant_loop,
                    force_bound,
                    force_loop_inputs,
                    realistic_force_loop,
                    sliding_loop,
                    step_multiple,
)
from .systems import default_system
from .texts import check_figure_texts

__all__ = ["Scenario", "RunSpec", "ScenarioError", "load_scenario", "scenario_from_data",
           "with_overrides", "apply_overrides_dict",
           "apply_overrides", "compliant_loop", "CONTROLLERS", "ComponentSpec", "ConnectionSpec", "SystemSpec",
           "BUILTIN_FMUS", "ROLES", "default_system", "DictOverride", "check_step", "force_bound", "force_loop_inputs",
           "realistic_force_loop", "sliding_loop", "step_multiple", "check_figure_texts", "check_text", "CHANNELS",
           "MAX_DESCRIPTION", "MAX_LABEL", "MAX_NAME", "MAX_RESULT_BYTES", "PITCH_LIMIT", "SLIDING_FORCE_LOOP"]
