"""Control from the ground station: MAVLink commands and parameters addressed to the companion.

The companion is MAVLink component 191 (MAV_COMP_ID_ONBOARD_COMPUTER) of the vehicle's system.
A ground station (QGroundControl's MAVLink Actions, MAVProxy's ``command_long``, a script) sends
it COMMAND_LONG / COMMAND_INT with ``target_component = 191``; the mapping uses standard commands
where one means the same thing (``docs/gcs-commands.md``):

=======================================  ===========  =========================================
command                                  request      what the companion does
=======================================  ===========  =========================================
MAV_CMD_MISSION_START (300)              start        start / resume a paused cleaning
MAV_CMD_DO_PAUSE_CONTINUE (193), p1 = 1  resume       the same
MAV_CMD_DO_PAUSE_CONTINUE (193), p1 = 0  pause        brush off, arm stowed, vehicle holds; only
                                                      the operator's resume goes on
MAV_CMD_USER_1 (31010)                   skip         the panel under way is left (status
                                                      skipped), the next one is flown
MAV_CMD_NAV_RETURN_TO_LAUNCH (20)        abort        brush off, arm stowed, RTL; the rest of
                                                      the mission is not flown
=======================================  ===========  =========================================

No standard command means "give up this work item and go on with the next": the mission
protocol's MAV_CMD_DO_SET_MISSION_CURRENT names an autopilot mission item by sequence number,
which a fixed QGC button cannot compute, so skip is MAV_CMD_USER_1.

Each command is answered with one COMMAND_ACK: ACCEPTED (done, or under way at the executor's
next step), TEMPORARILY_REJECTED (valid, not now: the reason goes out as a STATUSTEXT, e.g. the
pilot still has the vehicle), DENIED (the state forbids it for good, e.g. the mission is over;
or the sender is not an allowed ground station, or the parameters are invalid). Only ground
stations whose system id is in ``allowed_systems`` are obeyed; with MAVLink signing on, the
link has already dropped every unsigned command, and an unsigned one that got this far is
denied as well (the link's signing state, :meth:`GroundControl._signed_ok`).

Accepted requests reach the mission executor as typed :class:`OperatorCommand` messages on an
``asyncio.Queue``; the executor's state reaches this module as a :class:`MissionState` snapshot
(``state()``), so the decision (:func:`decide`) is a pure function of (request, state).

Parameters (:mod:`companion.params`): PARAM_REQUEST_LIST / PARAM_REQUEST_READ are answered
with PARAM_VALUE; PARAM_SET from an allowed ground station is range-checked, stored, persisted
and answered with PARAM_VALUE (broadcast, as the protocol asks); a refused set (unknown id,
out of range, while brushing, sender not allowed) is answered with PARAM_ERROR to the sender,
the unchanged PARAM_VALUE (so a GCS that does not know PARAM_ERROR shows the old value) and a
STATUSTEXT with the reason.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from companion.contracts import ARM_OUT_PHASES, NEAR_PANEL_PHASES, Phase
from companion.params import ParamError, ParamStore

__all__ = [
    "BRUSHING_PHASES",
    "COMMAND_MAP",
    "GroundControl",
    "MissionState",
    "OperatorChannel",
    "OperatorCommand",
    "Request",
    "decide",
    "request_for",
]

log = logging.getLogger(__name__)

# MAV_CMD / MAV_RESULT / MAV_PARAM_ERROR values from common.xml (written out so this module
# imports without pymavlink's 1 MB dialect; tests check them against it)
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_DO_PAUSE_CONTINUE = 193
MAV_CMD_MISSION_START = 300
MAV_CMD_USER_1 = 31010
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_PARAM_ERROR_DOES_NOT_EXIST = 1
MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE = 2
MAV_PARAM_ERROR_PERMISSION_DENIED = 3
MAV_SEVERITY_WARNING = 4
MAV_SEVERITY_NOTICE = 5


class Request(StrEnum):
    START = "start"
    RESUME = "resume"
    PAUSE = "pause"
    SKIP = "skip"
    ABORT = "abort"


#: MAV_CMD -> the request it carries (DO_PAUSE_CONTINUE's param1 picks pause or resume)
COMMAND_MAP: dict[int, str] = {
    MAV_CMD_MISSION_START: "start",
    MAV_CMD_DO_PAUSE_CONTINUE: "pause (param1 = 0) / resume (param1 = 1)",
    MAV_CMD_USER_1: "skip",
    MAV_CMD_NAV_RETURN_TO_LAUNCH: "abort",
}

#: executor phases with the brush at or on a panel: parameters cannot change there
BRUSHING_PHASES = ARM_OUT_PHASES
#: the mission under way (a start is refused, a pause accepted)
_WORKING = NEAR_PANEL_PHASES | {Phase.TRANSIT, Phase.BACK_OFF, Phase.RETRACT}
_OVER = frozenset({Phase.RETURN, Phase.DONE})


@dataclass(frozen=True)
class OperatorCommand:
    """An accepted operator request: what, when (loop time s) and from whom (sysid, compid;
    (0, 0) for the service's own signal handler). ``how`` (abort only): rtl, land or none (hand
    the vehicle over as it is); ``reason`` goes into the summary."""

    request: Request
    t: float
    sender: tuple[int, int]
    how: str = "rtl"
    reason: str = "operator abort"


class OperatorChannel:
    """The typed join between :class:`GroundControl` (or a signal handler) and the mission
    executor: the queue of accepted :class:`OperatorCommand` s, and the mission's state as the
    service publishes it (:meth:`attach`); ``state()`` is None until a mission runs."""

    def __init__(self, params: ParamStore | None = None) -> None:
        self.queue: asyncio.Queue[OperatorCommand] = asyncio.Queue()
        self.params = params     # the companion's parameters, applied by the service
        self._state: Callable[[], MissionState] | None = None

    def attach(self, state: Callable[[], MissionState] | None) -> None:
        self._state = state

    def state(self) -> MissionState | None:
        return None if self._state is None else self._state()


@dataclass(frozen=True)
class MissionState:
    """What the decision needs to know of the mission: the executor's phase (``Phase`` value),
    whether the companion has the vehicle (GUIDED/OFFBOARD and link up), whether the operator
    paused it (a pause only the operator's resume ends)."""

    phase: str
    in_control: bool = True
    operator_paused: bool = False


def request_for(command: int, param1: float) -> Request | None:
    """The request a MAV_CMD carries, None when the parameters make it invalid (DO_PAUSE_CONTINUE
    with param1 neither 0 nor 1, as the spec says)."""
    if command == MAV_CMD_MISSION_START:
        return Request.START
    if command == MAV_CMD_DO_PAUSE_CONTINUE:
        if param1 == 0:
            return Request.PAUSE
        if param1 == 1:
            return Request.RESUME
        return None
    if command == MAV_CMD_USER_1:
        return Request.SKIP
    if command == MAV_CMD_NAV_RETURN_TO_LAUNCH:
        return Request.ABORT
    return None


def decide(request: Request, state: MissionState) -> tuple[int, str]:
    """(MAV_RESULT, reason) for ``request`` in ``state``; the reason is empty when accepted.

    A repeated request (a GCS retrying after a lost ACK) is accepted again: resuming a mission
    that runs, pausing a paused one, aborting one that returns are no-ops, never errors.
    """
    ph = state.phase
    if ph in _OVER and not (request is Request.ABORT and ph == "return"):
        return MAV_RESULT_DENIED, f"mission over ({ph})"
    if request in (Request.START, Request.RESUME):
        if ph == "paused" and not state.in_control:
            return (MAV_RESULT_TEMPORARILY_REJECTED,
                    "pilot has control: switch to GUIDED/OFFBOARD, then resume")
        return MAV_RESULT_ACCEPTED, ""
    if request is Request.PAUSE:
        if ph in ("wait_vehicle", "takeoff"):
            return MAV_RESULT_TEMPORARILY_REJECTED, f"nothing to pause yet ({ph})"
        return MAV_RESULT_ACCEPTED, ""
    if request is Request.SKIP:
        if ph in ("wait_vehicle", "takeoff"):
            return MAV_RESULT_TEMPORARILY_REJECTED, f"no panel under way yet ({ph})"
        if ph == "retract":
            # between segments or panels: which panel a skip would hit is not clear yet
            return MAV_RESULT_TEMPORARILY_REJECTED, "retracting: retry at the next transit"
        if ph in _WORKING or ph == "paused":
            return MAV_RESULT_ACCEPTED, ""
        return MAV_RESULT_TEMPORARILY_REJECTED, f"no panel under way ({ph})"
    if request is Request.ABORT:
        return MAV_RESULT_ACCEPTED, ""
    return MAV_RESULT_DENIED, f"unknown request {request!r}"


class GroundControl:
    """The ground-station service on one :class:`companion.link.MavLink` (module docstring).

    ``state()`` -> :class:`MissionState` (None: no mission yet, commands are refused
    temporarily); accepted requests go to ``out``. ``allowed_systems``: the GCS system ids
    obeyed (QGroundControl and MAVProxy are 255 by default). ``params``: the companion's
    parameters (None: the parameter protocol is not served). ``notify(text, severity)`` sends
    STATUSTEXT (default: straight on the link).
    """

    def __init__(self, link: Any, state: Callable[[], MissionState | None],
                 out: asyncio.Queue[OperatorCommand], *,
                 allowed_systems: Iterable[int] = (255,),
                 params: ParamStore | None = None,
                 notify: Callable[[str, int], Any] | None = None,
                 brushing: Callable[[], bool] | None = None):
        self.link = link
        self.state = state
        self.out = out
        self.allowed = frozenset(int(s) for s in allowed_systems)
        self.params = params
        self._notify = notify or self._statustext
        self._brushing = brushing or (lambda: (st := state()) is not None
                                      and st.phase in BRUSHING_PHASES)
        self._task: asyncio.Task[Any] | None = None
        self._sub: Any = None
        self.refused: dict[str, int] = {}      # counts by reason, for the tests and the log
        self.accepted: list[OperatorCommand] = []

    # ---- life cycle --------------------------------------------------------------------
    def start(self) -> None:
        """Register the command handlers and start the parameter protocol task."""
        for cmd in COMMAND_MAP:
            self.link.register_command_handler(cmd, self._on_command)
        if self.params is not None:
            self._sub = self.link.subscribe(
                ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"), maxsize=256)
            self._task = asyncio.create_task(self._param_loop(), name="gcs-params")

    async def close(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._task
        if self._sub is not None:
            self._sub.close()

    async def __aenter__(self) -> GroundControl:
        self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    # ---- helpers -----------------------------------------------------------------------
    def _statustext(self, text: str, severity: int) -> None:
        from companion.link import LinkError

        with contextlib.suppress(LinkError):
            self.link.send(self.link.mav.statustext_encode(severity, text[:50].encode()))

    def _refuse(self, why: str, text: str, severity: int = MAV_SEVERITY_WARNING) -> None:
        self.refused[why] = self.refused.get(why, 0) + 1
        log.warning("GCS: %s", text)
        self._notify(text, severity)

    def _signed_ok(self, msg: Any) -> bool:
        """With signing on (the link signs what it sends), only signed frames are obeyed."""
        signing = getattr(self.link.mav, "signing", None)
        on = signing is not None and bool(getattr(signing, "sign_outgoing", False))
        return not on or bool(msg.get_signed())

    def _sender_ok(self, msg: Any, what: str) -> bool:
        src = msg.get_srcSystem()
        if src not in self.allowed:
            self._refuse("sender", f"PS {what} from sysid {src} refused: not an allowed GCS")
            return False
        if not self._signed_ok(msg):
            self._refuse("unsigned", f"PS unsigned {what} from sysid {src} refused")
            return False
        return True

    def _addressed_to_us(self, msg: Any) -> bool:
        return (msg.target_system in (0, self.link.system_id)
                and msg.target_component in (0, self.link.component_id))

    # ---- commands ----------------------------------------------------------------------
    def _on_command(self, msg: Any) -> int:
        """The link's command handler: the MAV_RESULT it ACKs with."""
        name = COMMAND_MAP.get(msg.command, str(msg.command))
        if not self._sender_ok(msg, f"cmd {msg.command}"):
            return MAV_RESULT_DENIED
        p1 = float(msg.param1)
        req = request_for(msg.command, p1 if math.isfinite(p1) else -1.0)
        if req is None:
            self._refuse("params", f"PS cmd {msg.command} param1={msg.param1:g} invalid ({name})")
            return MAV_RESULT_DENIED
        st = self.state()
        if st is None:
            self._refuse("state", f"PS {req.value}: mission not started yet")
            return MAV_RESULT_TEMPORARILY_REJECTED
        result, reason = decide(req, st)
        if result != MAV_RESULT_ACCEPTED:
            self._refuse("state", f"PS {req.value} refused: {reason}")
            return result
        cmd = OperatorCommand(req, asyncio.get_running_loop().time(),
                              (msg.get_srcSystem(), msg.get_srcComponent()))
        self.accepted.append(cmd)
        self.out.put_nowait(cmd)
        self._notify(f"PS operator {req.value} accepted", MAV_SEVERITY_NOTICE)
        return MAV_RESULT_ACCEPTED

    # ---- parameters --------------------------------------------------------------------
    def _param_value(self, pid: str) -> Any:
        assert self.params is not None
        d = self.params.get_def(pid)
        return self.link.mav.param_value_encode(
            d.id.encode(), float(self.params.values[d.id]), d.type, len(self.params),
            self.params.index(d.id))

    def _send(self, msg: Any) -> None:
        from companion.link import LinkError

        with contextlib.suppress(LinkError):
            self.link.send(msg)

    def _param_error(self, msg: Any, pid: str, error: int) -> None:
        self._send(self.link.mav.param_error_encode(
            msg.get_srcSystem(), msg.get_srcComponent(), pid.encode()[:16], -1, error))

    async def _param_loop(self) -> None:
        assert self._sub is not None and self.params is not None
        while True:
            msg = await self._sub.get()
            if not self._addressed_to_us(msg):
                continue
            try:
                mtype = msg.get_type()
                if mtype == "PARAM_REQUEST_LIST":
                    for d in self.params.defs:
                        self._send(self._param_value(d.id))
                        await asyncio.sleep(0)   # let the reader run between frames
                elif mtype == "PARAM_REQUEST_READ":
                    self._on_read(msg)
                else:
                    self._on_set(msg)
            except Exception:  # one bad request never ends the service
                log.exception("GCS parameter request %s", msg)

    @staticmethod
    def _param_id(msg: Any) -> str:
        raw = msg.param_id
        if isinstance(raw, bytes):
            raw = raw.decode("ascii", "replace")
        return str(raw).split("\x00", 1)[0]

    def _on_read(self, msg: Any) -> None:
        assert self.params is not None
        idx = int(msg.param_index)
        if idx >= 0:
            if idx >= len(self.params):
                self._param_error(msg, "", MAV_PARAM_ERROR_DOES_NOT_EXIST)
                return
            self._send(self._param_value(self.params.defs[idx].id))
            return
        pid = self._param_id(msg)
        try:
            self.params.get_def(pid)
        except ParamError:
            self._param_error(msg, pid, MAV_PARAM_ERROR_DOES_NOT_EXIST)
            return
        self._send(self._param_value(pid))

    def _on_set(self, msg: Any) -> None:
        assert self.params is not None
        pid = self._param_id(msg)
        try:
            self.params.get_def(pid)
        except ParamError:
            self._param_error(msg, pid, MAV_PARAM_ERROR_DOES_NOT_EXIST)
            self._refuse("param", f"PS param {pid}: no such parameter")
            return
        if not self._sender_ok(msg, f"set {pid}"):
            self._param_error(msg, pid, MAV_PARAM_ERROR_PERMISSION_DENIED)
            self._send(self._param_value(pid))
            return
        if self._brushing():
            self._param_error(msg, pid, MAV_PARAM_ERROR_PERMISSION_DENIED)
            self._send(self._param_value(pid))
            self._refuse("brushing", f"PS {pid} not set: brushing, retry between panels")
            return
        try:
            self.params.set(pid, float(msg.param_value))
        except ParamError as exc:
            self._param_error(msg, pid, MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE)
            self._send(self._param_value(pid))
            self._refuse("range", f"PS {exc}")
            return
        self._send(self._param_value(pid))
