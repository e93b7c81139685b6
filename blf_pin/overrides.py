"""Dotted-key overrides of a raw scenario mapping: {"controller.K2": 40} -> a changed copy.

The same keys are used by `load_scenario(path, overrides=...)`, `Scenario.replace(...)` and
sweep files. A key is a path of mapping keys joined by '.': "duration", "controller.K2",
"initial.q", "disturbance.torque.offset", "controller.k1.joint2" (one entry of a per-joint
map). Overrides are applied in order to a copy of the input (never to the input itself):

- a missing (or empty, `null`) intermediate mapping is created;
- the value is set as given, replacing what was there (mappings are not merged);
  the value DELETE removes the key instead, if it is there (the loader then uses its default);
- a key that is empty or has an empty part ("", "a..b", ".a"), or that passes through a
  value that is not a mapping ("controller.K2.x" when K2 is a number), raises ScenarioError
  naming the key.

Values are not validated here: the scenario loader validates the result as it would a file.
Joint names containing '.' cannot be addressed part by part; set the whole map instead.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .exceptions import ScenarioError


class _Delete:
    def __repr__(self) -> str:
        return "DELETE"


DELETE: Any = _Delete()  # an override value that removes the key: {"initial.q": DELETE}

# deeper than any scenario needs; bounds the copy of a hostile (or cyclic) Python mapping
MAX_DEPTH = 64
# values (containers and their entries, aliases expanded) a copy may hold; a scenario has ~100
MAX_NODES = 200_000


def apply_overrides(data: Mapping[str, Any], overrides: Mapping[str, Any] | None, *,
                    file: str = "<scenario>") -> dict[str, Any]:
    """A copy of `data` with each dotted key of `overrides` set to its value (in order)."""
    if not isinstance(data, Mapping):
        raise ScenarioError(f"expected a mapping of keys at the top level, got {type(data).__name__}", file=file)
    out = _copy(data, file, 0, _Budget())
    if overrides is None:
        return out
    if not isinstance(overrides, Mapping):
        raise ScenarioError(f"overrides must be a mapping of dotted keys to values, got {type(overrides).__name__}",
                            file=file)
    for key, value in overrides.items():
        parts = _parts(key, file)
        target = out
        for i, part in enumerate(parts[:-1]):
            here = target.get(part)
            if here is None and value is DELETE:  # nothing there to remove
                break
            if here is None:
                here = target[part] = {}
            elif not isinstance(here, dict):
                where = _escape(".".join(parts[:i + 1]))
                raise ScenarioError(f"cannot set this key: {where} holds a {type(here).__name__} value, not a mapping",
                                    file=file, key=_escape(key))
            target = here
        else:
            if value is DELETE:
                target.pop(parts[-1], None)
                continue
            target[parts[-1]] = _copy(value, file, 0, _Budget())
    return out


def _parts(key: Any, file: str) -> list[str]:
    if not isinstance(key, str):
        raise ScenarioError(f"an override key must be text like 'controller.K2', got a {type(key).__name__}",
                            file=file)
    parts = key.split(".")
    if not key or any(not p or p != p.strip() for p in parts):
        raise ScenarioError("malformed override key: expected names joined by '.', like 'controller.K2'",
                            file=file, key=_escape(repr(key[:80])))
    return parts


class _Budget:
    """How many more containers a copy may make (bounds the copy of an alias bomb)."""

    def __init__(self) -> None:
        self.left = MAX_NODES
        self.open: set[int] = set()


def _copy(value: Any, file: str, depth: int, budget: _Budget) -> Any:
    """Copy mappings (as dicts) and lists (as lists); share everything else. Parts that were
    shared (a YAML alias) are copied apart, so that setting one never changes the other."""
    if not isinstance(value, (Mapping, list, tuple)):
        return value
    if id(value) in budget.open:
        raise ScenarioError("a value contains itself (a recursive structure)", file=file)
    if depth >= MAX_DEPTH:
        raise ScenarioError(f"nested deeper than {MAX_DEPTH} levels", file=file)
    budget.left -= 1 + len(value)
    if budget.left < 0:
        raise ScenarioError(f"more than {MAX_NODES} values (after expanding aliases)", file=file)
    budget.open.add(id(value))
    out: Any
    if isinstance(value, Mapping):
        out = {k: _copy(v, file, depth + 1, budget) for k, v in value.items()}
    else:
        out = [_copy(v, file, depth + 1, budget) for v in value]
    budget.open.discard(id(value))
    return out


def _escape(text: str, limit: int = 80) -> str:
    """At most `limit` characters, control characters (newline, NUL...) escaped: one line."""
    text = text if len(text) <= limit else text[:limit - 3] + "..."
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text)
