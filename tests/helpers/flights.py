"""Small missions flown in the simulator by ``panelsweep fly --sim``'s code, and readers of
what a flight wrote (events, reactions, strokes done)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from companion.cli.fly import FlyConfig, fly_mission
from companion.summary import read_events

ROOT = Path(__file__).resolve().parents[2]

TINY = """\
name: tiny
origin: {lat: 24.4539, lon: 54.3773}   # altitude_ref home (the default): the take-off height
airframe: f550
cleaning:
  passes: 1
  stroke_speed_m_s: max
  hover_offset_y_m: auto
  hover_offset_z_m: auto
  transit_alt_m: 3.0
panels:
"""
PANEL = """\
  - id: {pid}
    corner: {{east_m: {east}, north_m: 2.0, up_m: 0.3}}
    azimuth_deg: 180
    tilt_deg: 20
    width_m: {w}
    length_m: {length}
"""


#: The simulated autopilot's return for the test flights (``fly --sim-param``): RTL at the
#: tiny mission's 3 m transit height and no loiter over home before the descent, as a
#: low-rooftop site would set them, instead of ArduCopter's default climb to 15 m and 5 s loiter
#: (PX4: 30 m). It shortens a two-stroke flight from 150 to 123 simulated s, 0.75x its CPU
#: (``python bench/test_flight.py``), all of it after the "done" phase, which the metrics leave
#: out; the RTL with the defaults is still flown by the rooftop demo (test_fly_sim), the
#: reference flight, the example flights and test_vehicle_facade.
LOW_RTL = {"arducopter": ("RTL_ALT=300", "RTL_LOIT_TIME=0"), "px4": ("RTL_RETURN_ALT=3",)}


def low_rtl_args(flavor: str = "arducopter") -> list[str]:
    """:data:`LOW_RTL` as ``fly --sim`` options (``["--sim-param", "RTL_ALT=300", ...]``)."""
    return [a for item in LOW_RTL[flavor] for a in ("--sim-param", item)]


#: strokes of a tiny panel by its width (m), the 0.10 m brush's lanes: 0.10 -> 2, 0.20 -> 3,
#: 0.30 -> 5 (the planner's overlap and end overrun)
STROKES_BY_WIDTH = {0.10: 2, 0.20: 3, 0.30: 5}


def tiny_mission(d: Path, panels: int = 1, narrow: bool = False,
                 widths: Sequence[float] | None = None) -> Path:
    """A mission of ``panels`` small panels (0.30 × 0.25 m, then 0.20 × 0.25 m) in a row;
    ``narrow``: every panel 0.10 m wide, two strokes (for tests of a reaction on the first
    stroke, which need a stroke after it but not five); ``widths``: each panel's width (m)
    instead (:data:`STROKES_BY_WIDTH`: a test that needs a stroke before and after a
    reaction on the second flies 0.20 m, three strokes)."""
    if widths is None:
        widths = [0.10 if narrow else (0.30 if i == 0 else 0.20) for i in range(panels)]
    if len(widths) != panels:
        raise ValueError(f"{panels} panels but {len(widths)} widths")
    text = TINY + "".join(PANEL.format(pid=f"T{i + 1}", east=1.0 + 0.6 * i, w=w, length=0.25)
                          for i, w in enumerate(widths))
    d.mkdir(parents=True, exist_ok=True)
    p = d / "tiny.yaml"
    p.write_text(text)
    return p


class OnBrush:
    """World hook: inject ``kind(*args)`` ``delay`` s after the brush first spins (simulated
    time), optionally ``then`` another fault ``then_after`` s later. ``t`` records when."""

    def __init__(self, kind: str, *args: Any, delay: float = 2.0,
                 then: tuple[str, tuple[Any, ...]] | None = None, then_after: float = 8.0,
                 nth_brush: int = 1):
        self.kind, self.args, self.delay = kind, args, delay
        self.then, self.then_after = then, then_after
        self.nth = nth_brush
        self.t: float | None = None
        self.t_then: float | None = None
        self._on: float | None = None
        self._count = 0
        self._was_on = False

    def __call__(self, world: Any) -> None:
        world.on_step(self._step)

    def _step(self, w: Any) -> None:
        on = w.arm.brush_duty > 0
        if on and not self._was_on:
            self._count += 1
            if self._count == self.nth:
                self._on = w.t
        self._was_on = on
        if self.t is None and self._on is not None and w.t - self._on >= self.delay:
            getattr(w.faults, self.kind)(*self.args)
            self.t = w.t
        if (self.then is not None and self.t is not None and self.t_then is None
                and w.t - self.t >= self.then_after):
            getattr(w.faults, self.then[0])(*self.then[1])
            self.t_then = w.t


def fly(tmp: Path, *, panels: int = 1, hook: Any = None, narrow: bool = False,
        widths: Sequence[float] | None = None, **kw: Any) -> dict[str, Any]:
    """Fly the tiny mission in the simulator (``narrow``: two-stroke panels; ``widths``: see
    :func:`tiny_mission`); returns the summary (flight dir in tmp/f). No PNGs unless
    ``plots=True`` (~2-4 s of CPU a flight that no test of these flights looks at;
    test_fly_sim's rooftop flight and test_service_unit check that a flight writes them); the
    low RTL of :data:`LOW_RTL` unless ``sim_params`` says otherwise."""
    kw.setdefault("plots", False)
    kw.setdefault("sim_params", LOW_RTL[kw.get("flavor", "arducopter")])
    cfg = FlyConfig(mission=str(tiny_mission(tmp, panels, narrow, widths)), sim=True, quiet=True,
                    takeoff_alt=2.0, flight_dir=str(tmp / "f"), **kw)
    return fly_mission(cfg, progress=False, world_hook=hook)


def events(tmp: Path) -> list[dict[str, Any]]:
    return read_events(tmp / "f" / "events.jsonl")


def reactions(tmp: Path) -> list[dict[str, Any]]:
    return [e for e in events(tmp) if e["kind"] == "supervisor" and not e["cleared"]]


def strokes_done(tmp: Path) -> list[str]:
    return [e["key"] for e in events(tmp) if e["kind"] == "stroke_done"]


# ---- the README demo on the shipped example --------------------------------------------------
