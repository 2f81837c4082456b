"""The simulated autopilot: ArduCopter 4.x or PX4 over MAVLink 2 to unmodified clients.

:class:`SimAutopilot` (in :mod:`.core`) is the shared core; the firmware flavours are strategy
objects in :mod:`.arducopter` and :mod:`.px4`. See :mod:`sim_bridge.autopilot.core`.
"""

from sim_bridge.autopilot.arducopter import ARDUCOPTER_MODES
from sim_bridge.autopilot.core import FLAVOURS, SimAutopilot
from sim_bridge.autopilot.flavour import Flavour
from sim_bridge.autopilot.protocol import Channel, LinkStats
from sim_bridge.autopilot.px4 import PX4_MODES, px4_custom_mode
from sim_bridge.autopilot.telemetry import euler_to_quaternion

__all__ = [
    "ARDUCOPTER_MODES",
    "FLAVOURS",
    "PX4_MODES",
    "Channel",
    "Flavour",
    "LinkStats",
    "SimAutopilot",
    "euler_to_quaternion",
    "px4_custom_mode",
]
