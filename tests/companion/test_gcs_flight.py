"""The ground station's commands in a flight: a pymavlink GCS (system 255) on a second endpoint
of the simulated autopilot, which routes to the companion (component 191) as ArduPilot does;
and SIGTERM ending `panelsweep fly`. Slow: whole simulated flights."""

from __future__ import annotations

import asyncio
import json
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from helpers.flights import events, fly, low_rtl_args, tiny_mission
from helpers.link_peer import Peer

A, T, D = mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_TEMPORARILY_REJECTED, mav.MAV_RESULT_DENIED


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Gcs:
    """The operator's script, run on the flight's loop (the world hook starts it)."""

    def __init__(self, port: int):
        self.port = port
        self.acks: list[tuple[str, int]] = []
        self.error: BaseException | None = None
        self.texts: list[str] = []
        self.step = "connect"

    def __call__(self, world) -> None:
        asyncio.get_running_loop().create_task(self._guarded())

    async def _guarded(self) -> None:
        try:
            await self.script()
        except BaseException as exc:  # surfaced by the test
            self.error = exc

    async def _connect(self, system: int) -> Peer:
        """A ground station on the autopilot's second endpoint, beating at 1 Hz for the whole
        flight as QGC and MAVProxy do: a UDP server (ArduPilot's, the simulator's) forgets a
        sender it has not heard for a while (sim_bridge.server.UDP_IDLE_S)."""
        peer = Peer(f"udpout:127.0.0.1:{self.port}", system=system, component=190)
        peer.start_heartbeats(1.0, gcs=True)
        while True:   # the endpoint opens after the hook: beat until the companion is heard
            try:
                await peer.wait("HEARTBEAT", 1.0, cond=lambda m: m.get_srcComponent() == 191)
                return peer
            except TimeoutError:
                continue

    async def _text(self, peer: Peer, part: str, timeout: float = 600.0) -> None:
        self.step = f"waiting for the text {part!r}"
        await peer.wait("STATUSTEXT", timeout, cond=lambda m: part in m.text)

    async def cmd(self, peer: Peer, label: str, command: int, p1: float = 0.0) -> int:
        self.step = f"waiting for the ACK of {label!r}"
        start = len(peer.received)
        peer.mav.command_long_send(1, 191, command, 0, p1, 0, 0, 0, 0, 0, 0)
        ack = await peer.wait("COMMAND_ACK", 5.0, cond=lambda m: m.command == command,
                              start=start)
        self.acks.append((label, ack.result))
        return ack.result

    async def script(self) -> None:
        gcs = await self._connect(255)
        rogue = await self._connect(42)
        await self._text(gcs, "PS transit to T1")
        await self.cmd(rogue, "rogue pause", mav.MAV_CMD_DO_PAUSE_CONTINUE, 0)
        await self._text(gcs, "PS panel T1 stroke 1")
        await self.cmd(gcs, "pause", mav.MAV_CMD_DO_PAUSE_CONTINUE, 0)
        await self._text(gcs, "operator pause")
        await asyncio.sleep(5.0)
        await self.cmd(gcs, "skip while paused", mav.MAV_CMD_USER_1)
        await self.cmd(gcs, "resume", mav.MAV_CMD_DO_PAUSE_CONTINUE, 1)
        await self._text(gcs, "PS panel T2 stroke 1")
        await self.cmd(gcs, "abort", mav.MAV_CMD_NAV_RETURN_TO_LAUNCH)
        await self._text(gcs, "PS rtl: operator abort")
        await self.cmd(gcs, "resume after abort", mav.MAV_CMD_MISSION_START)
        gcs.close()
        rogue.close()


@pytest.mark.slow
def test_pause_skip_resume_abort_from_a_gcs_in_flight(tmp_path: Path):
    port = _free_udp_port()
    gcs = Gcs(port)
    s = fly(tmp_path, panels=2, hook=gcs,
            sim_endpoints=["udpin:127.0.0.1:0", f"udpin:127.0.0.1:{port}"])
    assert gcs.error is None, f"{gcs.error!r} {gcs.step}"
    assert gcs.acks == [("rogue pause", D), ("pause", A), ("skip while paused", A),
                        ("resume", A), ("abort", A), ("resume after abort", D)]
    t1, t2 = s["panels"]
    assert (t1["status"], t1["reason"]) == ("skipped", "operator skip")
    assert (t2["status"], t2["reason"]) == ("aborted", "operator abort")
    assert s["ended_by"] == "rtl" and s["completed"] is False
    ev = events(tmp_path)
    ops = [(e["request"], e["sender"]) for e in ev if e["kind"] == "operator"]
    assert ops == [("pause", [255, 190]), ("skip", [255, 190]), ("resume", [255, 190]),
                   ("abort", [255, 190])]
    # the pause stowed the arm and held: no stroke ran between the pause and the resume
    kinds = [(e["kind"], e.get("request")) for e in ev if e["kind"] in ("operator",
                                                                        "stroke_start")]
    i_pause = kinds.index(("operator", "pause"))
    i_resume = kinds.index(("operator", "resume"))
    assert all(k != "stroke_start" for k, _ in kinds[i_pause:i_resume])


@pytest.mark.slow
def test_sigterm_stows_returns_and_writes_the_summary(tmp_path: Path):
    """systemd's stop: the flight ends like an abort (stow, the --end action), the stop event
    and the summary (incomplete, stopped_by SIGTERM) are written, exit 143."""
    mission = tiny_mission(tmp_path, panels=1)
    fdir = tmp_path / "f"
    proc = subprocess.Popen(
        [sys.executable, "-m", "companion", "fly", "--sim", str(mission), "--takeoff-alt", "2",
         "--no-plots", *low_rtl_args(), "--flight-dir", str(fdir)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    try:
        # through a pipe (no terminal) the progress comes as lines while it flies
        for line in proc.stdout:
            lines.append(line)
            if "panel T1 (clean)" in line:
                break
        assert proc.poll() is None, "".join(lines) + proc.communicate()[1][-2000:]
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    first = lines[0]
    assert first.startswith("[sim ") and ", wall " in first and "sortie 1: " in first
    assert any("sortie 1: takeoff" in ln for ln in lines)
    assert "strokes 0/" in lines[-1] and "(stroke 1/" in lines[-1]
    assert proc.returncode == 143, err[-2000:]
    assert "SIGTERM: stowing the arm, then rtl" in err
    s = json.loads((fdir / "summary.json").read_text())
    assert s["stopped_by"] == "SIGTERM" and s["incomplete"] is True and s["completed"] is False
    assert s["ended_by"] == "rtl"
    assert s["panels"][0]["status"] == "aborted"
    assert s["panels"][0]["reason"] == "stopped by SIGTERM"
    ev = events(tmp_path)
    assert ev[-1]["kind"] == "stop"
    assert any(e["kind"] == "operator" and e["request"] == "abort" for e in ev)
    assert "panels: 1 aborted (of 1)" in out
