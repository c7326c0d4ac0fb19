"""What the Python tests share: whether CI is running, and how a test that cannot run says so
(skipped with the reason by hand, failed under CI=true, where nothing may be skipped)."""

import os
import shutil

import pytest

IN_CI = os.environ.get("CI") == "true"


def skip_or_fail(why, what):
    """Skips the calling module (or fails it under CI) when `why` lists anything."""
    if why:
        msg = f"{what} cannot run: " + "; ".join(why)
        if IN_CI:
            pytest.fail(msg + " (CI=true: this must not be skipped)", pytrace=False)
        pytest.skip(msg, allow_module_level=True)


def namespace_missing():
    """What a run in a private network namespace lacks here (root, `unshare`, `ip`)."""
    why = []
    if os.geteuid() != 0:
        why.append("not root (the runs need `unshare -n`)")
    for tool in ("unshare", "ip"):
        if shutil.which(tool) is None:
            why.append(f"`{tool}` not found")
    return why


def run_missing(repo, binaries, modules):
    """What a test that runs the release `binaries` in a network namespace beside the Python
    `modules` lacks here."""
    why = namespace_missing()
    for b in binaries:
        if not (repo / "target" / "release" / b).is_file():
            why.append(f"target/release/{b} not built (cargo build --release)")
    for mod in modules:
        try:
            __import__(mod)
        except Exception as e:  # ImportError, or a broken native library
            why.append(f"cannot import {mod}: {e}")
    return why
