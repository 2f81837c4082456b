"""The counterweight slider: DC gear motor on an H-bridge, quadrature encoder, two limit switches.

Section II-F / Fig. 6: the counterweight rides a belt over a pulley of radius r_p; the motor's
encoder gives its position d_c (eq 1) and limit switches stop it at both ends of the rail.

- Motor: gpiozero ``PhaseEnableMotor`` (PWM + direction) or ``Motor`` (two PWM inputs).
  Positive duty moves the counterweight away from the start switch (d_c grows).
- Encoder: x4 quadrature decoding of both edges of both channels (gpiozero
  ``DigitalInputDevice`` callbacks), d_c = L_c/2 + counts · 2π r_p / counts_per_rev once homed.
  A transition that skips a state (both channels changed between two callbacks) is counted as an
  encoder error rather than guessed.
- Limit switches: a raw edge into the switch in the direction of motion cuts the motor at once
  (from the pin callback, not waiting for the control loop); the *reported* state is debounced in
  software against the backend's clock (gpiozero's ``bounce_time`` is not implemented by its mock
  pins, so it could not be tested; a timestamp debounce behaves the same on both).
- Homing (async): drive to the start switch, zero the encoder there at d_c = L_c/2 (eq 4,
  MODEL-NOTES typo 2), back off by ``homing_backoff_mm``.
- Homing also refuses an encoder that counts against the drive (a motor or encoder wired the
  other way round than ``invert_motor`` / ``invert_encoder`` say) after ``WRONG_WAY_M``.
- Stall detector: driven at ``|duty| ≥ stall_min_duty`` and no encoder count for
  ``stall_timeout_ms`` → the motor is cut and a :class:`DeviceFault` latched; ``drive`` with a
  non-zero duty raises it until :meth:`PiSlider.clear_fault` or a new :meth:`PiSlider.home`.

``close()`` cuts the motor and releases the pins (fit pull-downs on the H-bridge inputs,
deploy/WIRING.md, so released pins stay off).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from contextlib import AbstractContextManager

import numpy as np

from hardware.config import SliderConfig
from hardware.interfaces import (  # drive/status/home/stall are shared with the sim backend
    SLIDER_HOMING_POLL_S,
    HardwareError,
    SliderLogic,
)
from hardware.pi import require
from mission.airframe import Airframe

__all__ = [
    "HOMING_POLL_S",
    "WRONG_WAY_M",
    "LimitSwitch",
    "PiSlider",
    "QuadratureDecoder",
    "counts_to_position_m",
    "quadrature_delta",
]

#: Poll period of the homing loop, s (the shared one).
HOMING_POLL_S = SLIDER_HOMING_POLL_S
#: Travel against the commanded direction after which homing calls the wiring wrong, m.
WRONG_WAY_M = 0.002

# Gray-code index of the channel levels (A, B); moving forward A leads B: 00 → 10 → 11 → 01.
_GRAY = {(0, 0): 0, (1, 0): 1, (1, 1): 2, (0, 1): 3}
_PULL_UP = {"up": True, "down": False, "none": None}


class QuadratureDecoder:
    """x4 decoder on two gpiozero input devices; thread-safe (callbacks run on gpiozero's thread).

    ``counts`` grows when channel A leads B (times ``sign``). ``t_last_count`` is the clock time of
    the last good count, ``errors`` the number of skipped-state transitions.
    """

    def __init__(self, gz, pin_a: int, pin_b: int, pull: str, sign: int,
                 clock: Callable[[], float], pin_factory=None):
        pull_up = _PULL_UP[pull]
        active = None if pull_up is not None else True
        self._lock = threading.Lock()
        self._clock = clock
        self._sign = sign
        self.counts = 0
        self.errors = 0
        self.t_last_count = -math.inf
        self._a = gz.DigitalInputDevice(pin_a, pull_up=pull_up, active_state=active,
                                        pin_factory=pin_factory)
        try:
            self._b = gz.DigitalInputDevice(pin_b, pull_up=pull_up, active_state=active,
                                            pin_factory=pin_factory)
        except Exception:
            self._a.close()
            raise
        self._state = self._read()
        for dev in (self._a, self._b):
            dev.when_activated = self._edge
            dev.when_deactivated = self._edge

    def _read(self) -> int:
        return _GRAY[(int(self._a.pin.state), int(self._b.pin.state))]

    def _edge(self) -> None:
        with self._lock:
            new = self._read()
            d = quadrature_delta(self._state, new)
            self._state = new
            if d == 0:
                return
            if d is None:
                self.errors += 1
                return
            self.counts += self._sign * d
            self.t_last_count = self._clock()

    def close(self) -> None:
        """Detach the edge callbacks and release both encoder pins."""
        for dev in (self._a, self._b):
            dev.when_activated = None
            dev.when_deactivated = None
            dev.close()


class LimitSwitch:
    """A limit switch with a timestamp debounce: the reported state is the pin's level once it
    has not changed for ``debounce_s``. ``on_press`` runs on every raw press edge."""

    def __init__(self, gz, name: str, pin: int, pull: str, active_low: bool, debounce_s: float,
                 clock: Callable[[], float], on_press: Callable[[], None], pin_factory=None):
        pull_up = _PULL_UP[pull]
        active = None if pull_up is not None else (not active_low)
        self.name = name
        self._active_low = active_low
        self._debounce = debounce_s
        self._clock = clock
        self._on_press = on_press
        self._lock = threading.Lock()
        self._dev = gz.DigitalInputDevice(pin, pull_up=pull_up, active_state=active,
                                          pin_factory=pin_factory)
        self._raw = self._level_pressed()
        self._stable = self._raw
        self._t_change = -math.inf
        self._dev.when_activated = self._edge
        self._dev.when_deactivated = self._edge

    def _level_pressed(self) -> bool:
        level = int(self._dev.pin.state)
        return level == 0 if self._active_low else level == 1

    def _note(self, raw: bool) -> bool:
        """Record a raw level; True if it changed."""
        if raw == self._raw:
            return False
        self._raw = raw
        self._t_change = self._clock()
        return True

    def _edge(self) -> None:
        with self._lock:
            raw = self._level_pressed()
            changed = self._note(raw)
        if changed and raw:
            self._on_press()

    def raw(self) -> bool:
        """The pin's level right now (True = pressed)."""
        return self._level_pressed()

    def pressed(self) -> bool:
        """Debounced state (True = pressed)."""
        with self._lock:
            self._note(self._level_pressed())  # an edge the callback missed still counts
            if self._clock() - self._t_change >= self._debounce:
                self._stable = self._raw
            return self._stable

    def last(self) -> bool:
        """The debounced state last reported (readable after close)."""
        return self._stable

    def close(self) -> None:
        """Detach the callbacks and release the switch pin."""
        self._dev.when_activated = None
        self._dev.when_deactivated = None
        self._dev.close()


class PiSlider(SliderLogic):
    """The :class:`hardware.interfaces.Slider` on the Pi (see the module docstring); ``drive``,
    ``status``, ``home`` and the stall detector are :class:`~hardware.interfaces.SliderLogic`'s,
    run under the lock the pin callbacks take."""

    _wrong_way_m = WRONG_WAY_M

    def __init__(self, cfg: SliderConfig, af: Airframe, *, pin_factory=None,
                 clock: Callable[[], float] = time.monotonic, name: str = "slider"):
        gz = require("gpiozero")
        self.name = name
        self._cfg = cfg
        self._init_slider(clock, af.slider.metres_per_count, af.slider.d_c_min_m,
                          cfg.homing_duty, cfg.homing_backoff_m, cfg.stall_timeout_s,
                          cfg.stall_min_duty)
        self._lock = threading.RLock()
        self._motor = None
        self._enc: QuadratureDecoder | None = None
        self._start: LimitSwitch | None = None
        self._end: LimitSwitch | None = None
        try:
            if cfg.driver == "pwm_dir":
                self._motor = gz.PhaseEnableMotor(phase=cfg.dir_pin, enable=cfg.pwm_pin, pwm=True,
                                                  pin_factory=pin_factory)
                self._motor.enable_device.frequency = cfg.pwm_frequency_hz
            else:
                self._motor = gz.Motor(forward=cfg.in1_pin, backward=cfg.in2_pin, pwm=True,
                                       pin_factory=pin_factory)
                self._motor.forward_device.frequency = cfg.pwm_frequency_hz
                self._motor.backward_device.frequency = cfg.pwm_frequency_hz
            self._motor.stop()
            self._enc = QuadratureDecoder(gz, cfg.encoder_a_pin, cfg.encoder_b_pin,
                                          cfg.encoder_pull, -1 if cfg.invert_encoder else 1,
                                          clock, pin_factory)
            sw = dict(pull=cfg.switch_pull, active_low=cfg.switch_active_low,
                      debounce_s=cfg.debounce_s, clock=clock, pin_factory=pin_factory)
            self._start = LimitSwitch(gz, "start", cfg.start_switch_pin,
                                      on_press=lambda: self._stop_if_moving(-1), **sw)
            self._end = LimitSwitch(gz, "end", cfg.end_switch_pin,
                                    on_press=lambda: self._stop_if_moving(+1), **sw)
        except Exception as exc:
            self._release_all()
            if isinstance(exc, HardwareError):
                raise
            raise HardwareError(f"{name}: cannot open its pins: {exc}") from exc

    def close(self) -> None:
        """Motor off, then release every pin. Safe to call more than once."""
        if self._closed:
            return
        with self._lock:
            try:
                if self._motor is not None:
                    self._apply(0.0)
            finally:
                self._closed = True
                self._release_all()

    # --- extras ---------------------------------------------------------------------------
    @property
    def encoder_errors(self) -> int:
        """Quadrature transitions that skipped a state (missed edges)."""
        return self._enc.errors

    # --- the SliderLogic hooks ------------------------------------------------------------
    def _exclusive(self) -> AbstractContextManager[object]:
        return self._lock  # the pin callbacks (switch cut-off) take it too

    def _write_motor(self, d: float) -> None:
        v = -d if self._cfg.invert_motor else d
        if v == 0.0:
            self._motor.stop()
        else:
            self._motor.value = v

    def _encoder_counts(self) -> int:
        return self._enc.counts

    def _last_count_t(self) -> float:
        return self._enc.t_last_count

    def _switch(self, direction: int) -> LimitSwitch:
        return self._end if direction > 0 else self._start

    def _switch_pressed(self, direction: int) -> bool:
        sw = self._switch(direction)
        return sw.last() if self._closed else sw.pressed()  # released pins: the last state

    def _limit_hit(self, direction: int) -> bool:
        sw = self._switch(direction)
        return sw.raw() or sw.pressed()  # a raw press stops it before the debounce settles

    # --- internals --------------------------------------------------------------------------
    def _release_all(self) -> None:
        for dev in (self._motor, self._enc, self._start, self._end):
            if dev is not None:
                try:
                    dev.close()
                except Exception:  # releasing the rest matters more
                    pass


# ---- pure functions ---------------------------------------------------------------------------
def quadrature_delta(old: int, new: int) -> int | None:
    """Step between two Gray-code states (0..3, A leading B counts up): +1, −1, 0, or ``None``
    for a skipped state (both channels changed: the direction is unknown)."""
    d = (new - old) % 4
    return {0: 0, 1: 1, 3: -1}.get(d)


def counts_to_position_m(counts: np.ndarray | int, metres_per_count: float,
                         d_c_min_m: float) -> np.ndarray:
    """Counterweight position d_c (m) from encoder counts since the homing zero: the start stop is
    d_c = L_c/2 (eq 4), each count 2π r_p / counts_per_rev (section II-F)."""
    return d_c_min_m + np.asarray(counts) * metres_per_count
