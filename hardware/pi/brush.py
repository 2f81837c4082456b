"""The spin-brush motor: a PWM pin (logic-level MOSFET or brushed ESC input) or a relay."""

from __future__ import annotations

from hardware.config import BrushConfig
from hardware.interfaces import HardwareError, checked_command
from hardware.pi import require

__all__ = ["PiBrush"]


class PiBrush:
    """:class:`hardware.interfaces.Brush` on one BCM pin.

    PWM mode: duty in [0, 1] on gpiozero ``PWMOutputDevice``. Relay mode: gpiozero
    ``OutputDevice``, on for any duty > 0 (``duty()`` then reports 1.0). Starts off;
    ``close()`` turns it off and releases the pin (a pull-down on the driver input keeps it off).
    """

    def __init__(self, cfg: BrushConfig, *, pin_factory=None, name: str = "brush"):
        gz = require("gpiozero")
        self.name = name
        self._relay = cfg.mode == "relay"
        self._duty = 0.0
        self._closed = False
        try:
            if self._relay:
                self._dev = gz.OutputDevice(cfg.pin, active_high=cfg.active_high,
                                            initial_value=False, pin_factory=pin_factory)
            else:
                self._dev = gz.PWMOutputDevice(cfg.pin, active_high=cfg.active_high,
                                               initial_value=0.0,
                                               frequency=int(cfg.pwm_frequency_hz),
                                               pin_factory=pin_factory)
        except Exception as exc:
            raise HardwareError(f"{name}: cannot open BCM {cfg.pin}: {exc}") from exc

    def set_duty(self, duty: float) -> None:
        """Duty in [0, 1] (clipped; a relay is on for any duty > 0)."""
        d = checked_command(self.name, "set_duty", self._closed, duty, "duty", 0.0, 1.0)
        if self._relay:
            d = 1.0 if d > 0 else 0.0
            self._dev.value = bool(d)
        else:
            self._dev.value = d
        self._duty = d

    def duty(self) -> float:
        """The duty applied (relay: 0.0 or 1.0)."""
        return self._duty

    def close(self) -> None:
        """Off, then release the pin. Safe to call more than once."""
        if self._closed:
            return
        try:
            self._dev.off()
            self._duty = 0.0
        finally:
            self._closed = True
            self._dev.close()
