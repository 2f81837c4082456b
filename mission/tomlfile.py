"""Reading the project's TOML input files (airframes, hardware configs) with errors a person
can act on: every problem names the file, the field, the value and the reason."""

from __future__ import annotations

import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from mission.errors import FieldProblem

__all__ = ["MAX_TOML_BYTES", "read_preset_or_file", "read_text_bounded", "validation_problems"]

MAX_TOML_BYTES = 256 * 1024
"""Largest airframe or hardware file read, bytes (the presets are ~7 KB)."""


def read_text_bounded(file: str, error: Callable[[list[FieldProblem]], Exception],
                      max_bytes: int) -> str:
    """The text of ``file`` (UTF-8); ``error([problem])`` when it is no regular file, larger
    than ``max_bytes`` (read no further: /dev/zero never ends), not UTF-8 or holds a NUL."""
    p = Path(file)
    try:
        if p.exists() and not p.is_file():
            raise error([FieldProblem(file=file, field="(file)", value=file,
                                      reason="not a regular file")])
        with open(p, "rb") as fh:
            raw = fh.read(max_bytes + 1)
        text = raw.decode("utf-8") if len(raw) <= max_bytes else None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise error([FieldProblem(file=file, field="(file)", value=file,
                                  reason=f"cannot read: {exc}")]) from None
    if text is None:
        raise error([FieldProblem(file=file, field="(file)", value=None,
                                  reason=f"larger than {max_bytes // 1024} KiB: refused")])
    if "\0" in text:
        raise error([FieldProblem(file=file, field="(file)", value=None,
                                  reason="contains a NUL byte: not a text file")])
    return text


def validation_problems(file: str, err: ValidationError) -> list[FieldProblem]:
    """One :class:`FieldProblem` per pydantic error, with the dotted field path (validator
    wrappers such as ``function-after[...]`` left out) and plain-words reasons."""
    out = []
    for e in err.errors():
        loc = [str(p) for p in e["loc"] if not str(p).startswith(("function-", "literal["))]
        field = ".".join(loc) or "(file)"
        value: Any = e.get("input")
        if isinstance(value, dict):
            value = "{…}"
        reason = e["msg"]
        if e["type"] == "extra_forbidden":
            reason = "unknown key"
        elif e["type"] == "missing":
            reason, value = "missing field", None
        out.append(FieldProblem(file=file, field=field, value=value, reason=reason))
    return out


def read_preset_or_file(name_or_path: str | Path, presets: Sequence[str],
                        preset_path: Callable[[str], Path],
                        error: Callable[[list[FieldProblem]], Exception],
                        what: str) -> tuple[Path, dict[str, Any]]:
    """Resolve a preset name or a path and parse its TOML.

    Returns the path and the parsed table; raises ``error([problem])`` (e.g. AirframeError) for
    a missing file that is no preset name (``what`` names the kind in the field), bad TOML, or
    an unreadable file.
    """
    text = str(name_or_path)
    if text in presets:
        path = preset_path(text)
    else:
        path = Path(text)
        if "\0" in text or not path.exists():
            raise error([FieldProblem(
                file=text, field=f"({what})", value=text,
                reason=f"no such file, and not a preset name (presets: {', '.join(presets)})")])
    text = read_text_bounded(str(path), error, MAX_TOML_BYTES)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error([FieldProblem(file=str(path), field="(syntax)", value=None,
                                  reason=f"not valid TOML: {exc}")]) from None
    except (ValueError, RecursionError) as exc:
        # tomllib's int() refuses > 4300 digits (ValueError); deep arrays recurse
        raise error([FieldProblem(file=str(path), field="(syntax)", value=None,
                                  reason=f"not readable TOML: {str(exc)[:120]}")]) from None
    return path, data
