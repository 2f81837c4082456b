"""Fault injection: a small API tests (and ``panelsweep sim``) use to break the simulated machine.

Plant faults act at once on the part they break: low battery (battery), GPS glitch (sensors),
wind gust (wind), slider jam, encoder dropout, limit switch stuck, servo stall (arm plant, and so
through the simulated hardware backend). Autopilot-side faults (link loss in both directions, a
pilot's mode change) are only recorded here: the simulated autopilot watches the injector
(:meth:`FaultInjector.link_down`, :meth:`FaultInjector.take_mode_change`) and carries them out,
as a real radio link or RC switch would act on the autopilot, not on the plant.

Every injection is logged as a :class:`FaultEvent` (simulation time s, kind, detail) and passed to
the listeners added with :meth:`FaultInjector.subscribe`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "FAULT_KINDS",
    "FaultEvent",
    "FaultInjector",
]

FAULT_KINDS = ("link_loss", "pilot_mode_change", "low_battery", "gps_glitch", "wind_gust",
               "slider_jam", "encoder_dropout", "limit_switch_stuck", "servo_stall")


@dataclass(frozen=True)
class FaultEvent:
    """One injected (or cleared) fault: ``t`` s on the world clock, ``kind`` (FAULT_KINDS),
    ``detail`` its parameters, ``cleared`` True when the fault was removed."""

    t: float
    kind: str
    detail: dict[str, Any] = field(default_factory=dict)
    cleared: bool = False


class FaultInjector:
    """Injects faults into the parts of one simulation (``world.faults``).

    ``clock()`` gives the simulation time (s); ``vehicle`` (with ``battery`` and ``wind``),
    ``sensors`` and ``arm`` are the parts the plant faults act on; a part left ``None`` (the
    standalone arm plant has no vehicle) makes its faults raise ``RuntimeError``.
    """

    def __init__(self, *, clock: Callable[[], float], vehicle: Any = None, sensors: Any = None,
                 arm: Any = None) -> None:
        self._clock = clock
        self._vehicle = vehicle
        self._sensors = sensors
        self._arm = arm
        self.events: list[FaultEvent] = []
        self._listeners: list[Callable[[FaultEvent], None]] = []
        self._link_until = -math.inf
        self._link_from = math.inf
        self._modes: list[str] = []

    # ---- bookkeeping ---------------------------------------------------------------------------
    def subscribe(self, listener: Callable[[FaultEvent], None]) -> None:
        """Call ``listener(event)`` for every fault injected or cleared from now on."""
        self._listeners.append(listener)

    def _part(self, name: str) -> Any:
        part = getattr(self, "_" + name)
        if part is None:
            raise RuntimeError(f"this simulation has no {name}: cannot inject that fault")
        return part

    def _log(self, kind: str, cleared: bool = False, **detail: Any) -> FaultEvent:
        ev = FaultEvent(t=self._clock(), kind=kind, detail=detail, cleared=cleared)
        self.events.append(ev)
        for fn in list(self._listeners):
            fn(ev)
        return ev

    def counts(self) -> dict[str, int]:
        """Number of injections per kind (cleared events not counted)."""
        out = dict.fromkeys(FAULT_KINDS, 0)
        for ev in self.events:
            if not ev.cleared:
                out[ev.kind] += 1
        return out

    # ---- autopilot-side faults ----------------------------------------------------------------
    def link_loss(self, duration_s: float) -> FaultEvent:
        """Drop every MAVLink message in both directions for ``duration_s`` (s) from now."""
        if not duration_s > 0:
            raise ValueError(f"link_loss duration_s must be > 0 s, got {duration_s!r}")
        self._link_from = self._clock()
        self._link_until = self._clock() + float(duration_s)
        return self._log("link_loss", duration_s=float(duration_s))

    def link_down(self, t: float | None = None) -> bool:
        """True while an injected link loss lasts (at world time ``t``, default now)."""
        t = self._clock() if t is None else t
        return self._link_from <= t < self._link_until

    def pilot_mode_change(self, mode: str) -> FaultEvent:
        """The pilot flips the mode switch to ``mode`` (a flavour's mode name, e.g. "LOITER")."""
        if not isinstance(mode, str) or not mode:
            raise ValueError(f"pilot_mode_change mode must be a mode name, got {mode!r}")
        self._modes.append(mode.upper())
        return self._log("pilot_mode_change", mode=mode.upper())

    def take_mode_change(self) -> str | None:
        """The oldest pending pilot mode change (the autopilot consumes it), or None."""
        return self._modes.pop(0) if self._modes else None

    # ---- plant faults --------------------------------------------------------------------------
    def low_battery(self, remaining: float = 0.12) -> FaultEvent:
        """Drain the battery to ``remaining`` (0..1) of its charge: the voltage drops with it."""
        if not 0.0 <= remaining <= 1.0:
            raise ValueError(f"low_battery remaining must be in [0, 1], got {remaining!r}")
        self._part('vehicle').battery.set_soc(remaining)
        return self._log("low_battery", remaining=float(remaining))

    def gps_glitch(self, offset_m: float | Sequence[float], duration_s: float) -> FaultEvent:
        """Shift the GPS position by ``offset_m`` (m: a number is a northward offset, or an NED
        3-vector) for ``duration_s`` (s). The EKF follows it, so the vehicle moves by −offset."""
        if not duration_s > 0:
            raise ValueError(f"gps_glitch duration_s must be > 0 s, got {duration_s!r}")
        if isinstance(offset_m, int | float):
            off = (float(offset_m), 0.0, 0.0)
        else:
            off = tuple(float(v) for v in offset_m)
            if len(off) != 3:
                raise ValueError(f"gps_glitch offset_m must be a number or 3 values, "
                                 f"got {offset_m!r}")
        self._part('sensors').glitch(off, self._clock(), float(duration_s))  # type: ignore[arg-type]
        return self._log("gps_glitch", offset_m=list(off), duration_s=float(duration_s))

    def wind_gust(self, vel_ned: Sequence[float], duration_s: float) -> FaultEvent:
        """A gust of ``vel_ned`` (m/s, NED) on top of the wind for ``duration_s`` (s) from now."""
        if not duration_s > 0:
            raise ValueError(f"wind_gust duration_s must be > 0 s, got {duration_s!r}")
        v = [float(x) for x in vel_ned]
        self._part('vehicle').wind.add_gust(v, self._clock(), float(duration_s))
        return self._log("wind_gust", vel_ned=v, duration_s=float(duration_s))

    def slider_jam(self, active: bool = True) -> FaultEvent:
        """Lock the slider's belt drive: the counterweight stops, the motor stalls."""
        self._part('arm').slider.jammed = bool(active)
        return self._log("slider_jam", cleared=not active)

    def encoder_dropout(self, active: bool = True) -> FaultEvent:
        """The encoder stops counting (its count freezes while the slider keeps moving)."""
        self._part('arm').slider.encoder_dead = bool(active)
        return self._log("encoder_dropout", cleared=not active)

    def limit_switch_stuck(self, which: str, pressed: bool = True,
                           active: bool = True) -> FaultEvent:
        """Stick limit switch ``which`` ("start" or "end") ``pressed`` (reads closed whatever
        the slider does) or released (``pressed=False``: never reports the end)."""
        if which not in ("start", "end"):
            raise ValueError(f"limit_switch_stuck which must be 'start' or 'end', got {which!r}")
        self._part('arm').slider.stuck[which] = bool(pressed) if active else None
        return self._log("limit_switch_stuck", cleared=not active, which=which,
                         pressed=bool(pressed))

    def servo_stall(self, joint: int | str, active: bool = True) -> FaultEvent:
        """Stall servo ``joint`` (1 or 2, or "q1"/"q2"): it holds its angle whatever it is told."""
        idx = {1: 0, 2: 1, "1": 0, "2": 1, "q1": 0, "q2": 1}.get(joint)  # type: ignore[call-overload]
        if idx is None:
            raise ValueError(f"servo_stall joint must be 1 or 2 (or 'q1'/'q2'), got {joint!r}")
        self._part('arm').servos[idx].stalled = bool(active)
        return self._log("servo_stall", cleared=not active, joint=idx + 1)
