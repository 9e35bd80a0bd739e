import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import settings

from fad_msgs_py.params import defaults

# Fuzzed examples: the same ones at every `make test`, so that CI's time is the code's, not
# the draw's (one draw of 15 analysis inputs took 254 s in CI on 2026-12-21, under 16 s
# in the runs before and after it); `make test-all` draws new ones (FAD_FUZZ=random).
settings.register_profile("repeatable", derandomize=True)
settings.register_profile("random", derandomize=False)
settings.load_profile("random" if os.environ.get("FAD_FUZZ") == "random" else "repeatable")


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


# Markers (pyproject.toml): a test whose graph runs on the wall clock (realtime mode, a
# stall timed against a short timeout) carries @pytest.mark.wall, and `make test` runs it
# on its own after the rest has run on both cores, so that no other test takes CPU from
# it; lockstep graphs do not depend on the machine's speed and run beside the rest.
# @pytest.mark.slow: left to `make test-all` (docs/testing.md).


@pytest.fixture(scope="session", autouse=True)
def clean_shared_memory():
    _clean_zombie_shared_memory()
    yield
    _clean_zombie_shared_memory()


@pytest.fixture
def paper():
    """The paper's parameters (section 5) with d1 = d2 = 40 ms."""
    return defaults()
