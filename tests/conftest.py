import pytest

from fad_msgs_py.params import defaults


@pytest.fixture
def paper():
    """The paper's parameters (section 5) with d1 = d2 = 40 ms."""
    return defaults()
