"""The autopilot's own logic: flight modes and their state machines (guided, land, RTL), arming
and its pre-arm checks, auto-disarm, the battery and GCS failsafes. Flavour differences are
asked of ``self.fw`` (:mod:`sim_bridge.autopilot.flavour`)."""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from sim_bridge.autopilot.protocol import Channel, M
from sim_bridge.contracts import PositionTarget, VehicleState

log = logging.getLogger("sim_bridge.autopilot")


class ModeLogic:
    """Part of :class:`~sim_bridge.autopilot.SimAutopilot`: the mode state machines, arming
    and the failsafes."""

    def update(self, now: float, dt: float) -> None:
        """One step of the autopilot's own logic (called at CONTROL_HZ): faults, EKF origin and
        home, failsafes, mode state machines, land detector, auto-disarm."""
        self._now = now
        self._poll_faults(now)
        est = self._est()
        self._ekf_ok()
        self._consumed_mah += max(est.battery_a, 0.0) * dt / 3.6
        self.fw.battery_failsafe(now, est)
        self._gcs_failsafe(now)
        self._run_mode(now, est)
        self._auto_disarm(now)

    def _set_home(self, pos_ned: np.ndarray) -> None:
        self._home_ned = np.array(pos_ned, dtype=float)
        # ArduPilot sends the new home and origin on every link when they are set (AP_AHRS)
        self._broadcast(self._msg_home_position())
        self._broadcast(self._msg_gps_global_origin())

    def _poll_faults(self, now: float) -> None:
        """Carry out the autopilot-side faults of ``world.faults`` (sim_bridge.faults):
        ``link_down(t)`` drops all traffic both ways, ``take_mode_change()`` is the pilot's
        RC mode switch."""
        faults = getattr(self.world, "faults", None)
        booting = self._now < self._booting_until   # a rebooting autopilot is silent
        if faults is None:
            self._link_down = booting
            return
        down = bool(faults.link_down()) or booting   # on the world's own clock
        if down != self._link_down:
            self._link_down = down
            log.info("link %s", "lost" if down else "restored")
        while (req := faults.take_mode_change()) is not None:
            self._pilot_mode_change(str(req))

    def _pilot_mode_change(self, name: str) -> None:
        name = name.upper()
        name = self.fw.pilot_aliases.get(name, name)
        if name not in self.modes:
            log.warning("pilot mode change to unknown mode %s ignored", name)
            return
        # the RC mode switch goes through the same checks as any mode change
        self.set_mode(name, reason="RC")

    def _param(self, name: str, default: float = 0.0) -> float:
        v = self.params.get(name, default)
        return default if v is None else float(v)

    # ---------- mode changes
    def set_mode(self, name: str, *, reason: str = "GCS") -> bool:
        """Change flight mode with the firmware's checks; False (and a STATUSTEXT) if refused."""
        if name not in self.modes:
            self.statustext(M.MAV_SEVERITY_WARNING, f"No such mode {name}")
            return False
        _, kind, needs_pos = self.modes[name]
        if name == self.mode:
            return True
        if needs_pos and not self._ekf_ok():
            self.fw.mode_failed(name, "requires position")
            return False
        if kind == "auto":
            # no mission is ever stored in the simulator (see mission protocol)
            self.fw.mode_failed(name, self.fw.no_mission_why)
            return False
        if kind == "rtl" and self._home_ned is None:
            self.fw.mode_failed(name, "init failed")
            return False
        if not self.fw.can_enter(kind):
            return False
        self.mode = name
        self._enter(kind)
        log.info("mode %s (%s)", name, reason)
        return True

    def _enter(self, kind: str) -> None:
        est = self._est()
        yaw = float(est.rpy[2])
        if kind == "hold":
            self._nav = {"kind": "hold"}
            self._apply(None)
        elif kind == "guided":
            # entering GUIDED holds where we are (ModeGuided::init -> pos_control_start)
            self._nav = {"kind": "guided", "sub": "pos", "pos": est.pos_ned.copy(), "yaw": yaw}
            self._apply(None)
        elif kind == "land":
            self._nav = {"kind": "land", "xy": est.pos_ned[:2].copy(), "yaw": yaw}
        elif kind == "rtl":
            self._start_rtl(est)
        else:
            self.fw.enter(kind)

    # ---------- per-mode behaviour
    def _apply(self, target: PositionTarget | None) -> None:
        """Hand a target to the vehicle's position controller (only when it changed)."""
        if target is self._applied_target:
            return
        self._applied_target = target
        self.world.vehicle.set_target(target)

    def _max_xy(self) -> float:
        if self._speed_xy is not None:
            return self._speed_xy
        return self.fw.max_xy()

    def _max_z(self, up: bool) -> float:
        if up in self._speed_z:
            return self._speed_z[up]
        return self.fw.max_z(up)

    def _pos_target(self, pos: np.ndarray, yaw: float | None, yaw_rate: float | None = None,
                    vel: np.ndarray | None = None) -> PositionTarget:
        est = self._est()
        up = float(pos[2]) < float(est.pos_ned[2]) if np.isfinite(pos[2]) else True
        return PositionTarget(pos_ned=np.array(pos, dtype=float),
                              vel_ned=None if vel is None else np.array(vel, dtype=float),
                              yaw=yaw, yaw_rate=yaw_rate, max_speed_xy=self._max_xy(),
                              max_speed_z=self._max_z(up))

    def _run_mode(self, now: float, est: VehicleState) -> None:
        kind = self._nav.get("kind")
        landed = self.landed
        if self.armed and not landed:
            self._was_airborne = True
        if kind == "guided":
            self._run_guided(now, est)
        elif kind == "land":
            self._run_land(est)
        elif kind == "rtl":
            self._run_rtl(now, est)
        elif self.fw.run(kind, now, est):
            pass
        elif kind == "hold" and self._nav.get("sub") == "takeoff":
            # user takeoff in LOITER / POSHOLD / ALT_HOLD: done at altitude, then hold there
            tgt = self._nav["target"]
            if abs(float(est.pos_ned[2]) - float(tgt.pos_ned[2])) < 0.15:
                self._nav = {"kind": "hold", "target": tgt}

    def _run_guided(self, now: float, est: VehicleState) -> None:
        nav = self._nav
        if not self.armed:
            return
        sub = nav.get("sub")
        if self.landed and not self._auto_armed and self.fw.setpoints_need_takeoff:
            # Copter ignores set-points on the ground until a takeoff (ap.auto_armed)
            self._apply(None)
            return
        if sub == "takeoff":
            tgt = nav["target"]
            if abs(float(est.pos_ned[2]) - float(tgt.pos_ned[2])) < 0.15:
                nav["sub"] = "pos"
                nav["pos"] = tgt.pos_ned.copy()
            self._apply(tgt)
        elif sub in ("vel", "posvel"):
            timeout = self._param("GUID_TIMEOUT", 3.0)
            if now - self._last_guided_cmd_t > timeout and not nav.get("timed_out"):
                # velocity commands time out (ModeGuided::get_timeout_ms): a velocity target
                # goes to zero, a position+velocity target keeps its position only
                nav["timed_out"] = True
                tgt = nav["target"]
                if sub == "vel":
                    nav["target"] = PositionTarget(
                        pos_ned=None, vel_ned=np.zeros(3), yaw=float(est.rpy[2]),
                        max_speed_xy=self._max_xy(), max_speed_z=self._max_z(True))
                else:
                    nav["target"] = PositionTarget(
                        pos_ned=tgt.pos_ned, vel_ned=None, yaw=tgt.yaw, yaw_rate=None,
                        max_speed_xy=tgt.max_speed_xy, max_speed_z=tgt.max_speed_z)
            self._apply(nav["target"])
        elif "target" in nav:
            self._apply(nav["target"])
        else:
            self._apply(None)

    def _run_land(self, est: VehicleState) -> None:
        if not self.armed:
            return
        if self.landed:
            if self._was_airborne or self._landed_since is not None:
                # LAND disarms as soon as the land detector has triggered
                self._disarm("landed")
            return
        home_z = float(self._home_ned[2]) if self._home_ned is not None else 0.0
        alt = home_z - float(est.pos_ned[2])
        speed = self.fw.land_speed(alt)
        xy = self._nav["xy"]
        key = round(speed, 3)
        if self._nav.get("speed") != key:
            self._nav["speed"] = key
            self._apply(PositionTarget(pos_ned=np.array([xy[0], xy[1], np.nan]),
                                       vel_ned=np.array([0.0, 0.0, speed]),
                                       yaw=self._nav["yaw"], max_speed_xy=self._max_xy(),
                                       max_speed_z=speed))

    def _start_rtl(self, est: VehicleState) -> None:
        home = self._home_ned if self._home_ned is not None else est.pos_ned.copy()
        alt_now = float(home[2] - est.pos_ned[2])
        ret_alt = self.fw.rtl_return_alt(alt_now)
        z_ret = float(home[2]) - ret_alt
        self._nav = {"kind": "rtl", "stage": "climb", "z": z_ret, "home": home.copy(),
                     "yaw": float(est.rpy[2]), "t": self._now}
        if self.landed:
            self._nav["stage"] = "land"

    def _run_rtl(self, now: float, est: VehicleState) -> None:
        nav = self._nav
        if not self.armed:
            return
        home = nav["home"]
        stage = nav["stage"]
        if stage == "climb":
            p = est.pos_ned
            self._apply(self._cached("climb", lambda: self._pos_target(
                np.array([p[0], p[1], nav["z"]]), nav["yaw"])))
            if float(est.pos_ned[2]) <= nav["z"] + 0.3:
                nav["stage"] = "return"
        elif stage == "return":
            self._apply(self._cached("return", lambda: self._pos_target(
                np.array([home[0], home[1], nav["z"]]), nav["yaw"])))
            d = math.hypot(float(est.pos_ned[0] - home[0]), float(est.pos_ned[1] - home[1]))
            if d < 1.0 and float(np.linalg.norm(est.vel_ned[:2])) < 0.5:
                nav["stage"] = "loiter"
                nav["t"] = now
        elif stage == "loiter":
            if now - nav["t"] >= self.fw.rtl_loiter_s():
                final = self.fw.rtl_final_alt()
                if final > 0:
                    nav["stage"] = "final"
                    self._apply(self._pos_target(
                        np.array([home[0], home[1], float(home[2]) - final]), nav["yaw"]))
                else:
                    nav["stage"] = "land"
        elif stage == "land":
            if "xy" not in nav:
                nav["xy"] = np.array(home[:2])
            self._run_land(est)

    def _cached(self, key: str, make: Callable[[], PositionTarget]) -> PositionTarget:
        c = self._nav.setdefault("_cache", {})
        if key not in c:
            c[key] = make()
        return c[key]

    def _force_mode(self, name: str) -> None:
        """Failsafe mode change: no position check can stop a failsafe from acting."""
        _, kind, needs_pos = self.modes[name]
        if needs_pos and not self._ekf_ok():
            name, kind = "LAND", "land"
        self.mode = name
        self._enter(kind)

    # ---------- arming
    def _prearm_failures(self) -> list[str]:
        est = self._est()
        _, kind, needs_pos = self.modes[self.mode]
        return self.fw.prearm_failures(est, kind, needs_pos)

    def arm(self, force: bool = False) -> tuple[bool, list[str]]:
        """Arm with the pre-arm checks (unless ``force``); returns (ok, failure texts)."""
        if self.armed:
            return True, []
        fails = [] if force else self._prearm_failures()
        if fails:
            for f in fails:
                self.statustext(M.MAV_SEVERITY_CRITICAL, f)
            return False, fails
        self.armed = True
        self._auto_armed = False
        self._armed_at = self._now
        self._landed_since = self._now if self.landed else None
        self._was_airborne = not self.landed
        self.world.vehicle.set_armed(True)
        self._applied_target = "unset"
        if self.landed and self._origin_set:
            # ArduPilot moves home to where the vehicle is armed (once it has a position)
            self._set_home(self._est().pos_ned)
        _, kind, _ = self.modes[self.mode]
        self._enter(kind)
        self.statustext(M.MAV_SEVERITY_INFO, self.fw.armed_text())
        return True, []

    def _disarm(self, why: str, force: bool = False) -> bool:
        if not self.armed:
            return True
        if not force and not self.landed:
            return False
        self.armed = False
        self._auto_armed = False
        self._was_airborne = False
        self.world.vehicle.set_armed(False)
        self._applied_target = "unset"
        self.fw.disarmed(why)
        return True

    def _auto_disarm(self, now: float) -> None:
        if not self.armed:
            self._landed_since = None
            return
        if not self.landed:
            self._landed_since = None
            return
        if self._nav.get("sub") == "takeoff" or self._nav.get("kind") == "takeoff":
            self._landed_since = None
            return
        if self._landed_since is None:
            self._landed_since = now
        delay = self.fw.auto_disarm_delay()
        if delay > 0 and now - self._landed_since >= delay:
            self._disarm("auto disarm")

    # ---------- failsafes
    def _batt_volts(self, est: VehicleState) -> float:
        """Voltage the battery failsafe compares (V): raw, or with BATT_FS_VOLTSRC = 1 the
        resting estimate V + I·R (AP_BattMonitor's sag compensation, R of the airframe)."""
        if int(self._param("BATT_FS_VOLTSRC", 0)) == 1:
            return float(est.battery_v + max(est.battery_a, 0.0) * self._batt_r)
        return float(est.battery_v)

    def _on_heartbeat(self, ch: Channel, msg: Any) -> None:
        if self.fw.is_gcs_heartbeat(msg):
            self._gcs_last_hb = self._now

    def _gcs_failsafe(self, now: float) -> None:
        if self._gcs_last_hb is None:
            return  # never heard our GCS: the failsafe cannot trigger
        action, timeout = self.fw.gcs_failsafe_settings()
        lost_text, regained_text = self.fw.gcs_texts()
        lost = now - self._gcs_last_hb > timeout
        if not lost:
            if "gcs" in self.failsafe:
                self.failsafe.discard("gcs")
                self.statustext(M.MAV_SEVERITY_CRITICAL, regained_text)
            return
        if "gcs" in self.failsafe or action == 0:
            return
        self.failsafe.add("gcs")
        self.statustext(M.MAV_SEVERITY_CRITICAL, lost_text)
        if not self.armed:
            return
        if self.landed:
            self._disarm("gcs failsafe")
            return
        self.fw.gcs_failsafe_action(action)
