"""Output paths checked before any work: a run or an analysis never ends in a failed save.

A file's folder must exist and be writable (a file is made there and removed, to know),
and the file must not be a folder; a plot's
suffix must be a format matplotlib writes. A folder asked for (`--out DIR`, `--plots DIR`)
may be created, but only that one: its parent must exist.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["OutputError", "check_file", "check_folder", "plot_formats", "quiet_on_closed_pipe"]


class OutputError(ValueError):
    """An output path fad cannot write; the message is one line naming the option."""


def plot_formats() -> list[str]:
    """Suffixes matplotlib can save to (png, pdf, svg, ...)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    return sorted(FigureCanvasAgg.get_supported_filetypes())


def _shown(path: Path | str) -> str:
    """A path as an error line shows it: quoted if it holds a newline or another control."""
    text = str(path)
    return text if text.isprintable() else repr(text)


def _named(text: str, option: str, what: str) -> Path:
    if not text:
        raise OutputError(f"{option} needs a {what} name")
    if "\x00" in text:
        raise OutputError(f"{option} {_shown(text)}: a path cannot hold a NUL byte")
    return Path(text)


def _writable_folder(folder: Path, option: str, what: Path) -> None:
    if not folder.is_dir():
        raise OutputError(f"{option} {_shown(what)}: folder {_shown(folder)} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {_shown(what)}: folder {_shown(folder)} is not writable")
    try:  # access() says yes to root, and /proc or a read-only mount still refuse
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise OutputError(f"{option} {_shown(what)}: folder {_shown(folder)} is not writable "
                          f"({exc.strerror or exc})") from None


def check_file(path: str | os.PathLike, option: str, plot: bool = False) -> Path:
    """`path` as a file fad may write (ValueError subclass OutputError if not)."""
    target = _named(os.fspath(path), option, "file")
    if target.is_dir():
        raise OutputError(f"{option} {_shown(target)}: is a folder, not a file")
    _writable_folder(target.parent, option, target)
    if target.exists() and not os.access(target, os.W_OK):
        raise OutputError(f"{option} {_shown(target)}: file is not writable")
    if plot:
        suffix = target.suffix.lstrip(".").lower()
        formats = plot_formats()
        if suffix not in formats:
            raise OutputError(f"{option} {_shown(target)}: {_shown(target.suffix or '(none)')} "
                              f"is not a plot format (one of: {', '.join(formats)})")
    return target


def check_folder(path: str | os.PathLike, option: str) -> Path:
    """`path` as a folder fad may write into: an existing writable folder, or a new one
    in an existing writable folder (created by the caller when it writes)."""
    target = _named(os.fspath(path), option, "folder")
    if target.exists():
        if not target.is_dir():
            raise OutputError(f"{option} {_shown(target)}: exists and is not a folder")
        _writable_folder(target, option, target)
    else:
        _writable_folder(target.parent, option, target)
    return target


def quiet_on_closed_pipe(write) -> bool:
    """Run `write()` (prints to stdout) and flush; False if the reader closed the pipe
    (`| head`), after which stdout goes to /dev/null so that exit itself stays quiet."""
    import sys
    try:
        write()
        sys.stdout.flush()
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return False
    return True
