"""Which MCAP files make a bag, as its metadata.yaml lists them, and what it says of them.

A rosbag2 folder is the files its metadata.yaml names, in order (a split bag has several);
another .mcap beside them (an old run, a copy) is not the bag. Without metadata.yaml (a
bag never closed) a folder's one .mcap is read; with several, which one is the run cannot
be known, and the user is asked to name it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from fad_msgs_py.safe_yaml import load_path

__all__ = ["BagError", "BagFiles", "bag_files"]


class BagError(Exception):
    """A bag that cannot be read at all; the message is one line."""


@dataclass
class BagFiles:
    files: list[Path]
    info: dict[str, Any] | None  # metadata.yaml's rosbag2_bagfile_information, if readable

    def listed_count(self, file: Path) -> int | None:
        """The message count metadata.yaml gives `file`, if it gives one."""
        for entry in (self.info or {}).get("files") or []:
            if isinstance(entry, dict) and entry.get("path") == file.name:
                count = entry.get("message_count")
                return count if isinstance(count, int) else None
        return None


def _metadata(folder: Path, problems: list[str]) -> dict[str, Any] | None:
    path = folder / "metadata.yaml"
    if not path.is_file():
        return None
    try:
        info = load_path(path)["rosbag2_bagfile_information"]
        listed = info["relative_file_paths"]
        if not isinstance(listed, list) or not all(isinstance(x, str) for x in listed):
            raise TypeError("relative_file_paths is not a list of names")
        return info
    except (KeyError, TypeError, ValueError, OSError, yaml.YAMLError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        problems.append(f"metadata.yaml unreadable ({reason[:120]}): it cannot say which "
                        "files make the bag")
        return {}


def bag_files(path: str | Path, problems: list[str]) -> BagFiles:
    """The bag at `path` (a folder, or one .mcap file); what is wrong with its files and
    its metadata is added to `problems`; BagError if there is nothing to read."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"no bag at {path}")
    if path.is_file():
        info = _metadata(path.parent, [])  # the folder's, if it is one: for the counts
        return BagFiles([path], info if info and path.name in info["relative_file_paths"]
                        else None)
    info = _metadata(path, problems)
    found = sorted(path.glob("*.mcap"))
    if info:
        listed = [path / name for name in info["relative_file_paths"]]
        problems.extend(f"metadata.yaml lists {f.name}, which is not in the folder"
                        for f in listed if not f.is_file())
        problems.extend(f"{f.name} is not one of the bag's files (metadata.yaml lists "
                        f"{', '.join(x.name for x in listed) or 'none'}): not read"
                        for f in found if f not in listed)
        files = [f for f in listed if f.is_file()]
        if not files:
            raise BagError(f"none of the files metadata.yaml lists is in {path}")
        return BagFiles(files, info)
    if not found:
        raise BagError(f"no .mcap file in {path}")
    if len(found) > 1:
        raise BagError(f"{path} has {len(found)} .mcap files ({', '.join(f.name for f in found)})"
                       " and no readable metadata.yaml to say which make the bag: give the "
                       "file to read")
    if info is None:
        problems.append("no metadata.yaml: the bag was not closed (recovering the MCAP "
                        "records written before the recorder stopped)")
    return BagFiles(found, None)
