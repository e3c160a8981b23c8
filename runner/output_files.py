"""New output files and directories: checked before the work, written whole or not at all, never over a
user's file.

``check_new_file`` runs before a command does its work, so that a bad ``--out`` costs nothing: it must
not exist and its directory must exist and be writable.  ``write_new_file`` writes through a temporary
file in the same directory and links it into place (``os.link`` fails rather than replace a file that
appeared meanwhile), with the user's usual permissions (``mkstemp`` creates 0600).
``check_results_root`` is the same check for a ``--results`` directory, which is created when missing.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path


class OutputError(Exception):
    """A bad output path: one line, exit status 2."""

    exit_code = 2


def check_new_file(path: str | os.PathLike, option: str = "--out") -> Path:
    """``path`` as a Path if a new file can be written there; else :class:`OutputError` naming ``option``."""
    p = Path(path)
    if p.exists() or p.is_symlink():
        raise OutputError(f"{p}: exists; not overwritten (choose another {option})")
    parent = p.parent
    if not parent.is_dir():
        what = "is not a directory" if parent.exists() else "does not exist"
        raise OutputError(f"{p}: {option}: the directory {parent} {what}; allowed: a new file in an existing directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{p}: {option}: the directory {parent} is not writable")
    return p


def check_results_root(path: str | os.PathLike, option: str = "--results") -> Path:
    """A results root: a directory, or a path where one can be made (its nearest existing parent a directory)."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputError(f"{p}: {option}: exists and is not a directory; allowed: a directory (made if missing)")
    up = p
    while not up.exists():
        up = up.parent
    if not up.is_dir():
        raise OutputError(f"{p}: {option}: {up} is not a directory; allowed: a directory (made if missing)")
    return p


def chmod_default(path: str | os.PathLike) -> None:
    """Give a file made by ``mkstemp`` (0600) the user's usual permissions (0666 & ~umask)."""
    um = os.umask(0)
    os.umask(um)
    os.chmod(path, 0o666 & ~um)


def write_new_file(path: str | os.PathLike, write: Callable, mode: str = "w", option: str = "--out") -> Path:
    """Write a new file whole: ``write(fh)`` into a temporary sibling, then link it into place."""
    p = check_new_file(path, option)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    try:
        with os.fdopen(fd, mode) as fh:
            write(fh)
        chmod_default(tmp)
        try:
            os.link(tmp, p)
        except FileExistsError:
            raise OutputError(f"{p}: exists; not overwritten (choose another {option})") from None
    finally:
        os.unlink(tmp)
    return p
