"""The companion's own parameters, served over the MAVLink parameter protocol (component 191).

QGroundControl's parameter editor lists every component that answers PARAM_REQUEST_LIST, so
the operator reads and sets these next to the autopilot's. Each parameter has a 16-character id
(the PARAM_VALUE ``param_id`` limit), a MAV_PARAM_TYPE, a unit and a range; a value outside the
range is refused with the same rule and wording a file or command-line value gets
(:func:`check`). Values set over MAVLink persist in ``params.json`` in the state directory
(atomic write: temp + fsync + rename), and the next flight starts from them.

=================  ==========================================  ==============  =============
id                 meaning                                     unit            range
=================  ==========================================  ==============  =============
PS_SLD_KP          slider position PID proportional gain       duty/m          [0, 10000]
PS_SLD_KI          slider PID integral gain                    duty/(m·s)      [0, 10000]
PS_SLD_KD          slider PID derivative gain                  duty/(m/s)      [0, 1000]
PS_DYN_OMEGA       dynamic law (25) closed-loop pole           rad/s           (0, 20]
PS_PRESS_M         brush press into the panel along its        m               [0, holder
                   normal (airframe brush.nominal_press_m)                     travel + preload]
PS_MAX_TILT_DEG    supervisor tilt bound with the arm out      deg             (0, 45]
PS_MAX_POS_ERR     supervisor position-error bound at a panel  m               (0, 2]
PS_AUTO_RESUME     resume by itself when the pilot hands back  0 / 1           {0, 1}
=================  ==========================================  ==============  =============

This module is pure bookkeeping (no asyncio, no MAVLink): :mod:`companion.gcs` speaks the
protocol and calls :meth:`ParamStore.set`; the service applies the values (``on_change``).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from mission.errors import PanelsweepError

__all__ = [
    "MAV_PARAM_TYPE_REAL32",
    "MAV_PARAM_TYPE_UINT8",
    "ParamDef",
    "ParamError",
    "ParamStore",
    "default_params",
    "default_state_dir",
]

#: MAV_PARAM_TYPE values (common.xml)
MAV_PARAM_TYPE_UINT8 = 1
MAV_PARAM_TYPE_REAL32 = 9


class ParamError(PanelsweepError):
    """A parameter that does not exist, a value out of its range, or an unreadable file."""


@dataclass(frozen=True)
class ParamDef:
    """One parameter: id (<= 16 chars), MAV_PARAM_TYPE, default, inclusive range (``lo_open``:
    the lower bound itself is refused), unit and meaning."""

    id: str
    default: float
    lo: float
    hi: float
    unit: str
    doc: str
    type: int = MAV_PARAM_TYPE_REAL32
    lo_open: bool = False

    def __post_init__(self) -> None:
        if not 0 < len(self.id) <= 16 or not self.id.isascii():
            raise ValueError(f"parameter id {self.id!r}: 1-16 ASCII characters")

    def check(self, value: float, where: str = "") -> float:
        """``value`` as this parameter stores it, or ParamError naming where, id, value, rule."""
        at = f"{where}: " if where else ""
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ParamError(f"{at}{self.id} = {value!r}: must be a number") from None
        if not math.isfinite(v):
            raise ParamError(f"{at}{self.id} = {value!r}: must be finite")
        if self.type == MAV_PARAM_TYPE_UINT8:
            if v not in (0.0, 1.0):
                raise ParamError(f"{at}{self.id} = {value!r}: must be 0 or 1")
            return v
        low_ok = v > self.lo if self.lo_open else v >= self.lo
        if not low_ok or v > self.hi:
            lb = "(" if self.lo_open else "["
            raise ParamError(f"{at}{self.id} = {v:g} {self.unit}: must be in "
                             f"{lb}{self.lo:g}, {self.hi:g}]")
        return v


def default_params(press_m: float = 0.05, press_max_m: float = 0.2, *,
                   max_tilt_deg: float = 15.0, max_position_error_m: float = 0.25,
                   auto_resume: bool = False) -> list[ParamDef]:
    """The parameter set; ``press_m`` / ``press_max_m``: the airframe's nominal press and the
    deepest press its brush holder takes (preload deflection + holder travel), m. The keyword
    values are the run's own settings (the command line's), the defaults a stored value
    overrides."""
    defs = [
        ParamDef("PS_SLD_KP", 200.0, 0.0, 1e4, "duty/m", "slider position PID proportional gain"),
        ParamDef("PS_SLD_KI", 40.0, 0.0, 1e4, "duty/(m s)", "slider PID integral gain"),
        ParamDef("PS_SLD_KD", 1.0, 0.0, 1e3, "duty/(m/s)", "slider PID derivative gain"),
        ParamDef("PS_DYN_OMEGA", 1.5, 0.0, 20.0, "rad/s", "dynamic law (25) closed-loop pole",
                 lo_open=True),
        ParamDef("PS_PRESS_M", round(press_m, 6), 0.0, round(press_max_m, 6), "m",
                 "brush press into the panel along its normal"),
        ParamDef("PS_MAX_TILT_DEG", 15.0, 0.0, 45.0, "deg",
                 "supervisor tilt bound with the arm out", lo_open=True),
        ParamDef("PS_MAX_POS_ERR", 0.25, 0.0, 2.0, "m",
                 "supervisor position-error bound at a panel", lo_open=True),
        ParamDef("PS_AUTO_RESUME", 0.0, 0.0, 1.0, "", "resume by itself when the pilot hands "
                 "control back (0/1)", type=MAV_PARAM_TYPE_UINT8),
    ]
    run = {"PS_MAX_TILT_DEG": max_tilt_deg, "PS_MAX_POS_ERR": max_position_error_m,
           "PS_AUTO_RESUME": 1.0 if auto_resume else 0.0}
    out = []
    for d in defs:
        if d.id in run:
            d = ParamDef(d.id, d.check(run[d.id], "command line"), d.lo, d.hi, d.unit, d.doc,
                         d.type, d.lo_open)
        out.append(d)
    return out


def default_state_dir() -> Path:
    """``$XDG_STATE_HOME/panelsweep`` (default ``~/.local/state/panelsweep``), where the
    journal and the parameters live."""
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "panelsweep"


class ParamStore:
    """Current values of ``defs``, persisted to ``path`` (None: not persisted).

    ``on_change(id, value)`` callbacks run after a successful :meth:`set` (the service applies
    the value to the running objects there)."""

    def __init__(self, defs: Iterable[ParamDef], path: str | Path | None = None):
        self.defs = list(defs)
        self._by_id = {d.id: d for d in self.defs}
        if len(self._by_id) != len(self.defs):
            raise ValueError("duplicate parameter ids")
        self.values: dict[str, float] = {d.id: float(d.default) for d in self.defs}
        self.path = None if path is None else Path(path)
        self._listeners: list[Callable[[str, float], None]] = []
        if self.path is not None and self.path.exists():
            self._load(self.path)

    def _load(self, path: Path) -> None:
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ParamError(f"{path}: cannot read the parameters: {exc}") from None
        if not isinstance(data, dict):
            raise ParamError(f"{path}: expected a JSON object of parameter values")
        for k, v in data.items():
            d = self._by_id.get(k)
            if d is None:
                raise ParamError(f"{path}: {k} = {v!r}: not a panelsweep parameter "
                                 f"({', '.join(self._by_id)})")
            self.values[k] = d.check(v, str(path))

    # ---- access ------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.defs)

    def index(self, pid: str) -> int:
        return [d.id for d in self.defs].index(pid)

    def get_def(self, pid: str) -> ParamDef:
        d = self._by_id.get(pid)
        if d is None:
            raise ParamError(f"{pid}: no such parameter")
        return d

    def __getitem__(self, pid: str) -> float:
        return self.values[self.get_def(pid).id]

    def on_change(self, fn: Callable[[str, float], None]) -> None:
        self._listeners.append(fn)

    def set(self, pid: str, value: float) -> float:
        """Check, store, persist and announce ``value``; returns the stored value."""
        d = self.get_def(pid)
        v = d.check(value)
        self.values[d.id] = v
        self._save()
        for fn in self._listeners:
            fn(d.id, v)
        return v

    def _save(self) -> None:
        if self.path is None:
            return
        from companion.journal import atomic_write_text

        changed = {d.id: self.values[d.id] for d in self.defs
                   if self.values[d.id] != float(d.default)}
        atomic_write_text(self.path, json.dumps(changed, indent=1, sort_keys=True) + "\n")
