"""A scenario as TOML text again: the canonical form that run manifests record.

:func:`scenario_toml` writes every section and key of a :class:`mission.scenario.Scenario` in
declaration order, one ``key = value`` per line (floats as Python's shortest round-trip repr,
which is valid TOML), so ``parse_scenario(scenario_toml(s)) == s`` for every valid scenario and the
text's digest identifies the scenario whatever file, comments or layout it came from.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from typing import Any

from mission.scenario import Scenario


def scenario_toml(scenario: Scenario) -> str:
    """The canonical TOML text of ``scenario`` (no comments; sections in declaration order)."""
    lines: list[str] = []
    for section in dataclasses.fields(Scenario):
        if section.name == "source":
            continue
        table = getattr(scenario, section.name)
        lines.append(f"[{section.name}]")
        lines += [f"{f.name} = {_toml_value(getattr(table, f.name))}" for f in dataclasses.fields(table)]
        lines.append("")
    return "\n".join(lines)


def scenario_digest(scenario: Scenario) -> str:
    """SHA-256 (hex) of :func:`scenario_toml`: equal scenarios have equal digests."""
    return hashlib.sha256(scenario_toml(scenario).encode("utf-8")).hexdigest()


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string: JSON's escapes are TOML's
    raise TypeError(f"a scenario value of type {type(value).__name__} has no TOML form: {value!r}")
