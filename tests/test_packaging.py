"""A non-editable install holds every package and the scenarios' data."""

import subprocess
import sys
import zipfile

from graph_support import ROOT


def test_a_built_wheel_holds_every_package_and_finds_the_scenarios(tmp_path):
    built = subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps",
                            "--no-build-isolation", "-q", "-w", str(tmp_path / "wheel")],
                           capture_output=True, text=True, timeout=300,
                           env={"PYTHONWARNINGS": "ignore::UserWarning", "PATH": "/usr/bin:/bin"})
    assert built.returncode == 0, built.stderr
    assert "Warning" not in built.stderr, built.stderr
    wheel = next((tmp_path / "wheel").glob("fad-*.whl"))
    with zipfile.ZipFile(wheel) as archive:
        names = archive.namelist()
        archive.extractall(tmp_path / "site")
    packages = {n.rsplit("/", 1)[0] for n in names if n.endswith("/__init__.py")}
    on_disk = {str(p.parent.relative_to(ROOT)) for p in ROOT.glob("fad_*/**/__init__.py")}
    assert packages == on_disk
    # imported from the unpacked wheel, away from the source tree
    code = ("from fad_msgs_py.scenarios import scenario_names, scenario_path; "
            "import fad_msgs_py; print(fad_msgs_py.__file__); "
            "print(len(scenario_names()), scenario_path('paper').is_file())")
    found = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           cwd=tmp_path, env={"PYTHONPATH": str(tmp_path / "site")},
                           timeout=60)
    assert found.returncode == 0, found.stderr
    where, result = found.stdout.strip().splitlines()
    assert where.startswith(str(tmp_path / "site"))
    count, exists = result.split()
    assert int(count) == len(list((ROOT / "fad_msgs_py" / "scenarios").glob("*.yaml")))
    assert exists == "True"
