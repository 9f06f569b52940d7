"""Length units stated by recordings, and their factor to metres."""

from __future__ import annotations

_TO_METRES: dict[str, float] = {
    "m": 1.0,
    "meter": 1.0,
    "meters": 1.0,
    "metre": 1.0,
    "metres": 1.0,
    "cm": 0.01,
    "centimeter": 0.01,
    "centimeters": 0.01,
    "centimetre": 0.01,
    "centimetres": 0.01,
    "mm": 0.001,
    "millimeter": 0.001,
    "millimeters": 0.001,
    "millimetre": 0.001,
    "millimetres": 0.001,
}


def normalize_unit(text: str) -> str:
    """Return the short spelling (``"mm"``, ``"cm"``, ``"m"``) of a length unit, else ``text``.

    Parameters
    ----------
    text : str
        A unit as written in a file (``"Millimeters"``, ``" mm"``...).
    """
    key = text.strip().lower()
    factor = _TO_METRES.get(key)
    if factor is None:
        return text.strip()
    return {1.0: "m", 0.01: "cm", 0.001: "mm"}[factor]


def metres_per_unit(text: str) -> float | None:
    """Return metres per ``text`` unit, or None when ``text`` is not a length unit.

    Parameters
    ----------
    text : str
        A unit as written in a file; case and surrounding spaces are ignored.
    """
    return _TO_METRES.get(text.strip().lower())
