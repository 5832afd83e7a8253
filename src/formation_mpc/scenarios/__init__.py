"""Scenarios: the YAML file format, its validation, and the paper's scenarios as package data.

>>> from formation_mpc.scenarios import load_scenario
>>> scenario = load_scenario("paper-fig2")
>>> scenario.model, scenario.mpc.horizon
('l-psi', 2.0)
"""

from __future__ import annotations

from formation_mpc.scenarios.expr import parse_number
from formation_mpc.scenarios.registry import (
    list_scenarios,
    load_scenario,
    load_scenario_file,
    load_scenario_text,
    registered_names,
    scenario_from_dict,
)
from formation_mpc.scenarios.schema import (
    LEADER_PATHS,
    LEADER_PREVIEWS,
    MODEL_NAMES,
    N_FOLLOWERS,
    N_STATES,
    PATTERN_TYPES,
    SOLVERS,
    STATE_NAMES,
    TEAM_MODEL,
    DisturbancesConfig,
    Scenario,
    validate_scenario,
)

__all__ = [
    "LEADER_PATHS",
    "LEADER_PREVIEWS",
    "MODEL_NAMES",
    "N_FOLLOWERS",
    "N_STATES",
    "PATTERN_TYPES",
    "SOLVERS",
    "STATE_NAMES",
    "TEAM_MODEL",
    "DisturbancesConfig",
    "Scenario",
    "list_scenarios",
    "load_scenario",
    "load_scenario_file",
    "load_scenario_text",
    "parse_number",
    "registered_names",
    "scenario_from_dict",
    "validate_scenario",
]
