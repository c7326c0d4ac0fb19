"""Shared by the Python tests: registers their run folders for the independent checker.

When FORMATION_CHECK_RUNS=<dir> is set (tests/run.sh sets it), the session's pytest base
temporary folder, where every `tmp_path` / `tmp_path_factory` of these tests lives, is appended
to <dir>/runs.txt as `dir<TAB>path` at the end of the session; `tests/checker/check_run.py
--registry <dir>/runs.txt` then checks every run folder below it (a folder with summary.json),
and counts those without one as skipped (docs/checker.md). pytest keeps the folder after the
session (it removes only folders of older sessions, at the start of a later one), so it is still
there when tests/run.sh runs the checker.
"""

import os
from pathlib import Path

import pytest


@pytest.fixture(scope="session", autouse=True)
def _register_runs_for_the_checker(tmp_path_factory):
    yield
    reg = os.environ.get("FORMATION_CHECK_RUNS")
    if not reg:
        return
    base = Path(tmp_path_factory.getbasetemp()).resolve()
    Path(reg).mkdir(parents=True, exist_ok=True)
    with open(Path(reg) / "runs.txt", "a") as f:
        f.write(f"dir\t{base}\n")
