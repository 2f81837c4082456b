"""Reading the project's TOML input files (airframes, hardware configs) with errors a person
can act on: every problem names the file, the field, the value and the reason."""

from __future__ import annotations

import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from mission.errors import FieldProblem

__all__ = ["read_preset_or_file", "validation_problems"]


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
        if not path.exists():
            raise error([FieldProblem(
                file=text, field=f"({what})", value=text,
                reason=f"no such file, and not a preset name (presets: {', '.join(presets)})")])
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise error([FieldProblem(file=str(path), field="(syntax)", value=None,
                                  reason=f"not valid TOML: {exc}")]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error([FieldProblem(file=str(path), field="(file)", value=None,
                                  reason=f"cannot read: {exc}")]) from None
    return path, data
