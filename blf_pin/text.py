"""Values and text in one-line messages, bounded in time and size whatever they hold.

`show(value)` is a repr-like rendering of at most `limit` characters that never builds a
full repr first: it walks the value with a character budget, so a huge, deeply nested,
self-referencing or alias-bomb value costs O(limit), and an integer too long for Python's
int-string limit is described instead of converted. `one_line(text)` escapes newlines and
other control characters, so that every message stays on one line.
"""

from __future__ import annotations

import datetime
import math
from collections.abc import Mapping
from typing import Any

_MAX_DEPTH = 8


def show(value: Any, limit: int = 80) -> str:
    """A repr of `value` of at most `limit` characters (ending in '...' when cut)."""
    out: list[str] = []
    _render(value, out, [limit + 1], 0)
    text = "".join(out)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def one_line(text: str, limit: int | None = None) -> str:
    """`text` with control characters escaped (and cut to `limit` characters if given)."""
    if limit is not None and len(text) > limit:
        text = text[:limit - 3] + "..."
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text)


def _render(value: Any, out: list[str], budget: list[int], depth: int) -> None:
    if budget[0] <= 0:
        return
    if isinstance(value, Mapping):
        _items(out, budget, depth, "{", "}", value.items(), mapping=True)
        return
    if isinstance(value, (list, tuple)):
        _items(out, budget, depth, "[" if isinstance(value, list) else "(", "]" if isinstance(value, list) else ")",
               value, mapping=False)
        return
    _put(out, budget, _atom(value, budget[0]))


def _items(out: list[str], budget: list[int], depth: int, open_: str, close: str, items: Any, *,
           mapping: bool) -> None:
    _put(out, budget, open_)
    if depth >= _MAX_DEPTH:
        _put(out, budget, "...")
    else:
        for i, item in enumerate(items):
            if budget[0] <= 0:
                return
            if i:
                _put(out, budget, ", ")
            if mapping:
                _render(item[0], out, budget, depth + 1)
                _put(out, budget, ": ")
                _render(item[1], out, budget, depth + 1)
            else:
                _render(item, out, budget, depth + 1)
    _put(out, budget, close)


def _put(out: list[str], budget: list[int], piece: str) -> None:
    out.append(piece)
    budget[0] -= len(piece)


def _atom(value: Any, room: int) -> str:
    if value is None or isinstance(value, bool):
        return repr(value)
    if isinstance(value, int):
        if value.bit_length() > 1000:  # beyond ~300 digits: describe, do not convert
            return f"<an integer of {_digits(abs(value))} digits>"
        return repr(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (str, bytes)):
        return repr(value[:room])  # repr escapes newlines and control characters
    if isinstance(value, (datetime.date, datetime.time)):  # YAML reads 2001-01-01 as a date
        return value.isoformat()
    try:
        import numpy as np

        if isinstance(value, np.generic) and value.size == 1:
            return repr(value.item())
        if isinstance(value, np.ndarray):
            return f"<array of shape {value.shape}>" if value.size > 16 else repr(value.tolist())[:room + 1]
    except ImportError:  # pragma: no cover - numpy is a dependency
        pass
    return f"<{type(value).__name__}>"


def _digits(value: int) -> str:
    """The number of decimal digits of a positive integer, without converting it to text."""
    bits = value.bit_length()
    d = int((bits - 1) * math.log10(2)) + 1  # exact or one short
    if bits > 10**6:
        return f"about {d}"
    return str(d + 1 if value >= 10**d else d)
