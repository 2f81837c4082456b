"""The slider laws the control loop runs: parts behind one protocol, chosen through one registry.

Every law is one class implementing :class:`companion.contracts.SliderLaw`:
``setpoint(LawInputs) -> LawSetpoint`` each control period and ``reset()`` when a stroke starts,
built as ``LAWS[name](af, settings)``. The control loop (``companion.loops``) fills
:class:`~companion.contracts.LawInputs` and never asks which law it runs; the equations are
:mod:`companion.control`'s (static law (2)+(4) with the contact-moment reference (2c), dynamic
law (25)), a law here decides which one applies when.

Adding a law: one class (here or in its own module) and one line in :data:`LAWS`. The command
line's ``--law`` choices (``panelsweep fly``, ``panelsweep rig``, ``bench/compensation.py``) are
:func:`law_names` / :func:`bench_law_names`; the hook bench (``panelsweep rig``) runs the laws
whose ``on_bench`` is true.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

from companion.contracts import ContactLoad, LawInputs, LawSetpoint, SliderLaw
from mission.errors import PanelsweepError

if TYPE_CHECKING:  # the registry is read by the CLI's parsers, which import no numpy
    import numpy as np

    from mission.airframe import Airframe

__all__ = [
    "LAWS",
    "DynamicSliderLaw",
    "LawSettings",
    "OffSliderLaw",
    "RegisteredLaw",
    "StaticSliderLaw",
    "bench_law_names",
    "law_names",
    "make_law",
]


@dataclass(frozen=True)
class LawSettings:
    """How a law is built. ``loop_rate_hz``/``law_rate_hz``: the control loop's rate and the
    rate (at most the loop's) a law may evaluate its equation at (multi-rate: the counterweight
    moves 13 mm/s at most, so a 50 Hz set-point is far inside its band). ``omega``: the dynamic
    law's outer-loop pole (rad/s). ``hold``: (q_a0 rad, d_c0 m), the static reference held at the
    CoG of that pose (the hook bench's t = 0 reference of (2)); None: the hexacopter centre (the
    flight's). ``fixed_inertia`` (kg m²) / ``pivot`` ((x, z) m in F_B): the dynamic law's pitch
    inertia of the parts (22) does not list and its pitch axis (None / (0, 0) in flight)."""

    loop_rate_hz: float = 50.0
    law_rate_hz: float = 50.0
    omega: float = 1.5
    hold: tuple[np.ndarray, float] | None = None
    fixed_inertia: float | None = None
    pivot: tuple[float, float] = (0.0, 0.0)

    @property
    def every(self) -> int:
        """Evaluate the equation every this many control periods."""
        return max(1, math.ceil(self.loop_rate_hz / self.law_rate_hz - 1e-9))


class RegisteredLaw:
    """What the registry holds: a :class:`~companion.contracts.SliderLaw` class built as
    ``cls(af, settings)``, with its ``--law`` name, a line of help and whether the hook bench
    runs it."""

    name: ClassVar[str] = ""
    help: ClassVar[str] = ""
    on_bench: ClassVar[bool] = False
    holds_cog: ClassVar[bool] = True

    def __init__(self, af: Airframe, settings: LawSettings | None = None) -> None:
        self.af = af

    def setpoint(self, inputs: LawInputs) -> LawSetpoint:
        """The slider set-point for this period."""
        raise NotImplementedError

    def reset(self) -> None:
        """Forget internal state (none by default)."""

    def tune(self, name: str, value: float) -> bool:
        """No tunable parameter by default."""
        return False


class OffSliderLaw(RegisteredLaw):
    """No compensation: the slider holds the airframe's initial d_c whatever the arm does."""

    name: ClassVar[str] = "off"
    help: ClassVar[str] = "no compensation (slider held)"
    on_bench: ClassVar[bool] = False
    holds_cog: ClassVar[bool] = False

    def __init__(self, af: Airframe, settings: LawSettings | None = None) -> None:
        super().__init__(af, settings)
        from companion.control import OffLaw  # lazy: the registry alone imports no numpy

        self._eq = OffLaw(af)

    def setpoint(self, inputs: LawInputs) -> LawSetpoint:
        """The held position (m)."""
        return LawSetpoint(self._eq.setpoint(inputs.q_a), self.name)


class StaticSliderLaw(RegisteredLaw):
    """The static law (2)+(4): the counterweight cancels the arm's weight moment. Along a
    stroke it is the plan's d_c(t) (the planner computed it with the same law along the same
    q_a(t)); while the brush is on a panel (the executor's contact phases, a nominal load given)
    and the machine is not held, the contact-moment reference (2c) at the commanded q_a, so the
    counterweight cancels the brush's contact moment as well."""

    name: ClassVar[str] = "static"
    help: ClassVar[str] = "static law (2)+(4), contact-moment feed-forward (2c) on a panel"
    on_bench: ClassVar[bool] = True

    def __init__(self, af: Airframe, settings: LawSettings | None = None) -> None:
        super().__init__(af, settings)
        from companion.control import StaticLaw

        s = settings or LawSettings()
        self._eq = StaticLaw(af, hold=s.hold)
        # the arm holds still most of the time: the (2c) solve is kept while q_a and load hold
        self._contact_key: tuple[float, float, ContactLoad] | None = None
        self._contact: tuple[float, float] = (math.nan, 0.0)

    def setpoint(self, inputs: LawInputs) -> LawSetpoint:
        """d_c (m) of (2c), the plan's d_c(t) or (2)+(4) at the commanded q_a (see the class)."""
        if inputs.contact is not None and not inputs.held:
            q = inputs.q_a
            key = (float(q[0]), float(q[1]), inputs.contact)
            if key != self._contact_key:
                d = self._eq.setpoint_contact(q, inputs.contact.force_n, inputs.contact.tilt_rad)
                self._contact = (d, self._eq.last_contact_shift)
                self._contact_key = key
            return LawSetpoint(self._contact[0], self.name, self._contact[1])
        if inputs.plan_d_c is not None:
            return LawSetpoint(inputs.plan_d_c, self.name)
        return LawSetpoint(self._eq.setpoint(inputs.q_a), self.name)


class DynamicSliderLaw(RegisteredLaw):
    """The dynamic law (25) while hovering over a panel (the state it was derived for), the
    plain static law (2)+(4) elsewhere and while held or without a measured pitch.

    In flight the attitude loop is closed and leans the vehicle on purpose (to hold station
    against the brush): (25) is fed the part of the pitch the autopilot did not ask for,
    pitch − target, the witness of an unbalanced moment; without a target (the hook bench)
    that is the pitch itself. (25) restarts (integrator, filters) each time it takes over.
    """

    name: ClassVar[str] = "dynamic"
    help: ClassVar[str] = "dynamic law (25) over a panel, static (2)+(4) elsewhere"
    on_bench: ClassVar[bool] = True

    def __init__(self, af: Airframe, settings: LawSettings | None = None) -> None:
        super().__init__(af, settings)
        from companion.control import DynamicLaw, StaticLaw

        s = settings or LawSettings()
        self._eq = DynamicLaw(af, omega=s.omega, fixed_inertia=s.fixed_inertia, pivot=s.pivot)
        self._static = StaticLaw(af, hold=s.hold)
        self._every = s.every
        self._count = 0
        self._d: float | None = None
        self._running = False

    def setpoint(self, inputs: LawInputs) -> LawSetpoint:
        """d_c (m) of (25) (at the law rate) over a panel, else of the static law."""
        if (not inputs.over_panel or inputs.held or inputs.pitch is None
                or not inputs.in_control):
            self._running = False
            d = inputs.plan_d_c if inputs.plan_d_c is not None else \
                self._static.setpoint(inputs.q_a)
            return LawSetpoint(d, StaticSliderLaw.name)
        if not self._running:
            self._eq.reset()
            self._d = None
            self._running = True
        self._count += 1
        if self._count >= self._every or self._d is None:
            self._count = 0
            target = inputs.pitch_target if inputs.pitch_target is not None else 0.0
            self._d = self._eq.setpoint(inputs.q_a, inputs.pitch - target, inputs.pitch_rate,
                                        inputs.t)
        return LawSetpoint(self._d, self.name)

    def reset(self) -> None:
        """A stroke starts: (25)'s integrator and filters start over."""
        self._eq.reset()

    def tune(self, name: str, value: float) -> bool:
        """``omega``: the outer loop's triple pole (rad/s), the gains placed again (26)."""
        if name != "omega":
            return False
        from mission.dynamics import outer_loop_gains

        self._eq.omega = float(value)
        self._eq.k1, self._eq.k2, self._eq.k3 = outer_loop_gains(float(value))
        return True


#: the registry: ``--law`` name -> the law's class (built as ``LAWS[name](af, settings)``)
LAWS: dict[str, type[RegisteredLaw]] = {
    DynamicSliderLaw.name: DynamicSliderLaw,
    StaticSliderLaw.name: StaticSliderLaw,
    OffSliderLaw.name: OffSliderLaw,
}


def law_names() -> tuple[str, ...]:
    """Every registered law's name (the ``--law`` choices of ``panelsweep fly``)."""
    return tuple(LAWS)


def bench_law_names() -> tuple[str, ...]:
    """The laws the hook bench runs (``panelsweep rig --law``)."""
    return tuple(n for n, cls in LAWS.items() if cls.on_bench)


def make_law(name: str, af: Airframe, settings: LawSettings | None = None) -> SliderLaw:
    """The registered law ``name`` for ``af``; an unknown name is one clear error."""
    try:
        cls = LAWS[name]
    except KeyError:
        raise PanelsweepError(f"--law = {name!r}: unknown slider law (choose from "
                              f"{', '.join(law_names())})") from None
    return cls(af, settings or LawSettings())
