"""Machine error: the simulated machine is not the companion's model of it.

The companion plans and compensates with the nominal airframe (the mission's TOML file); a real
build never weighs what its file says. A :class:`MachineError` turns the nominal airframe into the
machine the simulator flies (the truth), applied once where the world is built
(:class:`sim_bridge.world.World` ``machine_error=``), never inside the physics step; only
``wet-brush`` changes the machine during the flight, through a step hook that adds water to the
brush while it touches a panel.

Named presets (``panelsweep fly --sim --machine-error NAME``, repeatable, composed in order):

``brush+60g``       the brush head and its motor weigh 60 g more than the build sheet
                    (brush.m_n_kg + 0.060: a heavier motor, a bigger head)
``rail-cog+15mm``   the slider rail's CoG 15 mm further forward than modelled
                    (slider.rail_cog_m x + 0.015: motor and pulley mounted forward)
``pack-heavy``      a heavier flight pack rides the slider: 0.62 kg, not 0.50
                    (slider.m_c_kg = 0.62, a 4S 5200 mAh pack in place of the 4500 mAh one)
``link-mass+20%``   every five-bar link 20 % heavier (arm.m1..m4 x 1.2: thicker acrylic)
``body-cog+8mm``    the hexacopter's own CoG 8 mm forward of its rotor centre (GPS mast,
                    companion computer; the airframe file has no such field: sim only)
``wet-brush``       the bristles soak up water while brushing: +2 g per second of contact,
                    at most +40 g (no drying)

Explicit overrides (same flag): ``SECTION.KEY=VALUE`` sets an airframe number,
``SECTION.KEY+=DELTA`` adds to it, ``SECTION.KEY*=FACTOR`` scales it (``slider.rail_cog_m.x`` /
``.z`` for the rail CoG's components); ``body_cog_x_m=VALUE`` / ``body_cog_z_m`` the body CoG
offset (m, F_B); ``wet_brush_g_per_s=``, ``wet_brush_max_g=`` the soaking. Every result is
validated as an airframe (``mission.airframe``'s ranges); a bad spec is one
:class:`MachineErrorSpecError` naming it and why.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from typing import Any

from mission.airframe import Airframe
from mission.errors import PanelsweepError

__all__ = [
    "MACHINE_ERRORS",
    "MachineError",
    "MachineErrorSpecError",
    "WetBrush",
    "machine_error",
]


class MachineErrorSpecError(PanelsweepError):
    """A ``--machine-error`` spec that is not a preset nor a valid override."""


@dataclass(frozen=True)
class MachineError:
    """What the simulated machine differs by: airframe edits (``(path, op, value)``, ``op`` one
    of ``=``, ``+=``, ``*=``; ``path`` like ``brush.m_n_kg`` or ``slider.rail_cog_m.x``), the
    hexacopter's own CoG offset (x, z) m in F_B (the airframe puts it at F_B's origin), and the
    brush's water uptake while in contact (g/s, cap g). ``names`` the specs it was built from."""

    edits: tuple[tuple[str, str, float], ...] = ()
    body_cog_m: tuple[float, float] = (0.0, 0.0)
    wet_brush_g_per_s: float = 0.0
    wet_brush_max_g: float = 0.0
    names: tuple[str, ...] = field(default=())

    @property
    def nominal(self) -> bool:
        """No error at all: the simulated machine is the model."""
        return (not self.edits and self.body_cog_m == (0.0, 0.0)
                and self.wet_brush_g_per_s == 0.0)

    def then(self, other: MachineError) -> MachineError:
        """This error, then ``other`` (edits in order; offsets add; the later soaking wins)."""
        wet = other if other.wet_brush_g_per_s else self
        return MachineError(self.edits + other.edits,
                            (self.body_cog_m[0] + other.body_cog_m[0],
                             self.body_cog_m[1] + other.body_cog_m[1]),
                            wet.wet_brush_g_per_s, wet.wet_brush_max_g,
                            self.names + other.names)

    def apply(self, af: Airframe) -> Airframe:
        """The simulated machine's airframe: ``af`` with the edits, validated again."""
        if not self.edits:
            return af
        d = {**af.model_dump(), "source": af.source}
        for path, op, value in self.edits:
            _edit(d, path, op, value)
        try:
            out = Airframe.model_validate(d)
        except Exception as e:  # pydantic's ValidationError: one line naming the spec
            first = str(e).splitlines()
            why = " ".join(first[1:3]).strip() if len(first) > 2 else str(e)
            raise MachineErrorSpecError(f"--machine-error {' '.join(self.names)}: the machine "
                                        f"is no valid airframe: {why}") from None
        return out

    def describe(self) -> str:
        """One line for logs and the summary."""
        return ", ".join(self.names) if self.names else "none (the model)"


_PATH = re.compile(r"^(?P<path>[a-z_][a-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*){1,2})"
                   r"\s*(?P<op>\+=|\*=|=)\s*(?P<value>.+)$")
_SIM_KEYS = ("body_cog_x_m", "body_cog_z_m", "wet_brush_g_per_s", "wet_brush_max_g")

