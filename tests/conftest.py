import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from fad_msgs_py.params import defaults


def _clean_zombie_shared_memory() -> None:
    """Remove Fast DDS shared-memory segments and ports whose owner is gone.

    The graph tests SIGKILL and SIGSTOP nodes on purpose, and each killed participant leaves
    its segments behind in /dev/shm (about 500 here after a day of runs); `fastdds shm
    clean` removes only those no live process holds a lock on, so other programs' DDS on
    this machine are left alone.
    """
    tool = Path(sys.executable).with_name("fastdds")
    tool = str(tool) if tool.exists() else shutil.which("fastdds")
    if tool and os.path.isdir("/dev/shm"):
        subprocess.run([tool, "shm", "clean"], capture_output=True, timeout=60)


# Files whose tests start ROS graphs (runner, nodes, probes): `make test` runs them on
# their own, after the rest has run on both cores, so that no other test takes CPU from
# a graph on the wall clock.
GRAPH_FILES = {"test_faults.py", "test_graph_lockstep.py", "test_graph_realtime.py",
               "test_recording.py", "test_two_hosts.py", "test_play.py"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name in GRAPH_FILES:
            item.add_marker(pytest.mark.graph)


@pytest.fixture(scope="session", autouse=True)
def clean_shared_memory():
    _clean_zombie_shared_memory()
    yield
    _clean_zombie_shared_memory()


@pytest.fixture
def paper():
    """The paper's parameters (section 5) with d1 = d2 = 40 ms."""
    return defaults()
