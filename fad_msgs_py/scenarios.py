"""Named scenarios: YAML parameter sets shipped with fad (fad_msgs_py/scenarios/NAME.yaml)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fad_msgs_py.safe_yaml import load_path
from fad_msgs_py.params import ParamError, read_file, validate

__all__ = ["SCENARIO_DIR", "scenario_names", "scenario_path", "describe", "load_scenario"]

SCENARIO_DIR = Path(__file__).with_name("scenarios")


def scenario_names() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def scenario_path(name: str) -> Path:
    path = SCENARIO_DIR / f"{name}.yaml"
    if not path.is_file():
        raise ParamError(f"unknown scenario '{name}' (known: {', '.join(scenario_names())})")
    return path


def describe(name: str) -> str:
    return str(load_path(scenario_path(name)).get("description", ""))


def load_scenario(name: str, _within: tuple[str, ...] = ()) -> dict[str, Any]:
    """The scenario's parameters; one with `base: OTHER` is OTHER's with its own on top (the
    governed variants: the scenario they govern, plus the tracking and the governor)."""
    if name in _within:
        raise ParamError(f"scenario '{name}' is its own base (via {' -> '.join(_within)})")
    data = read_file(scenario_path(name))
    base = data.pop("base", None)
    data.pop("description", None)
    own = validate(data)
    if base is None:
        return own
    if not isinstance(base, str):
        raise ParamError(f"scenario '{name}': base must be a scenario name, not {base!r}")
    return {**load_scenario(base, (*_within, name)), **own}
