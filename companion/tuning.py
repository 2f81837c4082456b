"""Is the autopilot's pitch tuned for the machine it flies? A preflight warning.

The arm, the brush and the counterweight lie in the x-z plane: they add to the pitch inertia and
hardly to the roll inertia (f550, arm stowed, counterweight where the static law puts it: Iyy
0.169, Ixx 0.042 kg·m², 4.0x; ``mission.cog.composite_inertia``). An autopilot's rate loops
output a normalised torque, so the same P gain gives an axis a loop gain in proportion to its
torque authority over its inertia (``mission.motors.roll_pitch_authority``). Gains tuned on the
bare frame, where pitch and roll are alike, leave pitch with a third of roll's loop gain:
against a real ArduCopter 4.7 SITL flying our coupled plant (``--model JSON``) with stock hexa
gains (ATC_RAT_PIT_P = ATC_RAT_RLL_P = 0.135) the vehicle oscillated ±55° in pitch only, from
the first transit until the EKF failsafe landed it; with ATC_RAT_PIT_P/I/D scaled by the ratio
below (x3.50) it flew and cleaned 98.7 % (tests/companion/test_real_autopilot.py).

The check compares the autopilot's pitch/roll rate-P ratio with the ratio that gives both axes
the same loop gain, (Iyy / Ixx) · (A_roll / A_pitch) (``mission.motors.pitch_roll_gain_ratio``),
and warns (STATUSTEXT and the log) when they differ by more than :data:`TOLERANCE` either way.
It only warns: a tuned airframe may have reasons this model does not know (a different motor
layout, a notch filter), and AUTOTUNE is the remedy, not a refusal. The roll gain is the
reference because the arm barely changes roll. The slider moves the counterweight over its rail
in flight (ratio 2.4-3.8 on the f550), which the factor-2 tolerance covers.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from mission.cog import static_slider_setpoint
from mission.motors import pitch_roll_gain_ratio

__all__ = ["RATE_P_PARAMS", "TOLERANCE", "RateGainCheck", "check_rate_gains",
           "preflight_tuning", "scaled_pitch_gains"]

log = logging.getLogger(__name__)

#: (roll, pitch) rate-loop P parameter names per autopilot flavour
RATE_P_PARAMS = {"arducopter": ("ATC_RAT_RLL_P", "ATC_RAT_PIT_P"),
                 "px4": ("MC_ROLLRATE_P", "MC_PITCHRATE_P")}
#: the pitch/roll gain ratio may be this factor off the wanted one before a warning
TOLERANCE = 2.0


def scaled_pitch_gains(roll: dict[str, float], ratio: float) -> dict[str, float]:
    """ArduCopter pitch rate gains from the roll ones (``{"P": .., "I": .., "D": ..}``) times
    ``ratio``: the manual equivalent of AUTOTUNE's pitch result for a machine whose roll is
    tuned (DEVELOPERS.md uses it for SITL)."""
    return {f"ATC_RAT_PIT_{k}": round(v * ratio, 5) for k, v in roll.items()}


@dataclass(frozen=True)
class RateGainCheck:
    roll_p: float
    pitch_p: float
    wanted_ratio: float
    params: tuple[str, str]

    @property
    def ratio(self) -> float:
        return self.pitch_p / self.roll_p

    @property
    def ok(self) -> bool:
        return 1.0 / TOLERANCE <= self.ratio / self.wanted_ratio <= TOLERANCE

    def message(self) -> str:
        r, p = self.params
        way = "too soft" if self.ratio < self.wanted_ratio else "too stiff"
        return (f"pitch rate gain {way} for this machine: {p} {self.pitch_p:g} / {r} "
                f"{self.roll_p:g} = {self.ratio:.2f}, the arm's pitch inertia wants "
                f"{self.wanted_ratio:.2f} (expect pitch oscillation; run AUTOTUNE on pitch "
                f"or scale the pitch rate P/I/D by {self.wanted_ratio / self.ratio:.2f})")

    def short(self) -> str:
        """The STATUSTEXT (50 characters)."""
        return f"PS tune pitch: PIT/RLL {self.ratio:.2f} want {self.wanted_ratio:.2f}"


def check_rate_gains(roll_p: float, pitch_p: float, wanted_ratio: float,
                     params: tuple[str, str] = RATE_P_PARAMS["arducopter"]) -> RateGainCheck:
    """The rate gains the autopilot reported against the wanted pitch/roll ratio."""
    if not (math.isfinite(roll_p) and roll_p > 0 and math.isfinite(pitch_p) and pitch_p > 0):
        raise ValueError(f"rate gains must be positive: {params[0]} {roll_p!r}, "
                         f"{params[1]} {pitch_p!r}")
    return RateGainCheck(float(roll_p), float(pitch_p), float(wanted_ratio), params)


async def preflight_tuning(ap: Any, mission: Any, q_a: np.ndarray, *,
                           notify: Callable[[str, int], Any] | None = None,
                           timeout_s: float = 1.0) -> RateGainCheck | None:
    """Before arming: read the rate P gains (each with ``timeout_s``) and warn if pitch does not
    fit the machine (stowed at ``q_a``, the counterweight where the static law puts it).
    Returns the check, or None when the autopilot did not answer (nothing to say then)."""
    from companion.link import LinkError
    from companion.vehicle import VehicleError

    params = RATE_P_PARAMS.get(str(getattr(ap, "flavor", "arducopter")),
                               RATE_P_PARAMS["arducopter"])
    try:
        roll_p, pitch_p = [await ap.get_param(n, timeout=timeout_s, retries=1) for n in params]
    except (TimeoutError, VehicleError, LinkError):
        log.info("rate gains %s not read: pitch tuning not checked", "/".join(params))
        return None
    af = mission.airframe
    d_c = float(static_slider_setpoint(af, q_a))
    try:
        chk = check_rate_gains(roll_p, pitch_p, pitch_roll_gain_ratio(af, q_a, d_c), params)
    except ValueError as exc:
        log.warning("pitch tuning not checked: %s", exc)
        return None
    if chk.ok:
        log.info("pitch tuning fits the machine: %s/%s = %.2f (wanted %.2f)", params[1],
                 params[0], chk.ratio, chk.wanted_ratio)
    else:
        log.warning("%s", chk.message())
        if notify is not None:
            notify(chk.short(), 4)     # MAV_SEVERITY_WARNING
    return chk
