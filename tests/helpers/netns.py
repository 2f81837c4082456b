"""Run a real autopilot SITL and the companion in one fresh network namespace (the optional
real-autopilot tests): SITLs listen on every interface, ``unshare -n`` keeps them on loopback."""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def run_in_netns(script: str, cwd: Path, timeout_s: float) -> None:
    """``bash -c script`` in a new network namespace with this tree on PYTHONPATH; after
    ``timeout_s`` the whole process group gets SIGTERM, then SIGKILL 10 s later."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), MAVLINK20="1")
    proc = subprocess.Popen(["unshare", "-n", "bash", "-c", script], cwd=cwd, env=env,
                            start_new_session=True)
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        pass
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


def read_or_empty(path: Path) -> str:
    """The file's text, or "" when the run did not write it."""
    return path.read_text(errors="replace") if path.exists() else ""
