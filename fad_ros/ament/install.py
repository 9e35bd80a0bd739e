"""Put the ament index entry, package.xml and the `lib/fad/` executables under this
Python's prefix (a venv's), as pyproject.toml's `[tool.setuptools.data-files]` lists them.

    python fad_ros/ament/install.py

A wheel install does this itself; an editable one (`pip install -e`, the Makefile's) leaves
data files out, so `make` runs this after it. Idempotent."""

from __future__ import annotations

import shutil
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def install(prefix: Path = Path(sys.prefix)) -> list[Path]:
    table = tomllib.loads((ROOT / "pyproject.toml").read_text())
    placed = []
    for folder, files in table["tool"]["setuptools"]["data-files"].items():
        (prefix / folder).mkdir(parents=True, exist_ok=True)
        for name in files:
            placed.append(Path(shutil.copy2(ROOT / name, prefix / folder)))
    return placed


if __name__ == "__main__":
    print(f"ament: {len(install())} files under {sys.prefix}")
