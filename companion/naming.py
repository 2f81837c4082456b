"""Names from files made safe for the file system and the terminal.

A mission's ``name`` (and a panel's ``id``, an airframe's ``name``) is a label a person wrote in
a file: any text is valid (issue 13), including ``../../x``, an absolute path, 10,000
characters, a NUL byte or rich markup such as ``[/x]``. Nothing may use it as a path or print
it as markup. :func:`file_stem` derives the part of a file or directory name that stands for a
label; :func:`shown` escapes a label for rich output.
"""

from __future__ import annotations

import hashlib
import re
import unicodedata

__all__ = ["STEM_CHARS", "file_stem", "shown"]

STEM_CHARS = 40
"""Most characters of a label kept in a file name (before the hash): the flight directory adds a
time stamp, the journal a suffix, and the whole stays far below the 255-byte NAME_MAX."""

_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")
_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]")


def file_stem(label: str) -> str:
    """A file-name stem for ``label``: its letters, digits, ``.``, ``_`` and ``-`` (accents
    folded to ASCII, every other run of characters one ``-``, no leading dot or dash, at most
    :data:`STEM_CHARS` of them), then ``-`` and the first 8 hex digits of the label's SHA-256.

    The hash keeps two labels apart that slug alike (``a/b`` and ``a b``) and makes the stem
    stable, so the same mission finds the same journal again. The result never contains a path
    separator, never is ``.`` or ``..``, and matches ``[A-Za-z0-9][A-Za-z0-9._-]*-[0-9a-f]{8}``
    (``x`` when nothing of the label is left).
    """
    text = str(label)
    digest = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:8]
    ascii_text = unicodedata.normalize("NFKD", text).encode("ascii", "ignore").decode("ascii")
    slug = _UNSAFE.sub("-", ascii_text).strip(".-_")[:STEM_CHARS].rstrip(".-_")
    return f"{slug or 'x'}-{digest}"


def shown(label: object, limit: int = 120) -> str:
    """``label`` as text rich prints literally: markup escaped, control characters (NUL,
    escape sequences that would drive the terminal) shown as ``\\xNN``, and cut to ``limit``
    characters with an ellipsis."""
    from rich.markup import escape

    text = _CONTROL.sub(lambda m: f"\\x{ord(m.group()):02x}", str(label))
    if len(text) > limit:
        text = text[: limit - 1] + "…"
    return escape(text)
