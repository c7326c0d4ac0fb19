"""What the Python tests share: whether CI is running, how a test that cannot run says so
(skipped with the reason by hand, failed under CI=true, where nothing may be skipped), and how a
probe script runs a `formation launch` in a private network namespace."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

IN_CI = os.environ.get("CI") == "true"

# `sh -c NETNS prog args...`: a private network namespace whose loopback carries multicast.
NETNS = ('ip link set lo up && ip link set lo multicast on && '
         'ip route add 224.0.0.0/4 dev lo && exec "$0" "$@"')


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


def run_probe(probe, repo, out, result, extra=(), timeout=180, what="the probe"):
    """Runs the Python script `probe` in a private network namespace with `--repo --out
    --result` and `extra`. The probe starts a `formation launch` (output in OUT.launcher.log)
    and writes `result`, JSON with the launcher's `launcher_exit`. Fails the test when the
    probe or the launch failed; returns the result and the tails of both logs (`detail`, for
    the caller's own assertion messages)."""
    cmd = ["unshare", "-n", "sh", "-c", NETNS, sys.executable, str(probe), "--repo", str(repo),
           *extra, "--out", str(out), "--result", str(result)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    log = Path(str(out) + ".launcher.log")
    detail = (f"\n--- probe stderr\n{p.stderr[-4000:]}\n--- launcher\n"
              f"{log.read_text()[-3000:] if log.exists() else ''}")
    assert p.returncode == 0 and Path(result).exists(), f"{what} failed ({p.returncode}){detail}"
    data = json.loads(Path(result).read_text())
    assert data["launcher_exit"] == 0, f"formation launch exited {data['launcher_exit']}{detail}"
    return data, detail