#: the named presets (documented in the module docstring)
MACHINE_ERRORS: dict[str, MachineError] = {
    "brush+60g": MachineError(edits=(("brush.m_n_kg", "+=", 0.060),)),
    "rail-cog+15mm": MachineError(edits=(("slider.rail_cog_m.x", "+=", 0.015),)),
    "pack-heavy": MachineError(edits=(("slider.m_c_kg", "=", 0.62),)),
    "link-mass+20%": MachineError(edits=tuple((f"arm.m{i}_kg", "*=", 1.2) for i in range(1, 5))),
    "body-cog+8mm": MachineError(body_cog_m=(0.008, 0.0)),
    "wet-brush": MachineError(wet_brush_g_per_s=2.0, wet_brush_max_g=40.0),
}


def machine_error(specs: Iterable[str] | None) -> MachineError:
    """The machine error of ``specs`` (preset names and overrides, in order); none: nominal."""
    out = MachineError()
    for raw in specs or ():
        spec = str(raw).strip()
        if spec in MACHINE_ERRORS:
            one = replace(MACHINE_ERRORS[spec], names=(spec,))
        else:
            one = _override(spec)
        out = out.then(one)
    return out


def _number(spec: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise MachineErrorSpecError(f"--machine-error {spec!r}: {text!r} is not a number") \
            from None
    if not math.isfinite(v):
        raise MachineErrorSpecError(f"--machine-error {spec!r}: {text!r} is not finite")
    return v


def _override(spec: str) -> MachineError:
    key, eq, val = spec.partition("=")
    if eq and key.strip() in _SIM_KEYS:
        v = _number(spec, val.strip())
        k = key.strip()
        if k.startswith("wet") and v < 0:
            raise MachineErrorSpecError(f"--machine-error {spec!r}: must be >= 0")
        if k == "body_cog_x_m":
            return MachineError(body_cog_m=(v, 0.0), names=(spec,))
        if k == "body_cog_z_m":
            return MachineError(body_cog_m=(0.0, v), names=(spec,))
        if k == "wet_brush_g_per_s":
            return MachineError(wet_brush_g_per_s=v, wet_brush_max_g=40.0, names=(spec,))
        return MachineError(wet_brush_g_per_s=2.0, wet_brush_max_g=v, names=(spec,))
    m = _PATH.match(spec)
    if m is None:
        raise MachineErrorSpecError(
            f"--machine-error {spec!r}: not a preset ({', '.join(MACHINE_ERRORS)}) nor an "
            "override SECTION.KEY=VALUE / +=DELTA / *=FACTOR")
    path, op = m["path"], m["op"]
    value = _number(spec, m["value"].strip())
    # check the path against a real airframe's fields now, not at the world's build
    from mission.airframe import load_airframe

    _edit(load_airframe().model_dump(), path, op, value, spec)
    return MachineError(edits=((path, op, value),), names=(spec,))


def _edit(d: dict[str, Any], path: str, op: str, value: float, spec: str | None = None) -> None:
    parts = path.split(".")
    where = spec or path
    sec = d.get(parts[0])
    if not isinstance(sec, dict) or parts[1] not in sec:
        raise MachineErrorSpecError(f"--machine-error {where!r}: the airframe has no "
                                    f"{'.'.join(parts[:2])}")
    cur = sec[parts[1]]
    if len(parts) == 3:
        if not (isinstance(cur, (list, tuple)) and len(cur) == 2 and parts[2] in ("x", "z")):
            raise MachineErrorSpecError(f"--machine-error {where!r}: {'.'.join(parts[:2])} "
                                        "has no .x / .z components")
        i = 0 if parts[2] == "x" else 1
        vec = list(cur)
        vec[i] = _op(float(vec[i]), op, value)
        sec[parts[1]] = vec
        return
    if not isinstance(cur, (int, float)) or isinstance(cur, bool):
        raise MachineErrorSpecError(f"--machine-error {where!r}: {path} is not a number")
    new = _op(float(cur), op, value)
    sec[parts[1]] = round(new) if isinstance(cur, int) else new


def _op(cur: float, op: str, value: float) -> float:
    return value if op == "=" else cur + value if op == "+=" else cur * value


class WetBrush:
    """World step hook: while the brush touches a panel it takes up ``g_per_s`` grams of water
    per second, up to ``max_g``; the simulated machine's brush mass (and with it the arm plant's
    CoG and the vehicle's mass) is updated each time another gram has been taken up, so the
    physics step itself never changes. ``added_kg`` is the water carried so far."""

    def __init__(self, base: Airframe, g_per_s: float, max_g: float) -> None:
        self.base = base
        self.rate_kg_s = g_per_s / 1000.0
        self.max_kg = max_g / 1000.0
        self.added_kg = 0.0
        self._applied = 0.0

    def __call__(self, world: Any) -> None:
        if not world.arm.in_contact or self.added_kg >= self.max_kg:
            return
        self.added_kg = min(self.max_kg, self.added_kg + self.rate_kg_s * world.dt)
        if self.added_kg - self._applied >= 1e-3 or self.added_kg >= self.max_kg:
            self._applied = self.added_kg
            d = {**self.base.model_dump(), "source": self.base.source}
            d["brush"]["m_n_kg"] += self.added_kg
            # validated anew: the airframe's derived masses (m_T) are cached per instance
            world.set_machine(Airframe.model_validate(d))
