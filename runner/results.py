"""Run directories: ``results/<scenario>/<UTC timestamp>/``, written atomically, never overwritten.

A run is written into a hidden ``.<timestamp>.partial`` sibling and renamed into place only when
everything succeeded; a failed or interrupted run leaves no directory that looks complete (its
partial directory is removed).  Timestamps that collide get a ``-2``, ``-3`` suffix.
"""

from __future__ import annotations

import datetime as _dt
import os
import shutil
from pathlib import Path


class RunDirError(Exception):
    """The place of a scenario's runs is taken by something that is not a directory: one line, exit 2."""

    exit_code = 2


def check_run_parent(root: Path, scenario_name: str) -> Path:
    """``root/<scenario>``, where the scenario's runs go, if it is a directory or can be made one; else
    :class:`RunDirError` naming the path.  Commands call it before their work; :class:`RunDir` again."""
    p = Path(root) / scenario_name
    if (p.exists() or p.is_symlink()) and not p.is_dir():
        raise RunDirError(f"{p}: exists and is not a directory; the runs of scenario {scenario_name!r} go in a "
                          "directory of that name (move the file away, or choose another --results)")
    return p


class RunDir:
    """Context manager: ``with RunDir(root, name) as run: write into run.path``; ``run.final`` after."""

    def __init__(self, root: Path, scenario_name: str, stamp: str | None = None):
        if "/" in scenario_name or scenario_name.startswith(".") or not scenario_name:
            raise ValueError(f"bad scenario name {scenario_name!r}")
        self.parent = Path(root) / scenario_name
        self.stamp = stamp or _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%SZ")
        self.path: Path = self.parent / f".{self.stamp}.{os.getpid()}.partial"
        self.final: Path | None = None
        self._made: list[Path] = []  # the directories above the run that entering made (deepest first)

    def __enter__(self) -> RunDir:
        check_run_parent(self.parent.parent, self.parent.name)
        up = self.parent
        while not up.exists() and up != up.parent:
            self._made.append(up)
            up = up.parent
        self.parent.mkdir(parents=True, exist_ok=True)
        self.path.mkdir()
        return self

    def remove_made_dirs(self) -> None:
        """After a failure: remove the directories entering made (``results/<scenario>``, a new results root)
        while they are empty, so that a failed first run leaves nothing behind."""
        for d in self._made:
            try:
                d.rmdir()
            except OSError:  # another run's directory is there now, or it was never made
                return

    def copy_input(self, src: str | Path, name: str) -> None:
        shutil.copyfile(src, self.path / name)

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is not None:
            shutil.rmtree(self.path, ignore_errors=True)
            self.remove_made_dirs()
            return False
        n = 1
        final = self.parent / self.stamp
        while final.exists():
            n += 1
            final = self.parent / f"{self.stamp}-{n}"
        os.rename(self.path, final)
        self.final = final
        return False


def pid_alive(pid: int) -> bool:
    """True while process ``pid`` exists on this machine (another user's process counts as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
