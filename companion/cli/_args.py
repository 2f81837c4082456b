"""Argument checks shared by the command modules (not a command group itself).

Values are checked at the edge, before anything is computed or moved, so a bad argument ends as
one stderr line and exit code 2 (argparse's ``ArgumentTypeError`` inside ``type=`` converters, a
:class:`mission.errors.PanelsweepError` inside commands). Imports stay light (argparse, os, math).
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable

__all__ = ["SIGNING_KEY_ENV", "add_airframe_path_flag", "add_signing_key_option", "check_output",
           "finite", "whole"]

#: the environment variable that sets ``--signing-key`` (the systemd unit reads it from
#: /etc/panelsweep/panelsweep.conf, deploy/panelsweep.conf): a key file's path; empty = off
SIGNING_KEY_ENV = "PANELSWEEP_SIGNING_KEY"


def add_signing_key_option(p: argparse.ArgumentParser, help_text: str) -> None:
    """``--signing-key FILE``, its default from :data:`SIGNING_KEY_ENV` (the config file's
    setting; the option wins). The file is checked where it is read (mode 0600, 32 bytes)."""
    p.add_argument("--signing-key", metavar="FILE", default=os.environ.get(SIGNING_KEY_ENV) or None,
                   help=f"{help_text} (default: ${SIGNING_KEY_ENV}, the service's config file; "
                        "unset or empty: no signing)")


def finite(label: str, positive: bool = False,
           nonnegative: bool = False) -> Callable[[str], float]:
    """An argparse ``type=`` converter: ``text`` -> float, refusing non-numbers, NaN and ±inf
    (and values <= 0 when ``positive``, < 0 when ``nonnegative``) with a message naming
    ``label``. Unit: whatever the option's unit is (degrees, cm, mm at the CLI edge); no
    conversion here."""
    def conv(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{label} must be a number, got {text!r}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{label} must be finite, got {text!r}")
        if positive and v <= 0:
            raise argparse.ArgumentTypeError(f"{label} must be a positive number, got {text!r}")
        if nonnegative and v < 0:
            raise argparse.ArgumentTypeError(f"{label} must not be negative, got {text!r}")
        return v
    return conv


def whole(label: str, minimum: int = 1) -> Callable[[str], int]:
    """An argparse ``type=`` converter: ``text`` -> int >= ``minimum``, naming ``label``."""
    def conv(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{label} must be a whole number, got {text!r}") from None
        if v < minimum:
            raise argparse.ArgumentTypeError(f"{label} must be at least {minimum}, got {text!r}")
        return v
    return conv


def check_output(option: str, path: str | None, suffix: str | None = None) -> None:
    """Refuse an output file the command could not write, before any work is done.

    ``path`` None (option not given) or ``"-"`` (stdout) passes. Otherwise the name must end in
    ``suffix`` (case-insensitive) when given, and its directory must exist and be writable.
    Raises :class:`mission.errors.PanelsweepError` naming ``option``, the value and the reason.
    """
    from mission.errors import PanelsweepError

    if path is None or path == "-":
        return
    if suffix is not None and not path.lower().endswith(suffix):
        raise PanelsweepError(f"{option} {path!r}: the file must end in {suffix}")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise PanelsweepError(f"{option} {path!r}: cannot write: no directory {parent!r}")
    if os.path.isdir(path):
        raise PanelsweepError(f"{option} {path!r}: cannot write: it is a directory")
    if not os.access(parent, os.W_OK):
        raise PanelsweepError(f"{option} {path!r}: cannot write: directory {parent!r} is "
                              "not writable")


def add_airframe_path_flag(p: argparse.ArgumentParser) -> None:
    """``--allow-airframe-path``: let a mission's ``airframe:`` name a file outside the mission
    file's directory and the presets (refused by default: a mission file from elsewhere must
    not make panelsweep read any file of the machine)."""
    p.add_argument("--allow-airframe-path", action="store_true",
                   help="let the mission's airframe: name a file outside the mission file's "
                        "directory and the presets")
