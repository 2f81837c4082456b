"""``panelsweep fly MISSION.yaml``: fly a mission and clean its panels.

With ``--sim`` the simulated autopilot and machine (sim_bridge) run in the same process on the
lockstep virtual-time loop, so the whole mission flies faster than real time; without it the
service connects to a real autopilot (``--connect``) and drives the real hardware.

The command line is the composition root: it wires the service (companion.service) with
either backend. One module per concern:

- ``options``: the command's options and ``register``;
- ``config``: :class:`FlyConfig`, what it turns into (service, link, files), the exit codes;
- ``run``: :func:`fly_mission`, planning once and choosing the backend;
- ``sim`` / ``real``: the simulator's wiring (world, faults, sorties) / a real autopilot's
  (the Pi, or the coupled plant as ArduPilot SITL's physics);
- ``wiring``: what both backends wire around the service (link, operator channel, ground
  stations, altitude check, signals);
- ``battery``: the swap between sorties and the autopilot's reboot;
- ``progress`` / ``printing``: the live progress display and the summary table.

Every module imports its heavy libraries inside the functions that need them, so
``panelsweep --help`` stays light (tests/cli/test_cli_startup.py).
"""

from __future__ import annotations

# the private helpers tests reach for (the flight dir and journal paths, the link's connect,
# the battery swap, the service's config) stay importable from here: re-exported by alias
from companion.cli.fly.battery import _swap_battery as _swap_battery
from companion.cli.fly.battery import reboot_autopilot
from companion.cli.fly.config import (
    EXIT_ALL_CLEANED,
    EXIT_BAD_INPUT,
    EXIT_INTERNAL_ERROR,
    EXIT_NONE_CLEANED,
    EXIT_SOME_NOT_CLEANED,
    FlyConfig,
    exit_code,
    parse_faults,
    refuse_nothing_to_clean,
)
from companion.cli.fly.config import _link_options as _link_options
from companion.cli.fly.config import _open_flight as _open_flight
from companion.cli.fly.config import _service_config as _service_config
from companion.cli.fly.options import register
from companion.cli.fly.printing import print_summary
from companion.cli.fly.progress import progress_line
from companion.cli.fly.run import fly_mission
from companion.cli.fly.wiring import _connect as _connect

__all__ = [
    "EXIT_ALL_CLEANED",
    "EXIT_BAD_INPUT",
    "EXIT_INTERNAL_ERROR",
    "EXIT_NONE_CLEANED",
    "EXIT_SOME_NOT_CLEANED",
    "FlyConfig",
    "exit_code",
    "fly_mission",
    "parse_faults",
    "print_summary",
    "progress_line",
    "reboot_autopilot",
    "refuse_nothing_to_clean",
    "register",
]
