"""A non-editable install holds every package and the scenarios' data; either install is
found by ROS's own tools (the ament index: `ros2 run fad NODE`, `ros2 pkg executables fad`)."""

import os
import subprocess
import sys
import zipfile
from pathlib import Path

from graph_support import ROOT

EXECUTABLES = ("fad_human", "fad_plant", "fad_controller", "fad_analysis", "launch_fad")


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
        executables = {Path(info.filename).name for info in archive.infolist()
                       if info.filename.startswith("fad-0.1.0.data/data/lib/fad/")
                       and info.external_attr >> 16 & 0o111}
    assert executables == set(EXECUTABLES)
    assert {"fad-0.1.0.data/data/share/fad/package.xml",
            "fad-0.1.0.data/data/share/ament_index/resource_index/packages/fad"} <= set(names)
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


def test_the_ament_index_finds_the_package_and_its_executables():
    """What `ros2 run fad NODE` and `ros2 pkg executables fad` do, with the same wheels'
    ament_index_python: the package under this venv's prefix, its lib/fad/ executables,
    and one of them run through its shim (to this prefix's Python)."""
    env = {**os.environ, "AMENT_PREFIX_PATH": sys.prefix}
    code = ("from ament_index_python.packages import get_package_prefix as p; import os; "
            "print(p('fad')); print(' '.join(sorted(os.listdir(p('fad') + '/lib/fad'))))")
    found = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           env=env, timeout=60)
    assert found.returncode == 0, found.stderr
    prefix, listed = found.stdout.split("\n")[:2]
    assert Path(prefix) == Path(sys.prefix) and listed.split() == sorted(EXECUTABLES)
    ran = subprocess.run([f"{prefix}/lib/fad/launch_fad", "--help"], capture_output=True,
                         text=True, timeout=60, cwd="/")
    assert ran.returncode == 0 and "usage: " in ran.stdout, ran.stderr
