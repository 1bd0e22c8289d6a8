"""Text as users send it: control characters out, binary files refused.

A prompt with control bytes in it ("p\\x01unches\\x07 someone") must read as the words it spells, both for
the safety engine and for the generator; a binary file handed over as a prompt list must be refused, not
classified line by line as garbage.
"""

from __future__ import annotations

import unicodedata
from pathlib import Path

from trustmotion.errors import TrustmotionError

# zero-width and other format characters are dropped; tabs, newlines and the like become spaces
_SPACE_CONTROLS = frozenset("\t\n\r\v\f\x1c\x1d\x1e\x1f\x85\u2028\u2029")


def strip_control(text: str) -> str:
    """``text`` without control or format characters (line and tab controls become spaces)."""
    out = []
    for c in text:
        if c in _SPACE_CONTROLS:
            out.append(" ")
        elif unicodedata.category(c) not in ("Cc", "Cf"):
            out.append(c)
    return "".join(out)


def clean_line(text: str) -> str:
    """``strip_control(text)`` with runs of white space made one space and the ends trimmed."""
    return " ".join(strip_control(text).split())


def decode_text(data: bytes, what: str) -> str:
    """``data`` as UTF-8 text, or a one-line error naming ``what`` when it is binary (NUL bytes, not UTF-8,
    or mostly control bytes)."""
    if b"\x00" in data:
        raise TrustmotionError(f"{what}: not a text file (it contains NUL bytes)")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise TrustmotionError(f"{what}: not UTF-8 text (invalid byte at offset {exc.start})") from None
    controls = sum(1 for c in text if unicodedata.category(c) == "Cc" and c not in "\t\n\r")
    if controls > max(2, len(text) // 20):
        raise TrustmotionError(f"{what}: not a text file ({controls} control characters)")
    return text


def read_lines(path: str | Path, what: str | None = None) -> list[str]:
    """The non-empty lines of a UTF-8 text file, control characters stripped; one-line errors otherwise."""
    path = Path(path)
    what = what or str(path)
    if not path.is_file():
        raise TrustmotionError(f"{what}: no such file")
    text = decode_text(path.read_bytes(), what)
    return [ln for ln in (clean_line(raw) for raw in text.splitlines()) if ln]
