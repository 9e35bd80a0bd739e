"""Named scenarios: YAML parameter sets shipped with fad (fad_msgs_py/scenarios/NAME.yaml)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fad_msgs_py.safe_yaml import load_path
from fad_msgs_py.params import ParamError, load_file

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


def load_scenario(name: str) -> dict[str, Any]:
    return load_file(scenario_path(name))
