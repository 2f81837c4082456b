"""Telemetry from the companion to the ground station, over the companion's MAVLink link.

* STATUSTEXT with a MAV_SEVERITY: phase changes ("panel A3 stroke 4/8"), supervisor reactions,
  arming retries. Texts longer than one frame (50 bytes) are split into chunks with a common
  ``id`` and ``chunk_seq`` (MAVLink 2), cut on UTF-8 character boundaries; a text whose last
  chunk is exactly full is terminated by an empty chunk, as the spec requires.
* NAMED_VALUE_FLOAT: the latest value of each name (slider position, CoG offset, pitch
  error, ...) sent at a modest fixed rate (default 4 Hz), however often the service updates it.
* ONBOARD_COMPUTER_STATUS at 1 Hz (and on MAV_CMD_REQUEST_MESSAGE): CPU per core, RAM,
  storage, uptime and CPU temperature read with the standard library from /proc, /sys and
  ``os.statvfs``; fields the machine cannot tell are the spec's "unused" values.

The /proc reads are a few hundred bytes once a second: they do not stall the event loop.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from companion.link import LinkError, MavLink, mavlink2

__all__ = [
    "STATUSTEXT_LEN",
    "GroundStation",
    "SystemSample",
    "chunk_statustext",
    "phase_text",
    "read_system",
]

#: bytes of text in one STATUSTEXT frame
STATUSTEXT_LEN = 50
NAMED_VALUE_LEN = 10
_MAX_CHUNKS = 32  # longer texts are cut (ground stations drop long reassemblies anyway)
_U8_UNUSED, _I8_UNUSED, _I16_UNUSED, _U32_UNUSED = 255, 127, 32767, 2**32 - 1


def phase_text(panel_id: str, stroke: int | None = None, n_strokes: int | None = None,
               phase: str | None = None) -> str:
    """The phase line the operator sees: ``"panel A3 stroke 4/8"`` (``stroke`` 1-based),
    ``"panel A3 approach"``, ``"panel A3 stroke 4/8 retract"``."""
    parts = [f"panel {panel_id}"]
    if stroke is not None:
        parts.append(f"stroke {stroke}/{n_strokes}" if n_strokes is not None
                     else f"stroke {stroke}")
    if phase:
        parts.append(phase)
    return " ".join(parts)


def chunk_statustext(text: str, size: int = STATUSTEXT_LEN,
                     max_chunks: int = _MAX_CHUNKS) -> list[bytes]:
    """Split ``text`` (UTF-8) into STATUSTEXT payloads of at most ``size`` bytes, never inside
    a character. One chunk when it fits. When several are needed and the last one is exactly
    full, an empty chunk is appended (a short / NUL-terminated chunk marks the end)."""
    data = text.encode("utf-8")
    if len(data) <= size:
        return [data]
    chunks: list[bytes] = []
    i = 0
    while i < len(data) and len(chunks) < max_chunks:
        j = min(i + size, len(data))
        while j < len(data) and j > i and (data[j] & 0xC0) == 0x80:
            j -= 1  # back off to the start of a UTF-8 sequence
        chunks.append(data[i:j])
        i = j
    if len(chunks[-1]) == size:
        chunks.append(b"")
    return chunks


@dataclass(frozen=True)
class SystemSample:
    """Companion computer health: uptime (s), CPU use per core (%), RAM and storage (MiB),
    CPU temperature (°C, None unknown)."""

    uptime_s: float
    cpu_percent: tuple[float, ...]
    ram_used_mib: int | None
    ram_total_mib: int | None
    storage_used_mib: int | None
    storage_total_mib: int | None
    cpu_temp_c: float | None


class _CpuMeter:
    """Per-core CPU use from /proc/stat deltas between calls."""

    def __init__(self, proc: Path):
        self.proc = proc
        self.prev: list[tuple[int, int]] | None = None

    def read(self) -> tuple[float, ...]:
        try:
            lines = (self.proc / "stat").read_text().splitlines()
        except OSError:
            return ()
        now: list[tuple[int, int]] = []
        for ln in lines:
            if ln.startswith("cpu") and ln[3:4].isdigit():
                vals = [int(v) for v in ln.split()[1:]]
                idle = vals[3] + (vals[4] if len(vals) > 4 else 0)  # idle + iowait
                now.append((sum(vals), idle))
        prev, self.prev = self.prev, now
        if prev is None or len(prev) != len(now):
            return tuple(0.0 for _ in now)
        out = []
        for (t1, i1), (t0, i0) in zip(now, prev):
            dt = t1 - t0
            out.append(0.0 if dt <= 0 else max(0.0, min(100.0, 100.0 * (1 - (i1 - i0) / dt))))
        return tuple(out)


def read_system(proc: str | os.PathLike[str] = "/proc",
                sys_root: str | os.PathLike[str] = "/sys", storage_path: str = "/",
                cpu: _CpuMeter | None = None) -> SystemSample:
    """Sample the companion computer with the standard library only (Linux /proc, /sys,
    ``os.statvfs``); anything unavailable is None (CPU list empty)."""
    proc, sys_root = Path(proc), Path(sys_root)
    try:
        uptime = float((proc / "uptime").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        uptime = float("nan")
    ram_used = ram_total = None
    try:
        info = {}
        for ln in (proc / "meminfo").read_text().splitlines():
            k, _, v = ln.partition(":")
            info[k.strip()] = int(v.split()[0])  # kB
        ram_total = info["MemTotal"] // 1024
        ram_used = (info["MemTotal"] - info.get("MemAvailable", info.get("MemFree", 0))) // 1024
    except (OSError, ValueError, KeyError, IndexError):
        pass
    st_used = st_total = None
    with contextlib.suppress(OSError):
        st = os.statvfs(storage_path)
        st_total = st.f_blocks * st.f_frsize // 2**20
        st_used = (st.f_blocks - st.f_bfree) * st.f_frsize // 2**20
    temp = None
    with contextlib.suppress(OSError, ValueError):
        zones = sorted((sys_root / "class" / "thermal").glob("thermal_zone*/temp"))
        if zones:
            temp = int(zones[0].read_text().strip()) / 1000.0
    cores = cpu.read() if cpu is not None else ()
    return SystemSample(uptime, cores, ram_used, ram_total, st_used, st_total, temp)


class GroundStation:
    """STATUSTEXT, NAMED_VALUE_FLOAT and ONBOARD_COMPUTER_STATUS to the ground station.

    ``values_hz``: NAMED_VALUE_FLOAT rate (each name's latest value once per period);
    ``status_hz``: ONBOARD_COMPUTER_STATUS rate. Start the periodic tasks with ``start()``;
    ``statustext`` works without them.
    """

    def __init__(self, link: MavLink, *, values_hz: float = 4.0, status_hz: float = 1.0,
                 proc: str | os.PathLike[str] = "/proc", sys_root: str | os.PathLike[str] = "/sys"):
        if not values_hz > 0 or not status_hz > 0:
            raise ValueError(f"values_hz and status_hz must be > 0, got {values_hz}, {status_hz}")
        self.link = link
        self.values_hz = float(values_hz)
        self.status_hz = float(status_hz)
        self._values: dict[str, float] = {}
        self._text_id = 0
        self._cpu = _CpuMeter(Path(proc))
        self._proc, self._sys = proc, sys_root
        self._tasks: list[asyncio.Task[Any]] = []
        self.texts_sent = 0
        self.values_sent = 0
        self.status_sent = 0
        link.register_message_producer(mavlink2.MAVLINK_MSG_ID_ONBOARD_COMPUTER_STATUS,
                                       self.onboard_status_msg)

    # ---- STATUSTEXT ----------------------------------------------------------------------
    def statustext(self, text: str, severity: int = mavlink2.MAV_SEVERITY_INFO) -> int:
        """Send ``text`` with MAV_SEVERITY ``severity`` (0 EMERGENCY .. 7 DEBUG), chunked if
        longer than 50 bytes. Returns the number of frames sent."""
        if not 0 <= int(severity) <= 7:
            raise ValueError(f"STATUSTEXT severity must be a MAV_SEVERITY 0..7, got {severity}")
        chunks = chunk_statustext(text)
        if len(chunks) == 1:
            ids = [(0, 0)]
        else:
            self._text_id = self._text_id % 65535 + 1  # nonzero: a chunked sequence
            ids = [(self._text_id, i) for i in range(len(chunks))]
        for payload, (tid, seq) in zip(chunks, ids):
            with contextlib.suppress(LinkError):
                self.link.send(self.link.mav.statustext_encode(int(severity), payload, tid, seq))
        self.texts_sent += 1
        return len(chunks)

    def phase(self, panel_id: str, stroke: int | None = None, n_strokes: int | None = None,
              phase: str | None = None, severity: int = mavlink2.MAV_SEVERITY_INFO) -> str:
        """Announce a phase change, e.g. ``phase("A3", 4, 8)`` -> "panel A3 stroke 4/8"."""
        text = phase_text(panel_id, stroke, n_strokes, phase)
        self.statustext(text, severity)
        return text

    # ---- NAMED_VALUE_FLOAT -----------------------------------------------------------------
    def named_value(self, name: str, value: float) -> None:
        """Set the value sent for ``name`` (at most 10 ASCII chars) at the next tick."""
        if not name or len(name.encode("ascii", "replace")) > NAMED_VALUE_LEN:
            raise ValueError(f"NAMED_VALUE_FLOAT name {name!r} must be 1..10 ASCII characters")
        self._values[name] = float(value)

    set_value = named_value

    def send_values(self) -> int:
        """Send every named value now; returns how many."""
        t_ms = self.link.boot_ms()
        n = 0
        for name, v in self._values.items():
            val = v if math.isfinite(v) else float("nan")
            with contextlib.suppress(LinkError):
                self.link.send(self.link.mav.named_value_float_encode(t_ms, name.encode(), val))
                n += 1
        self.values_sent += n
        return n

    # ---- ONBOARD_COMPUTER_STATUS -----------------------------------------------------------
    def onboard_status_msg(self) -> Any:
        """An ONBOARD_COMPUTER_STATUS message for this computer, now."""
        s = read_system(self._proc, self._sys, cpu=self._cpu)
        cores = [_U8_UNUSED] * 8
        for i, c in enumerate(s.cpu_percent[:8]):
            cores[i] = round(c)
        temps = [_I8_UNUSED] * 8
        if s.cpu_temp_c is not None:
            temps[0] = max(-128, min(126, round(s.cpu_temp_c)))

        def u32(v: int | None) -> int:
            return _U32_UNUSED if v is None else max(0, min(_U32_UNUSED - 1, int(v)))
        uptime_ms = 0 if not math.isfinite(s.uptime_s) else int(s.uptime_s * 1000) & 0xFFFFFFFF
        return self.link.mav.onboard_computer_status_encode(
            int(self.link.wall_time() * 1e6), uptime_ms, 0, cores, [_U8_UNUSED] * 10,
            [_U8_UNUSED] * 4, [_U8_UNUSED] * 10, _I8_UNUSED, temps, [_I16_UNUSED] * 4,
            u32(s.ram_used_mib), u32(s.ram_total_mib), [_U32_UNUSED] * 4,
            [u32(s.storage_used_mib)] + [_U32_UNUSED] * 3,
            [u32(s.storage_total_mib)] + [_U32_UNUSED] * 3,
            [_U32_UNUSED] * 6, [_U32_UNUSED] * 6, [_U32_UNUSED] * 6, [_U32_UNUSED] * 6,
            [_U32_UNUSED] * 6)

    def send_status(self) -> None:
        """Send ONBOARD_COMPUTER_STATUS now."""
        with contextlib.suppress(LinkError):
            self.link.send(self.onboard_status_msg())
            self.status_sent += 1

    # ---- tasks -----------------------------------------------------------------------------
    def start(self) -> None:
        """Start the NAMED_VALUE_FLOAT and ONBOARD_COMPUTER_STATUS tasks on the running loop."""
        loop = asyncio.get_running_loop()
        self._tasks = [
            loop.create_task(_every(1.0 / self.values_hz, self.send_values), name="gcs-values"),
            loop.create_task(_every(1.0 / self.status_hz, self.send_status), name="gcs-status"),
        ]

    async def close(self) -> None:
        """Stop the periodic tasks."""
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await t
        self._tasks = []


async def _every(period: float, fn: Any) -> None:
    loop = asyncio.get_running_loop()
    next_t = loop.time()
    while True:
        fn()
        next_t += period
        await asyncio.sleep(max(0.0, next_t - loop.time()))

