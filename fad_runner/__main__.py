"""`python -m fad_runner`: the same as `launch_fad.py` (the composed child runs this way)."""

import sys

from fad_runner.main import entry

sys.exit(entry())
