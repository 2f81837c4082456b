"""The slider laws the control loop runs: parts behind one protocol, chosen through one registry.

Every law is one class implementing :class:`companion.contracts.SliderLaw`:
``setpoint(LawInputs) -> LawSetpoint`` each control period and ``reset()`` when a stroke starts,
built as ``LAWS[name](af, settings)``. The control loop (``companion.loops``) fills
:class:`~companion.contracts.LawInputs` and never asks which law it runs; the equations are
:mod:`companion.control`'s (static law (2)+(4) with the contact-moment reference (2c), dynamic
law (25)), a law here decides which one applies when.

The laws: ``off``; ``static`` (2)+(4) with the contact-moment feed-forward (2c); ``paper``, the
dynamic law (25) fed the pitch error (``dynamic``, its old name, still accepted:
:data:`LAW_ALIASES`); ``feedback``, the static law as feed-forward plus a slow integral trim that
drives the rotors' front-rear thrust differential η (from the autopilot's motor outputs) to zero
(one common to both stroke directions, one that changes sign with the direction), learnt per
airframe and kept between sorties (:class:`FeedbackSliderLaw`).

Adding a law: one class (here or in its own module) and one line in :data:`LAWS`. The command
line's ``--law`` choices (``panelsweep fly``, ``panelsweep rig``, ``bench/compensation.py``) are
:func:`law_names` / :func:`bench_law_names`; the hook bench (``panelsweep rig``) runs the laws
whose ``on_bench`` is true.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar

from companion.contracts import ContactLoad, LawInputs, LawSetpoint, SliderLaw
from mission.errors import PanelsweepError

if TYPE_CHECKING:  # the registry is read by the CLI's parsers, which import no numpy
    import numpy as np

    from mission.airframe import Airframe

__all__ = [
    "LAWS",
    "LAW_ALIASES",
    "DynamicSliderLaw",
    "FeedbackSliderLaw",
    "LawSettings",
    "OffSliderLaw",
    "RegisteredLaw",
    "StaticSliderLaw",
    "StrokeFeedbackSliderLaw",
    "bench_law_names",
    "law_choices",
    "law_names",
    "make_law",
    "resolve_law",
]


@dataclass(frozen=True)
class LawSettings:
    """How a law is built. ``loop_rate_hz``/``law_rate_hz``: the control loop's rate and the
    rate (at most the loop's) a law may evaluate its equation at (multi-rate: the counterweight
    moves 13 mm/s at most, so a 50 Hz set-point is far inside its band). ``omega``: the dynamic
    law's outer-loop pole (rad/s). ``hold``: (q_a0 rad, d_c0 m), the static reference held at the
    CoG of that pose (the hook bench's t = 0 reference of (2)); None: the hexacopter centre (the
    flight's). ``fixed_inertia`` (kg m²) / ``pivot`` ((x, z) m in F_B): the dynamic law's pitch
    inertia of the parts (22) does not list and its pitch axis (None / (0, 0) in flight).
    ``learnt``: what a learning law learnt on this airframe before (its
    :meth:`RegisteredLaw.learnt`, kept by ``companion.trim``), used from the first period;
    ``trim_omega``: the feedback law's integral bandwidth (rad/s)."""

    loop_rate_hz: float = 50.0
    law_rate_hz: float = 50.0
    omega: float = 1.5
    hold: tuple[np.ndarray, float] | None = None
    fixed_inertia: float | None = None
    pivot: tuple[float, float] = (0.0, 0.0)
    learnt: Mapping[str, float] = field(default_factory=dict)
    trim_omega: float = 0.15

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
    contact_feed_forward: ClassVar[bool] = False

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

    def learnt(self) -> dict[str, float]:
        """What the law learnt about this machine (kept per airframe between sorties and runs,
        ``companion.trim``); nothing by default."""
        return {}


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
    contact_feed_forward: ClassVar[bool] = True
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

    name: ClassVar[str] = "paper"
    help: ClassVar[str] = ("the paper's dynamic law (25) on the pitch error over a panel, static "
                           "(2)+(4) elsewhere (old name: dynamic)")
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


class FeedbackSliderLaw(RegisteredLaw):
    """The static law (2)+(4) with its contact-moment feed-forward (2c) as feed-forward, plus a
    slow integral trim Δd that drives η, the rotors' front-rear thrust differential measured
    from the autopilot's motor outputs (``LawInputs.eta``), to zero.

    Why η and not the pitch: in flight the attitude loop holds the vehicle level, so a CoG
    offset shows up as a steady rotor differential once the autopilot's rate integrator has
    taken it up, not as pitch. η R T is the rotors' pitch torque (T the total thrust, R the arm
    length); with T ≈ M g it is cancelled by moving the counterweight m_c by
    Δd_c = M R η / m_c (d_c grows backwards: η > 0, the CoG forward, moves the weight back).

    What it learns from: the mean of η over the brushing of a panel (the executor's CLEAN
    phase: ``over_panel`` with a contact load), after the first ``SETTLE_S`` of each stroke
    (the touch-down transient), in control, not held, with a fresh η. Not from a single
    instant: along a stroke η carries a part that changes sign with the stroke's direction
    (the counterweight lagging the plan's d_c(t) by up to 9 mm at 13 mm/s, the brush's drag on
    the panel: ±0.02 on the nominal f550, measured), and a trim that followed it within the
    stroke (the first version: a continuous integrator at 7 s) learnt −2.6 cm on a machine
    that needs none. The up and down strokes of a panel cancel that part in their mean; the
    CoG error stays. Nor from settling, between strokes or retracting: there (2c) holds the
    counterweight for a contact the brush does not (yet, any more) make, or the plan moves it
    faster than it goes.

    The part that changes sign with the stroke is learnt too, as its own trim (not fitted to a
    friction model: its size is what η shows): the executor says which way the brush moves
    along each stroke (``LawInputs.stroke_dir``, +1 forward in F_B), the panel's mean η is
    taken per direction, and their half-difference steps ``stroke_trim_m`` the same way their
    mean steps the trim. It is applied as stroke_dir × ``stroke_trim_m`` while a stroke runs
    only: it goes in as the stroke starts, as fast as the slider goes (the brush drags only
    while it moves; held through the reposition, pressed on the panel and still, it cost η
    +0.03-0.07 there, measured), and out again over the stroke's last seconds (the plan says
    when it ends, ``stroke_left_s``) at the trim's rate bound, so that after the panel's last
    stroke only the contact-moment step of (2c) is left for the slider. Samples while it goes
    in (and SETTLE_S after) or out are not learnt from. A panel brushed one way only (less
    than ``MIN_DIR_S`` the other way) cannot tell the two apart: its mean goes to the trim.

    The integral action: when the brush leaves the panel (no contact load any more) after at
    least ``MIN_WINDOW_S`` of such brushing, and that window's mean η is more than
    ``ETA_RESOLUTION`` (0.002, what the witness resolves) from zero, the trim takes the step the
    integrator
    d(Δd)/dt = ω_i M R η / m_c would take over the window's T seconds against that window's
    mean η̄ with its loop closed:  Δd += (1 − e^(−ω_i T)) M R η̄ / m_c  (ω_i = ``trim_omega``,
    0.15 rad/s: 1/ω_i ≈ 7 s, so one panel's 30 s of brushing takes ~99 % of the step). Its
    bandwidth is thus far below the autopilot's own integrator (ArduCopter's pitch-rate PID:
    ATC_RAT_PIT_I / ATC_RAT_PIT_P = 0.135 / 0.135 → 1 rad/s), so the two do not share the
    error: the autopilot takes the fast part, the slider the steady part. The counterweight
    moves to a new trim at no more than half the slider's top speed (13.4 mm/s, airframe
    ``slider``), and holds it along the strokes. Anti-windup: a sample whose set-point is at a
    rail end (eq 4's [L_c/2, L_s − L_c/2]) with η asking further is not counted; the trim
    itself is bounded by the rail's length. The trim is kept through strokes and panels
    (``reset`` keeps it: it is the machine's, not the stroke's), reported by :meth:`learnt` and
    restored from ``LawSettings.learnt`` at the start of the next sortie (both trims).

    What it cannot do: the slider's 13.4 mm/s moves the CoG moment by at most
    m_c g v = 0.066 N·m/s on the f550 (0.5 kg counterweight); the brush's contact moment changes
    by ~1 N × 0.45 m within a few tenths of a second when it lands on or leaves the panel
    (≈ 1 N·m/s), fifteen times more. Those transients stay the autopilot's; the trim and the
    (2c) feed-forward take the steady part. Feed-forward of the planned arm accelerations is
    not added for the same reason: the five-bar's reaction torques (Q1, Q2 of (22)) last the
    tenths of a second of an acceleration ramp, far beyond the slider's reach.
    """

    name: ClassVar[str] = "feedback"
    help: ClassVar[str] = ("static (2)+(4)+(2c) feed-forward plus a slow integral trim driving "
                           "the rotors' front-rear thrust differential (SERVO_OUTPUT_RAW) to 0")
    on_bench: ClassVar[bool] = False   # the hook bench has no rotors: no witness
    contact_feed_forward: ClassVar[bool] = True

    #: a gap in the control periods longer than this (s) is not integrated over
    MAX_DT_S = 0.1
    #: the first seconds of each stroke are not learnt from (the brush landing)
    SETTLE_S = 1.0
    #: a panel brushed for less than this (s) teaches nothing (too few strokes to cancel)
    MIN_WINDOW_S = 5.0
    #: each direction brushed at least this long (s): the direction's part is learnt too
    MIN_DIR_S = 2.0
    #: a panel's mean η within this is no CoG error: what the witness resolves while brushing.
    #: In hover the companion's η and the simulator's truth agree in the mean within 0.001
    #: (tests/companion/test_motor_witness.py); while brushing, on the model's own machine, the
    #: truth's mean over the contact is −0.0006 and the companion's over the learning window
    #: (phase clean, after each stroke's first second) −0.0010: a trim of −1.6 mm followed it
    #: and raised η free 12 % over static's (bench --quick, nominal f550). The presets' CoG
    #: errors are 0.006-0.03 of η
    ETA_RESOLUTION = 0.002
    #: learn and apply the part that changes sign with the stroke's direction
    #: (``feedback-stroke``); off in ``feedback``, which learns the panel's mean only
    BY_DIRECTION: ClassVar[bool] = False

    def __init__(self, af: Airframe, settings: LawSettings | None = None) -> None:
        super().__init__(af, settings)
        s = settings or LawSettings()
        self._ff = StaticSliderLaw(af, s)
        self.omega = float(s.trim_omega)
        # Δd_c per unit η: M R / m_c (m)
        self._gain_m = (af.total_flight_mass_kg * af.hexacopter.arm_length_m
                        / af.slider.m_c_kg)
        self._d_lo, self._d_hi = af.slider.d_c_min_m, af.slider.d_c_max_m
        self._trim_max = self._d_hi - self._d_lo
        self._rate_max = 0.5 * af.slider.max_speed_m_s
        #: the learnt trim (m, + = further back) and its part per stroke direction (m, applied
        #: as stroke_dir × it while a stroke runs); ``_applied`` / ``_applied_dir`` follow them
        #: at the rates of the class docstring
        self.trim_m = self._bounded(s.learnt.get("trim_d_c_m", 0.0), self._trim_max)
        self.stroke_trim_m = (self._bounded(s.learnt.get("stroke_trim_d_c_m", 0.0),
                                            0.5 * self._trim_max) if self.BY_DIRECTION else 0.0)
        self._applied = self.trim_m
        self._applied_dir = 0.0
        self._t_prev: float | None = None
        self._stroke_t0: float | None = None     # when the current brushing stretch began
        # ∫ η dt over this panel's learnt samples and their duration (s), per stroke direction
        self._sum = {-1: 0.0, 0: 0.0, 1: 0.0}
        self._dur = {-1: 0.0, 0: 0.0, 1: 0.0}

    @staticmethod
    def _bounded(v: float, lim: float) -> float:
        v = float(v)
        return min(max(v if math.isfinite(v) else 0.0, -lim), lim)

    def setpoint(self, inputs: LawInputs) -> LawSetpoint:
        """The static law's d_c (m) plus the trim, within the rail (class docstring)."""
        ff = self._ff.setpoint(inputs)
        t_prev, self._t_prev = self._t_prev, inputs.t
        dt = inputs.t - t_prev if t_prev is not None else 0.0
        dt = dt if 0.0 < dt <= self.MAX_DT_S else 0.0
        brushing = (inputs.in_control and not inputs.held and inputs.over_panel
                    and inputs.contact is not None)
        if not brushing:
            self._stroke_t0 = None
        elif self._stroke_t0 is None:
            self._stroke_t0 = inputs.t
        sdir = (max(-1, min(1, int(inputs.stroke_dir)))
                if inputs.contact is not None and self.BY_DIRECTION else 0)
        if inputs.contact is None:
            self._commit()
        # the counterweight goes to a new trim at the rate bound; to the stroke direction's
        # part as fast as the slider goes, from the stroke's start and back to none at its
        # end: the brush drags only while it moves along the panel (pressed on it between
        # strokes, or settling, it does not; measured: a part held through the reposition
        # cost η +0.03-0.07 there)
        step = self._rate_max * dt
        self._applied += min(max(self.trim_m - self._applied, -step), step)
        target = sdir * self.stroke_trim_m if inputs.over_panel else 0.0
        # and out again over the stroke's last seconds (the plan says when it ends): at its
        # end the drag stops, and after the last one the contact-moment set-point (2c) goes
        # too, a 7 cm step the slider needs 5 s for; the direction's part would add to it
        t_out = abs(self.stroke_trim_m) / self._rate_max
        ending = (inputs.stroke_left_s is not None and inputs.over_panel
                  and inputs.stroke_left_s < t_out)
        if ending:
            target *= max(0.0, float(inputs.stroke_left_s)) / t_out  # type: ignore[arg-type]
        step = 2.0 * self._rate_max * dt
        self._applied_dir += min(max(target - self._applied_dir, -step), step)
        if self._applied_dir != target and self._stroke_t0 is not None:
            self._stroke_t0 = inputs.t   # learnt from once the slider has had SETTLE_S there
        d = ff.d_c_m + self._applied + self._applied_dir
        learning = (brushing and inputs.eta is not None and not ending
                    and inputs.t - self._stroke_t0 >= self.SETTLE_S)  # type: ignore[operator]
        if learning and dt > 0.0:
            eta = float(inputs.eta)  # type: ignore[arg-type]
            # anti-windup: a sample asking past a rail end is not counted
            if not ((d >= self._d_hi and eta > 0) or (d <= self._d_lo and eta < 0)):
                self._sum[sdir] += eta * dt
                self._dur[sdir] += dt
        d = min(max(d, self._d_lo), self._d_hi)
        named = learning or self._applied != 0.0 or self._applied_dir != 0.0
        return LawSetpoint(d, self.name if named else ff.law, ff.cog_ref_m)

    def _commit(self) -> None:
        """The brush left the panel: the integrator's step against the panel's mean η, split
        into the part common to both stroke directions and the part that changes sign with
        the direction when the panel was brushed both ways (class docstring)."""
        total = sum(self._dur.values())
        if total >= self.MIN_WINDOW_S:
            k = (1.0 - math.exp(-self.omega * total)) * self._gain_m
            fwd, back = self._dur[1], self._dur[-1]
            if min(fwd, back) >= self.MIN_DIR_S:
                m_f, m_b = self._sum[1] / fwd, self._sum[-1] / back
                mean = 0.5 * (m_f + m_b)
                self.stroke_trim_m += k * 0.5 * (m_f - m_b)
            else:   # one way only: the direction's part cannot be told from the CoG's
                mean = sum(self._sum.values()) / total
            if abs(mean) > self.ETA_RESOLUTION:
                self.trim_m += k * mean
            self.trim_m = self._bounded(self.trim_m, self._trim_max)
            self.stroke_trim_m = self._bounded(self.stroke_trim_m, 0.5 * self._trim_max)
        for key in self._sum:
            self._sum[key] = self._dur[key] = 0.0

    def tune(self, name: str, value: float) -> bool:
        """``trim_omega``: the trim's integral bandwidth (rad/s)."""
        if name != "trim_omega" or not (math.isfinite(value) and value >= 0):
            return False
        self.omega = float(value)
        return True

    def learnt(self) -> dict[str, float]:
        """``trim_d_c_m``: the learnt counterweight trim (m, + = further back); with
        ``BY_DIRECTION``, ``stroke_trim_d_c_m``: its part per stroke direction (m, further back
        by it while the brush moves forward, further forward while it moves back)."""
        if not self.BY_DIRECTION:
            return {"trim_d_c_m": self.trim_m}
        return {"trim_d_c_m": self.trim_m, "stroke_trim_d_c_m": self.stroke_trim_m}


class StrokeFeedbackSliderLaw(FeedbackSliderLaw):
    """:class:`FeedbackSliderLaw` with the part of η that changes sign with the stroke's
    direction learnt and applied as its own trim (``BY_DIRECTION``; the class docstring there).

    Measured (``bench/compensation.py --quick --law static --law feedback-stroke``, seed 0,
    second flight against static): η brushing 0.75x on the nominal f550 (``feedback``: 1.00x),
    0.28x on ``brush+60g``, 0.46x on ``pack-heavy``, 0.56x on ``body-cog+8mm``; but the pitch
    error brushing 1.03-1.09x static's (0.96x on ``pack-heavy``), and on the nominal machine
    η free 1.14x and the composite CoG shift 1.12x: the slider, already at 0.8 of its speed
    along the strokes, falls up to 2 cm behind while the part goes in. Not the default
    feedback law for that; kept under its own name for the bench."""

    name: ClassVar[str] = "feedback-stroke"
    help: ClassVar[str] = ("feedback, with the part of eta that changes sign with the stroke's "
                           "direction (the brush's drag) learnt as its own trim")
    BY_DIRECTION: ClassVar[bool] = True


#: the registry: ``--law`` name -> the law's class (built as ``LAWS[name](af, settings)``)
LAWS: dict[str, type[RegisteredLaw]] = {
    FeedbackSliderLaw.name: FeedbackSliderLaw,
    StrokeFeedbackSliderLaw.name: StrokeFeedbackSliderLaw,
    DynamicSliderLaw.name: DynamicSliderLaw,
    StaticSliderLaw.name: StaticSliderLaw,
    OffSliderLaw.name: OffSliderLaw,
}

#: old ``--law`` names still accepted: old name -> registered name
LAW_ALIASES: dict[str, str] = {"dynamic": DynamicSliderLaw.name}


def law_names() -> tuple[str, ...]:
    """Every registered law's name (what ``bench/compensation.py`` flies)."""
    return tuple(LAWS)


def law_choices() -> tuple[str, ...]:
    """What ``--law`` accepts: the registered names and the old ones (:data:`LAW_ALIASES`)."""
    return law_names() + tuple(LAW_ALIASES)


def resolve_law(name: str) -> str:
    """The registered name of ``name`` (an old name resolved)."""
    return LAW_ALIASES.get(name, name)


def bench_law_names() -> tuple[str, ...]:
    """The laws the hook bench runs (``panelsweep rig --law``), old names too."""
    names = tuple(n for n, cls in LAWS.items() if cls.on_bench)
    return names + tuple(a for a, n in LAW_ALIASES.items() if n in names)


def make_law(name: str, af: Airframe, settings: LawSettings | None = None) -> SliderLaw:
    """The registered law ``name`` for ``af``; an unknown name is one clear error."""
    try:
        cls = LAWS[resolve_law(name)]
    except KeyError:
        raise PanelsweepError(f"--law = {name!r}: unknown slider law (choose from "
                              f"{', '.join(law_names())})") from None
    return cls(af, settings or LawSettings())
