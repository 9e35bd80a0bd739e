"""The README and the code say the same thing; public functions are documented."""

import importlib
import inspect
from pathlib import Path

import pytest

from fad_msgs_py.params import markdown_table
from fad_msgs_py.scenarios import describe, scenario_names

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
PARAMETERS = (ROOT / "docs" / "parameters.md").read_text()


def test_the_parameter_page_holds_the_schema_table():
    assert markdown_table() in PARAMETERS


def test_the_parameter_page_lists_every_scenario():
    for name in scenario_names():
        assert f"| `{name}` | {describe(name)} |" in PARAMETERS


def test_every_page_the_readme_links_exists_and_the_readme_stays_short():
    import re
    links = re.findall(r"\]\(([^)#]+\.md)\)", README)
    assert len(links) >= 8
    for link in links:
        assert (ROOT / link).is_file(), link
    assert len(README.splitlines()) <= 150


def test_readme_gives_the_two_commands():
    assert "make run" in README and "make test" in README


@pytest.mark.parametrize("module", [
    "fad_analysis.theory.characteristic", "fad_analysis.theory.routh", "fad_analysis.theory.single_delay",
    "fad_analysis.theory.equal_delay", "fad_analysis.theory.rekasius", "fad_analysis.theory.independent",
    "fad_analysis.theory.spectrum", "fad_analysis.theory.sampled", "fad_analysis.theory.simulate",
    "fad_analysis.theory.scheme", "fad_human_model.arm", "fad_core.trajectory",
    "fad_human_model.delay_queue", "fad_plant_sim.plant", "fad_control.controller",
    "fad_msgs_py.params", "fad_msgs_py.safe_yaml", "fad_analysis.theory.argument",
    "fad_analysis.theory.budget", "fad_core.tick"])
def test_public_api_has_docstrings_and_no_rclpy(module):
    mod = importlib.import_module(module)
    assert mod.__doc__, module
    for name in mod.__all__:
        item = getattr(mod, name)
        if inspect.isfunction(item) or inspect.isclass(item):
            assert item.__doc__ or name.isupper(), f"{module}.{name}"
    source = inspect.getsource(mod)
    assert "import rclpy" not in source and "from rclpy" not in source
