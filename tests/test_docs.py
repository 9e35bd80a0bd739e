"""The README and the code say the same thing; public functions are documented."""

import importlib
import inspect
from pathlib import Path

import pytest

from fad_msgs_py.params import markdown_table
from fad_msgs_py.scenarios import describe, scenario_names

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def test_readme_parameter_table_is_the_schema():
    assert markdown_table() in README


def test_readme_lists_every_scenario():
    for name in scenario_names():
        assert f"| `{name}` | {describe(name)} |" in README


def test_readme_gives_the_two_commands():
    assert "make run" in README and "make test" in README


@pytest.mark.parametrize("module", [
    "fad_analysis.characteristic", "fad_analysis.routh", "fad_analysis.single_delay",
    "fad_analysis.equal_delay", "fad_analysis.rekasius", "fad_analysis.independent",
    "fad_analysis.spectrum", "fad_analysis.sampled", "fad_analysis.simulate",
    "fad_analysis.scheme", "fad_human_model.arm", "fad_human_model.trajectory",
    "fad_human_model.delay_queue", "fad_plant_sim.plant", "fad_control.controller",
    "fad_msgs_py.params", "fad_msgs_py.tick"])
def test_public_api_has_docstrings_and_no_rclpy(module):
    mod = importlib.import_module(module)
    assert mod.__doc__, module
    for name in mod.__all__:
        item = getattr(mod, name)
        if inspect.isfunction(item) or inspect.isclass(item):
            assert item.__doc__ or name.isupper(), f"{module}.{name}"
    source = inspect.getsource(mod)
    assert "import rclpy" not in source and "from rclpy" not in source
