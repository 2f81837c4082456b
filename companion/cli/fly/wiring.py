"""What the companion wires around the service on either backend: the MAVLink link and the
autopilot facade, the operator channel and the ground stations' commands, the altitude check
before arming, and SIGTERM / SIGINT as the operator's abort."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from companion.cli.fly.config import FlyConfig


async def _connect(url: str, flight_dir: Path, flavor: str | None,
                   timeout_s: float = 30.0, **link_kw: Any) -> tuple[Any, Any, Any]:
    from companion.link import MavLink
    from companion.telemetry import GroundStation
    from companion.vehicle import Autopilot

    link = await MavLink.connect(url, tlog=flight_dir / "flight.tlog",
                                 wait_heartbeat_s=timeout_s, **link_kw)
    ground = GroundStation(link)
    ground.start()
    ap = Autopilot(link, flavor=flavor, notify=lambda text, sev: ground.statustext(text, sev))
    await ap.start(timeout=timeout_s)
    return link, ap, ground


async def _countdown(url: str, total_s: float, every_s: float = 5.0) -> None:
    """Tell the operator at once what the service waits for, and how long is left."""
    import asyncio
    import sys

    sys.stderr.write(f"panelsweep: waiting for the autopilot's heartbeat on {url} "
                     f"({total_s:.0f} s)\n")
    sys.stderr.flush()
    left = total_s
    while left > every_s:
        await asyncio.sleep(every_s)
        left -= every_s
        sys.stderr.write(f"panelsweep: still waiting for {url}: {left:.0f} s left\n")
        sys.stderr.flush()


def _operator(cfg: FlyConfig, mission: Any, flight_dir: Path) -> Any:
    """The operator channel with the companion's parameters (companion.params): defaults from
    this run's settings, values the ground station set before from ``params.json``."""
    from companion.gcs import OperatorChannel
    from companion.params import ParamStore, default_params, default_state_dir

    b = mission.airframe.brush
    deepest = (b.mount_preload_n / b.contact_stiffness_n_m + b.mount_travel_m if b.compliant
               else b.contact_force_n / b.contact_stiffness_n_m)
    path = Path(cfg.params) if cfg.params else (
        flight_dir / "params.json" if cfg.sim else default_state_dir() / "params.json")
    store = ParamStore(default_params(b.nominal_press_m, deepest, max_tilt_deg=cfg.max_tilt_deg,
                                      max_position_error_m=cfg.max_position_error_m,
                                      auto_resume=cfg.auto_resume), path)
    return OperatorChannel(store)


def _ground_control(cfg: FlyConfig, link: Any, ground: Any, channel: Any) -> Any:
    """Commands and parameters from the allowed ground stations (companion.gcs), started."""
    from companion.gcs import GroundControl

    gc = GroundControl(link, channel.state, channel.queue, allowed_systems=cfg.gcs_sysids,
                       params=channel.params, notify=lambda text, sev: ground.statustext(text, sev))
    gc.start()
    return gc


def _altitude_check(cfg: FlyConfig, ap: Any, vehicle: Any, mission: Any) -> None:
    """Before arming: the mission's altitudes against the autopilot's home, and the run-time
    set-point floor (companion.altitude), then the pitch-tuning warning (companion.tuning),
    run by the vehicle once it is ready (the executor's wait, before any take-off);
    AltitudeRefused ends the run with exit 2, the service leaving the machine safe on its way
    out."""
    from companion.altitude import preflight_altitudes
    from companion.loops import stow_pose
    from companion.tuning import preflight_tuning

    async def before_arming() -> None:
        await preflight_altitudes(ap, vehicle, mission, max_below_home_m=cfg.max_below_home_m,
                                  max_above_home_m=cfg.max_above_home_m)
        # a warning only (companion.tuning): the altitude check's refusal comes first
        await preflight_tuning(ap, mission, stow_pose(mission.airframe),
                               notify=vehicle.statustext)

    vehicle.before_arming = before_arming


class _Stop:
    """SIGTERM (systemd's stop) and SIGINT (Ctrl-C) end the flight like the operator's abort:
    brush off, arm stowed, then the ``--end`` action; the summary is written, marked
    incomplete. A second signal cancels at once (the service still leaves the machine safe)."""

    def __init__(self, channel: Any, how: str):
        self.channel = channel
        self.how = how
        self.signal: int | None = None
        self._task: Any = None

    def install(self) -> None:
        import asyncio
        import signal

        loop = asyncio.get_running_loop()
        self._task = asyncio.current_task()
        for sig in (signal.SIGTERM, signal.SIGINT):
            try:
                loop.add_signal_handler(sig, self._on_signal, sig)
            except (NotImplementedError, RuntimeError, ValueError):
                pass

    def remove(self) -> None:
        import asyncio
        import signal

        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGINT):
            try:
                loop.remove_signal_handler(sig)
            except (NotImplementedError, RuntimeError, ValueError):
                pass

    def _on_signal(self, sig: int) -> None:
        import asyncio
        import signal
        import sys

        from companion.gcs import OperatorCommand, Request

        name = signal.Signals(sig).name
        if self.signal is not None:
            sys.stderr.write(f"panelsweep: {name} again: stopping now\n")
            if self._task is not None:
                self._task.cancel()
            return
        self.signal = sig
        sys.stderr.write(f"panelsweep: {name}: stowing the arm, then {self.how}; the summary "
                         "follows (again to stop at once)\n")
        self.channel.queue.put_nowait(OperatorCommand(
            Request.ABORT, asyncio.get_running_loop().time(), (0, 0), how=self.how,
            reason=f"stopped by {name}"))

    def mark(self, summary: dict[str, Any]) -> None:
        """Mark the summary (and its file) as ended by the signal."""
        import json
        import signal

        if self.signal is None:
            return
        from companion.journal import atomic_write_text

        summary["completed"] = False
        summary["incomplete"] = True
        summary["stopped_by"] = signal.Signals(self.signal).name
        if summary.get("flight_dir"):
            atomic_write_text(Path(summary["flight_dir"]) / "summary.json",
                              json.dumps(summary, indent=1) + "\n")
