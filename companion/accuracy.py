"""The vehicle's horizontal position accuracy, from the fields that carry one (issue 15).

MAVLink common.xml: GPS_RAW_INT ``eph`` is the HDOP x 100, dimensionless (UINT16_MAX unknown);
the accuracy is the extension field ``h_acc`` (mm, 1-sigma). ArduPilot
(libraries/AP_GPS/AP_GPS.cpp, ``send_mavlink_gps_raw``) puts ``get_hdop()`` into eph and
``horizontal_accuracy() * 1000`` into h_acc, leaving h_acc = 0 when the receiver reports no
accuracy; PX4 (src/modules/mavlink/streams/GPS_RAW_INT.hpp) puts ``hdop * 100`` into eph and
``sensor_gps.eph * 1e3`` (its accuracy in m) into h_acc, and 0 without a receiver. So:

1. ``GPS_RAW_INT.h_acc`` when present and > 0 (with a 3D fix or better);
2. else PX4's ``ESTIMATOR_STATUS.pos_horiz_accuracy`` (m, 1-sigma, EKF2);
3. else unknown, which is not accurate enough to clean.

ArduPilot's EKF_STATUS_REPORT ``pos_horiz_variance`` is not used: NavEKF3_core::getVariances
fills it with sqrt(posTestRatio), the GPS innovation normalised by the EK3 innovation gate
(EK3_POSNE_M_NSE, EK3_POS_I_GATE): a dimensionless consistency ratio. Normalised by the
innovation variance, which holds the GPS noise the EKF assumes, it says how well the GPS agrees
with the prediction, not how many metres the position is off. The HDOP alone is never read as
an accuracy either (it scales the receiver's error, whose size it does not know).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

__all__ = ["FIX_NAMES", "PositionAccuracy", "accuracy_refusal", "position_accuracy"]

#: MAVLink GPS_FIX_TYPE names, as an operator reads them
FIX_NAMES: dict[int, str] = {0: "no GPS", 1: "no fix", 2: "2D fix", 3: "3D fix", 4: "DGPS",
                             5: "RTK float", 6: "RTK fixed", 7: "static", 8: "PPP"}


@dataclass(frozen=True)
class PositionAccuracy:
    """Horizontal 1-sigma accuracy (m, None = unknown), the field it came from and the GPS fix
    beside it (``fix_type`` GPS_FIX_TYPE, None before any GPS_RAW_INT; ``hdop`` for the log)."""

    value_m: float | None
    source: str
    fix_type: int | None = None
    hdop: float | None = None

    @property
    def fix(self) -> str:
        """The fix type by name ("RTK fixed", "3D fix", ..., "no GPS report")."""
        if self.fix_type is None:
            return "no GPS report"
        return FIX_NAMES.get(self.fix_type, f"fix type {self.fix_type}")

    def describe(self) -> str:
        """One phrase: '0.02 m (GPS_RAW_INT.h_acc, RTK fixed, HDOP 1.21)' or 'unknown (...)'."""
        what = "unknown" if self.value_m is None else f"{self.value_m:.2f} m"
        fix = "" if self.fix_type is None else f", {self.fix}"
        hdop = "" if self.hdop is None else f", HDOP {self.hdop:.2f}"
        return f"{what} ({self.source}{fix}{hdop})"


def position_accuracy(gps: Any, estimator: Any = None) -> PositionAccuracy:
    """The accuracy from the latest :class:`companion.vehicle.GpsInfo` (``gps``) and PX4
    :class:`companion.vehicle.EstimatorStatus` (``estimator``), either None when not received.
    Rules in the module docstring."""
    fix = None if gps is None else int(gps.fix_type)
    hdop = None if gps is None else gps.hdop
    if fix is not None and fix < 3:
        return PositionAccuracy(None, "no 3D fix", fix, hdop)
    h = None if gps is None else gps.h_acc_m
    if h is not None and math.isfinite(h) and h > 0:
        return PositionAccuracy(float(h), "GPS_RAW_INT.h_acc", fix, hdop)
    e = None if estimator is None else estimator.pos_horiz_accuracy_m
    if e is not None and math.isfinite(e) and e > 0:
        return PositionAccuracy(float(e), "ESTIMATOR_STATUS.pos_horiz_accuracy", fix, hdop)
    return PositionAccuracy(None, "no h_acc nor EKF accuracy", fix, hdop)


def accuracy_refusal(acc: PositionAccuracy | float | None, bound_m: float
                     ) -> tuple[str, str] | None:
    """Why the vehicle may not clean with accuracy ``acc`` under ``bound_m`` (m), or None when
    it may: (a short line that fits a STATUSTEXT, the full reason). An unknown accuracy (None)
    is refused: nobody can say the brush will be on the panel."""
    if not isinstance(acc, PositionAccuracy):
        acc = PositionAccuracy(None if acc is None else float(acc), "reported")
    fix = "" if acc.fix_type is None else f" {acc.fix}"
    if acc.value_m is None:
        return (f"pos accuracy unknown{fix}",
                f"position accuracy {acc.describe()}: refused to clean")
    if acc.value_m > bound_m:
        return (f"pos accuracy {acc.value_m:.2f}m{fix} > {bound_m:.2f}m",
                f"position accuracy {acc.describe()} > {bound_m:.2f} m: refused to clean")
    return None
