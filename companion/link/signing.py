"""MAVLink 2 signing: the key file, which unsigned frames a signed link still takes, and
switching pymavlink's signing state on.

With signing on, unsigned frames are refused (by default all but RADIO_STATUS, as the MAVLink
signing guide recommends: radios cannot sign) and counted by the link.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.link.errors import SigningKeyError

__all__ = [
    "COMMANDING_MESSAGES",
    "DEFAULT_UNSIGNED_ALLOWED",
    "UnsignedFilter",
    "enable_signing",
    "load_private_signing_key",
    "load_signing_key",
    "signing_key_bytes",
]

#: Messages accepted unsigned when signing is on (MAVLink signing guide: radios cannot sign).
DEFAULT_UNSIGNED_ALLOWED = frozenset({"RADIO_STATUS"})
#: Messages that command a component; refused unsigned even with ``unsigned_policy="commands"``.
COMMANDING_MESSAGES = frozenset({
    "COMMAND_LONG", "COMMAND_INT", "COMMAND_CANCEL", "SET_MODE", "PARAM_SET", "PARAM_EXT_SET",
    "SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT", "SET_ATTITUDE_TARGET",
    "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_COUNT", "MISSION_CLEAR_ALL",
    "MISSION_SET_CURRENT", "SETUP_SIGNING", "FILE_TRANSFER_PROTOCOL", "SET_GPS_GLOBAL_ORIGIN",
    "SET_HOME_POSITION", "MANUAL_CONTROL", "RC_CHANNELS_OVERRIDE",
})
SIGNING_EPOCH = 1420070400  # 2015-01-01T00:00:00Z, the MAVLink signing timestamp epoch


def load_signing_key(path: str | os.PathLike[str]) -> bytes:
    """Read a MAVLink 2 signing secret (32 bytes) from ``path``.

    The file holds either the 32 raw bytes or 64 hexadecimal characters (whitespace ignored).
    Raises :class:`SigningKeyError` with the file and the reason otherwise.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"{p}: cannot read signing key: {exc.strerror or exc}") from None
    if len(data) == 32:
        return data
    try:
        text = data.decode("ascii").strip()
        key = bytes.fromhex(text)
    except (UnicodeDecodeError, ValueError):
        key = b""
    if len(key) != 32:
        raise SigningKeyError(
            f"{p}: signing key must be 32 raw bytes or 64 hex characters, got {len(data)} bytes")
    return key


def load_private_signing_key(path: str | os.PathLike[str]) -> bytes:
    """:func:`load_signing_key` for a key given on the command line or in the unit: the file
    must be a regular file no one but its owner may read or write (mode 0600 or 0400): a
    group- or world-readable key is refused (anyone on the Pi could then fly the drone).
    Messages name the file and its mode, never its content."""
    import stat

    p = Path(path)
    try:
        st = p.stat()
    except OSError as exc:
        raise SigningKeyError(f"--signing-key {str(p)!r}: cannot read: "
                              f"{exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        raise SigningKeyError(f"--signing-key {str(p)!r}: not a regular file")
    if st.st_mode & 0o077:
        raise SigningKeyError(f"--signing-key {str(p)!r}: mode {stat.S_IMODE(st.st_mode):04o} "
                              "lets group or others read it: chmod 600 it")
    return load_signing_key(p)


def signing_key_bytes(key: bytes | str | os.PathLike[str] | None) -> bytes | None:
    """The 32-byte secret of ``key``: the bytes themselves or a key file's
    (:func:`load_signing_key`); None = signing off. Raises :class:`SigningKeyError`."""
    if isinstance(key, bytes | bytearray):
        if len(key) != 32:
            raise SigningKeyError(f"signing key must be 32 bytes, got {len(key)}")
        return bytes(key)
    if key is not None:
        return load_signing_key(key)
    return None


class UnsignedFilter:
    """pymavlink's ``allow_unsigned_callback``: which unsigned frames a signed link accepts.

    ``policy`` "reject": only the message names of ``allowed``; "commands": everything except
    the :data:`COMMANDING_MESSAGES` (and ids outside the dialect).
    """

    def __init__(self, policy: str, allowed: Iterable[str]) -> None:
        self.policy = policy
        self.allowed = frozenset(allowed)

    def __call__(self, mav: Any, msg_id: int) -> bool:
        cls = mavlink2.mavlink_map.get(msg_id)
        name = cls.msgname if cls is not None else None
        if name in self.allowed:
            return True
        if self.policy == "commands":
            return name is not None and name not in COMMANDING_MESSAGES
        return False


def enable_signing(mav: Any, key: bytes, link_id: int, epoch_s: float,
                   allow_unsigned: UnsignedFilter) -> None:
    """Sign every outgoing frame of pymavlink's ``mav`` with ``key`` as ``link_id``, the
    timestamp from wall time ``epoch_s`` (s since 1970; MAVLink counts 10 µs since 2015)."""
    s = mav.signing
    s.secret_key = key
    s.link_id = link_id
    s.sign_outgoing = True
    s.timestamp = int((epoch_s - SIGNING_EPOCH) * 1e5)
    s.allow_unsigned_callback = allow_unsigned
