"""The command line's own failure modes: a reader that goes away, a file where a run directory goes."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from runner.results import RunDir, RunDirError, check_run_parent

REPO = Path(__file__).resolve().parents[1]


def test_a_closed_pipe_exits_quietly(tmp_path):
    """`ahrs-testbed ... | head`: the reader has gone when the command writes; no traceback, status 141."""
    files = [str(p) for p in sorted((REPO / "scenarios").glob("*.yaml"))]
    r, w = os.pipe()
    os.close(r)  # no reader at all: the first write to stdout fails with EPIPE
    try:
        proc = subprocess.run([sys.executable, "-m", "runner.cli", "validate", *files], stdout=w,
                              stderr=subprocess.PIPE, text=True, cwd=REPO, timeout=120)
    finally:
        os.close(w)
    assert proc.returncode == 141, proc.stderr
    assert proc.stderr == ""


def test_a_file_in_the_way_of_the_run_directory(tmp_path):
    """results/<scenario> is a file: one line naming it, nothing touched (it used to be a FileExistsError)."""
    mine = tmp_path / "x"
    mine.write_text("mine")
    with pytest.raises(RunDirError, match=f"^{mine}: exists and is not a directory") as exc:
        check_run_parent(tmp_path, "x")
    assert exc.value.exit_code == 2 and "\n" not in str(exc.value)
    with pytest.raises(RunDirError):
        with RunDir(tmp_path, "x"):
            raise AssertionError("entered")
    assert mine.read_text() == "mine" and sorted(p.name for p in tmp_path.iterdir()) == ["x"]
    (tmp_path / "y").symlink_to(tmp_path / "nowhere")  # a dangling link is no directory either
    with pytest.raises(RunDirError, match="exists and is not a directory"):
        check_run_parent(tmp_path, "y")
    assert check_run_parent(tmp_path, "z") == tmp_path / "z"  # to be made
