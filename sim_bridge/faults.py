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
    "FAULT_ARGS",
    "FAULT_KINDS",
    "FaultEvent",
    "FaultInjector",
    "FaultSpec",
    "parse_fault_spec",
]

FAULT_KINDS = ("link_loss", "pilot_mode_change", "low_battery", "gps_glitch", "wind_gust",
               "slider_jam", "encoder_dropout", "limit_switch_stuck", "servo_stall")


def _finite(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):
        raise ValueError("must be finite")
    return v


def _positive(text: str) -> float:
    v = _finite(text)
    if not v > 0:
        raise ValueError("must be > 0")
    return v


def _fraction(text: str) -> float:
    v = _finite(text)
    if not 0.0 <= v <= 1.0:
        raise ValueError("must be in [0, 1]")
    return v


def _vec3(text: str) -> list[float]:
    parts = text.split(",")
    if len(parts) != 3:
        raise ValueError("must be three numbers N,E,D")
    return [_finite(p) for p in parts]


def _offset(text: str) -> float | list[float]:
    return _vec3(text) if "," in text else _finite(text)


def _flag(text: str) -> bool:
    low = text.lower()
    if low in ("1", "true", "yes", "on"):
        return True
    if low in ("0", "false", "no", "off"):
        return False
    raise ValueError("must be true or false")


def _mode(text: str) -> str:
    if not text or not all(c.isalnum() or c in "._" for c in text):
        raise ValueError("must be a mode name such as LOITER")
    return text.upper()


def _switch(text: str) -> str:
    if text not in ("start", "end"):
        raise ValueError("must be start or end")
    return text


def _joint(text: str) -> int:
    j = {"1": 1, "2": 2, "q1": 1, "q2": 2}.get(text.lower())
    if j is None:
        raise ValueError("must be 1 or 2 (or q1/q2)")
    return j


FAULT_ARGS: dict[str, tuple[tuple[str, Callable[[str], Any], bool], ...]] = {
    "link_loss": (("duration_s", _positive, True),),
    "pilot_mode_change": (("mode", _mode, True),),
    "low_battery": (("remaining", _fraction, False),),
    "gps_glitch": (("offset_m", _offset, True), ("duration_s", _positive, True)),
    "wind_gust": (("vel_ned", _vec3, True), ("duration_s", _positive, True)),
    "slider_jam": (("active", _flag, False),),
    "encoder_dropout": (("active", _flag, False),),
    "limit_switch_stuck": (("which", _switch, True), ("pressed", _flag, False),
                           ("active", _flag, False)),
    "servo_stall": (("joint", _joint, True), ("active", _flag, False)),
}
"""Per fault kind, its :class:`FaultInjector` method's arguments in order: (name, parser of the
command-line text, required). ``parse_fault_spec`` checks a ``T:KIND[:ARG...]`` against it."""


@dataclass(frozen=True)
class FaultSpec:
    """A fault to inject: ``t`` s of simulated time, ``kind`` (FAULT_KINDS), ``args`` already
    converted and checked; :meth:`inject` calls the injector's method."""

    t: float
    kind: str
    args: tuple[Any, ...] = ()

    def inject(self, injector: FaultInjector) -> FaultEvent:
        """``injector.<kind>(*args)``."""
        return getattr(injector, self.kind)(*self.args)


def parse_fault_spec(spec: str) -> FaultSpec:
    """``T:KIND[:ARG...]`` (``--fault`` of ``panelsweep fly --sim``) -> :class:`FaultSpec`.

    T: simulated seconds (finite, >= 0). KIND: one of :data:`FAULT_KINDS`. ARGs: as many as the
    kind takes (:data:`FAULT_ARGS`: required ones first), each converted and range-checked
    (durations > 0, fractions in [0, 1], vectors ``N,E,D``, flags true/false). Raises
    ValueError with a message naming the spec, the argument and the reason, so a bad fault is
    refused before the flight instead of failing in the event loop mid-flight.
    """
    parts = spec.split(":")
    try:
        t = _finite(parts[0])
        if t < 0:
            raise ValueError
    except ValueError:
        raise ValueError(f"{spec!r}: T = {parts[0]!r} is not a time >= 0 s (expected "
                         "T:KIND[:ARG...], e.g. 120:slider_jam)") from None
    kind = parts[1] if len(parts) > 1 else ""
    if kind not in FAULT_ARGS:
        raise ValueError(f"{spec!r}: KIND = {kind!r} is not a simulator fault "
                         f"({', '.join(FAULT_KINDS)})")
    want = FAULT_ARGS[kind]
    given = parts[2:]
    usage = ":".join([f"T:{kind}"] + [n if req else f"[{n}]" for n, _p, req in want])
    n_req = sum(req for _n, _p, req in want)
    if not n_req <= len(given) <= len(want):
        raise ValueError(f"{spec!r}: {kind} takes {n_req}"
                         + (f" to {len(want)}" if len(want) != n_req else "")
                         + f" argument(s), got {len(given)} (usage {usage})")
    args = []
    for (name, parse, _req), text in zip(want, given):
        try:
            args.append(parse(text))
        except ValueError as exc:
            raise ValueError(f"{spec!r}: {name} = {text!r}: {exc} (usage {usage})") from None
    return FaultSpec(t, kind, tuple(args))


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
