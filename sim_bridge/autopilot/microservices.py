"""The MAVLink microservices besides commands: the parameter protocol (PARAM_REQUEST_LIST /
READ / SET, paced like the firmware's queue), the mission protocol (an empty mission: no AUTO
flight is simulated), TIMESYNC and PING."""

from __future__ import annotations

import asyncio
import math
from typing import Any

import numpy as np

from sim_bridge.autopilot.protocol import STREAM_PARAM, Channel, M


class Microservices:
    """Part of :class:`~sim_bridge.autopilot.SimAutopilot`: the parameter and mission protocols,
    TIMESYNC and PING."""

    # ------------------------------------------------------------------ parameters
    def _param_value_msg(self, name: str) -> Any:
        p = self.params.by_name(name)
        assert p is not None
        idx = self.params.index_of(name)
        return M.MAVLink_param_value_message(p.name.encode(), self.params.encode(p), p.ptype,
                                             len(self.params), idx)

    def _on_param_request_list(self, ch: Channel, m: Any) -> None:
        names = [self.params.by_index(i).name for i in range(len(self.params))]  # type: ignore

        async def stream() -> None:
            # paced like the firmware's parameter queue, so a client's buffer keeps up
            for i, name in enumerate(names):
                self._send(ch, self._param_value_msg(name))
                if i % 10 == 9:
                    await asyncio.sleep(0.005)
        try:
            task = asyncio.get_running_loop().create_task(stream())
            self._bg.add(task)
            task.add_done_callback(self._bg.discard)
        except RuntimeError:
            for name in names:
                self._send(ch, self._param_value_msg(name))

    @staticmethod
    def _param_name(raw: Any) -> str:
        if isinstance(raw, bytes):
            raw = raw.decode("ascii", errors="replace")
        return str(raw).split("\x00", 1)[0].strip()

    def _on_param_request_read(self, ch: Channel, m: Any) -> None:
        if m.param_index >= 0:
            p = self.params.by_index(m.param_index)
        else:
            p = self.params.by_name(self._param_name(m.param_id))
        if p is None:
            return   # unknown: no reply at all, as the firmware
        self._send(ch, self._param_value_msg(p.name))

    def _on_param_set(self, ch: Channel, m: Any) -> None:
        name = self._param_name(m.param_id)
        p = self.params.by_name(name)
        if p is None:
            return   # unknown name: silently ignored
        value = self.params.decode(p, m.param_value, m.param_type)
        if not math.isfinite(value):
            return
        self.params.set(name, value)
        self._on_param_changed(name)
        self._broadcast(self._param_value_msg(name))

    def _on_param_changed(self, name: str) -> None:
        if name.startswith("SR") and "_" in name and self.fw.stream_rate_params:
            n_str, suffix = name[2:].split("_", 1)
            groups = [g for g, s in STREAM_PARAM.items() if s == suffix]
            if n_str.isdigit() and groups:
                for ch in self.channels:
                    if ch.index % 3 == int(n_str):
                        ch.group_rates[groups[0]] = self._param(name)
                self._interval_changed.set()

    # ------------------------------------------------------------------ mission protocol
    def _on_mission_request_list(self, ch: Channel, m: Any) -> None:
        mt = getattr(m, "mission_type", 0)
        self._send(ch, M.MAVLink_mission_count_message(
            m.get_srcSystem(), m.get_srcComponent(), self.fw.mission_count(mt), mt))

    def _on_mission_request(self, ch: Channel, m: Any) -> None:
        mt = getattr(m, "mission_type", 0)
        src = (m.get_srcSystem(), m.get_srcComponent())
        if m.seq >= self.fw.mission_count(mt):
            self._send(ch, M.MAVLink_mission_ack_message(*src, M.MAV_MISSION_INVALID_SEQUENCE,
                                                         mt))
            return
        home = self._home_ned if self._home_ned is not None else np.zeros(3)
        lat, lon, alt = self.ned_to_global(home) if self._origin_set else (0.0, 0.0, 0.0)
        if m.get_type() == "MISSION_REQUEST_INT":
            item = M.MAVLink_mission_item_int_message(
                *src, 0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
                round(lat * 1e7), round(lon * 1e7), alt, mt)
        else:
            item = M.MAVLink_mission_item_message(
                *src, 0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
                lat, lon, alt, mt)
        self._send(ch, item)

    def _on_mission_clear_all(self, ch: Channel, m: Any) -> None:
        mt = getattr(m, "mission_type", 0)
        self._send(ch, M.MAVLink_mission_ack_message(
            m.get_srcSystem(), m.get_srcComponent(), M.MAV_MISSION_ACCEPTED, mt))

    def _on_mission_count(self, ch: Channel, m: Any) -> None:
        # an empty upload is accepted; the simulator stores no mission items (no AUTO flight)
        mt = getattr(m, "mission_type", 0)
        result = M.MAV_MISSION_ACCEPTED if m.count == 0 else M.MAV_MISSION_NO_SPACE
        self._send(ch, M.MAVLink_mission_ack_message(
            m.get_srcSystem(), m.get_srcComponent(), result, mt))

    # ------------------------------------------------------------------ misc
    def _on_timesync(self, ch: Channel, m: Any) -> None:
        if m.tc1 == 0:
            now_ns = int(self.time_boot_s * 1e9)
            self._send(ch, M.MAVLink_timesync_message(now_ns, m.ts1, m.get_srcSystem(),
                                                      m.get_srcComponent()))

    def _on_ping(self, ch: Channel, m: Any) -> None:
        # a ping request has target 0/0; answer addressed to the sender (PX4 MavlinkReceiver)
        if not self.fw.answers_ping or m.target_system != 0 or m.target_component != 0:
            return
        self._send(ch, M.MAVLink_ping_message(m.time_usec, m.seq, m.get_srcSystem(),
                                              m.get_srcComponent()))
