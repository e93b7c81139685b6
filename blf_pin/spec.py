"""A small declarative language for the YAML formats: sections of keys with types, defaults,
units and one-line docs. One description gives three things:

- validation (`Type.read`): plain values -> checked Python values (floats, per-joint
  arrays, Sinusoid signals), every problem a ScenarioError of one line naming the file, the
  key and the value, with the closest known key, joint or name suggested;
- the JSON Schema (`Type.schema()`), for editors (blf_pin/schema.py writes it);
- the README's table of keys (`rows()`).

Types: Number, Bool, Text, Name, Const, Choice, ListOf, MapOf, PerJoint, Signal, Either,
Section. A `Section` is a mapping of `Key`s; a Key says whether it is required, its default
(a literal, read through its type, or `Derived("how")`: computed by the builder and passed
to `Section.get(..., default=...)`), whether `null` means "absent" (`nullable`), and whether
it is allowed only beside another key's value (`only_with`).

Per-joint values (PerJoint, and the parts of a Signal) are a number (every joint), a list in
model order, or a map joint -> number; joints left out of a map take the key's default, and
a map may give it itself with a `default` entry: `k1: {default: 1.8, left_s0: 5.0}`. A
robot with a joint named `default` addresses that joint instead.
"""

from __future__ import annotations

import difflib
import math
import numbers
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .exceptions import ScenarioError
from .signals import Sinusoid
from .text import one_line, show

DEFAULT_ENTRY = "default"  # the key of a per-joint map that gives the value of joints left out


class Ctx:
    """The file name (for messages) and the joint names (for per-joint values)."""

    def __init__(self, file: str, names: Sequence[str] = ()) -> None:
        self.file = one_line(file, 300)
        self.names = tuple(names)

    def error(self, key: str, message: str) -> ScenarioError:
        """One line naming file, key and value: control characters escaped, long keys cut."""
        return ScenarioError(one_line(message, 600), file=self.file, key=one_line(key, 120) or None)


class Derived:
    """A default the builder computes (from other keys or the robot); `text` says how."""

    def __init__(self, text: str) -> None:
        self.text = text

    def __repr__(self) -> str:
        return f"Derived({self.text!r})"


class _NoDefault:
    def __repr__(self) -> str:
        return "NO_DEFAULT"


NO_DEFAULT: Any = _NoDefault()


def is_number(x: Any) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_))


def _suggest(word: Any, known: Iterable[str], cutoff: float = 0.5) -> str:
    close = difflib.get_close_matches(word, list(known), n=1, cutoff=cutoff) if isinstance(word, str) else []
    return f"did you mean '{close[0]}'? " if close else ""


def _join(names: Iterable[str], limit: int = 12) -> str:
    names = list(names)
    more = f", ... ({len(names)} in all)" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more


# ============================================================================ types
class Type:
    """A kind of value: how to read it, its JSON Schema, its name in the README."""

    what = "a value"

    def read(self, ctx: Ctx, key: str, value: Any, default: Any = None) -> Any:
        raise NotImplementedError

    def schema(self) -> dict[str, Any]:
        raise NotImplementedError

    def describe(self) -> str:
        return self.what

    def accepts(self, value: Any) -> bool:
        """The value has this type's shape (Either picks the first alternative that does)."""
        return True

    def complete(self, ctx: Ctx, default: Any) -> Any:
        """This type's value from a default a builder computed (not validated: it is ours)."""
        return default

    def keys(self, ctx: Ctx) -> set[str] | None:
        """The keys a mapping of this type may hold (None: not a mapping; Either uses it)."""
        return None

    def fail(self, ctx: Ctx, key: str, value: Any) -> ScenarioError:
        return ctx.error(key, f"expected {self.what}, got {show(value)}")


class Number(Type):
    """A real number; NaN never, infinity only with finite=False; optional > gt, >= ge."""

    def __init__(self, *, gt: float | None = None, ge: float | None = None, finite: bool = True) -> None:
        self.gt, self.ge, self.finite = gt, ge, finite
        self.what = "a number"

    def read(self, ctx: Ctx, key: str, value: Any, default: Any = None) -> float:
        if not is_number(value):
            raise self.fail(ctx, key, value)
        try:
            x = float(value)
        except (OverflowError, ValueError):
            raise ctx.error(key, f"out of range, got {show(value)}") from None
        if math.isnan(x) or (self.finite and not math.isfinite(x)):
            raise ctx.error(key, f"must be finite, got {show(value)}")
        if self.gt is not None and not x > self.gt:
            raise ctx.error(key, f"must be > {self.gt:g}, got {show(value)}")
        if self.ge is not None and not x >= self.ge:
            raise ctx.error(key, f"must be >= {self.ge:g}, got {show(value)}")
        return x

    def accepts(self, value: Any) -> bool:
        return is_number(value)

    def schema(self) -> dict[str, Any]:
        s: dict[str, Any] = {"type": "number"}
        if self.gt is not None:
            s["exclusiveMinimum"] = self.gt
        if self.ge is not None:
            s["minimum"] = self.ge
        return s

    def describe(self) -> str:
        bound = f" > {self.gt:g}" if self.gt is not None else f" >= {self.ge:g}" if self.ge is not None else ""
        return f"number{bound}" + ("" if self.finite else " or .inf")


class Bool(Type):
    what = "true or false"

    def read(self, ctx: Ctx, key: str, value: Any, default: Any = None) -> bool:
        if not isinstance(value, bool):
            raise self.fail(ctx, key, value)
        return value

    def accepts(self, value: Any) -> bool:
        return isinstance(value, bool)

    def schema(self) -> dict[str, Any]:
        return {"type": "boolean"}

    def describe(self) -> str:
        return "true/false"


class Text(Type):
    """A string; one line (no control characters) unless multiline=True."""

    def __init__(self, what: str = "text", *, multiline: bool = False, max_length: int = 4096) -> None:
        self.what, self.multiline, self.max_length = what, multiline, max_length

    def read(self, ctx: Ctx, key: str, value: Any, default: Any = None) -> str:
        if not isinstance(value, str):
            raise self.fail(ctx, key, value)
        if len(value) > self.max_length:
            raise ctx.error(key, f"longer than {self.max_length} characters: {show(value)}")
        allowed = "\n\t" if self.multiline else ""
        if not all(c.isprintable() or c in allowed for c in value):
            raise ctx.error(key, f"must not hold control characters{' other than newlines' if allowed else ''}, "
                                 f"got {show(value)}")
        return value

    def accepts(self, value: Any) -> bool:
        return isinstance(value, str)

    def schema(self) -> dict[str, Any]:
        s: dict[str, Any] = {"type": "string", "maxLength": self.max_length}
        if not self.multiline:
            s["pattern"] = "^[^\\x00-\\x1f\\x7f]*$"
        return s

    def describe(self) -> str:
        return "text"


class Name(Text):
    """A plain name, used as a folder name: no '/', '\\', control characters or leading '.'."""

    PATTERN = r"^(?![.\s])(?!.*\s$)[^/\\\x00-\x1f\x7f]{1,128}$"

    def __init__(self) -> None:
        super().__init__("a plain name (letters, digits, '_' or '-'; no '/', '\\', control characters or "
                         "leading '.'; at most 128 characters)", max_length=128)

    def read(self, ctx: Ctx, key: str, value: Any, default: Any = None) -> str:
        if not (isinstance(value, str) and re.match(self.PATTERN, value) and value.isprintable()):
            raise self.fail(ctx, key, value)
        return value

    def schema(self) -> dict[str, Any]:
        return {"type": "string", "pattern": self.PATTERN}

    def describe(self) -> str:
        return "name"


class Const(Type):
    """Exactly `value` (an integer: True is not 1)."""

    def __init__(self, value: int, what: str) -> None:
        self.value, self.what = value, what

    def read(self, ctx: Ctx, key: str, value: Any, default: Any = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value != self.value:
            raise ctx.error(key, f"{self.what}, got {show(value)}")
        return value

    def schema(self) -> dict[str, Any]:
        return {"const": self.value}

    def describe(self) -> str:
        return str(self.value)


class Choice(Type):
    """One of a set of names (`options` may be a callable, read when used)."""

    def __init__(self, options: Iterable[str] | Callable[[], Iterable[str]], what: str) -> None:
        self._options, self.what = options, what

    @property
    def options(self) -> list[str]:
        return list(self._options() if callable(self._options) else self._options)

    def read(self, ctx: Ctx, key: str, value: Any, default: Any = None) -> str:
        known = self.options
        if not isinstance(value, str) or value not in known:
            hint = _suggest(value, known, 0.4)
            raise ctx.error(key, f"unknown {self.what} {show(value)}; {hint}known: {', '.join(known)}")
        return value

    def accepts(self, value: Any) -> bool:
        return isinstance(value, str)

    def schema(self) -> dict[str, Any]:
        return {"enum": self.options}

    def describe(self) -> str:
        return " | ".join(f"`{o}`" for o in self.options)


class ListOf(Type):
    """A list of items, optionally of a fixed length or at least `min_length` long."""

    def __init__(self, item: Type, what: str, *, length: int | None = None, min_length: int = 0) -> None:
        self.item, self.what, self.length, self.min_length = item, what, length, min_length

    def read(self, ctx: Ctx, key: str, value: Any, default: Any = None) -> list[Any]:
        if not isinstance(value, (list, tuple)) or (self.length is not None and len(value) != self.length) \
                or len(value) < self.min_length:
            raise self.fail(ctx, key, value)
        return [self.item.read(ctx, f"{key}[{i}]", x) for i, x in enumerate(value)]

    def accepts(self, value: Any) -> bool:
        return isinstance(value, (list, tuple))

    def schema(self) -> dict[str, Any]:
        s: dict[str, Any] = {"type": "array", "items": self.item.schema()}
        if self.length is not None:
            s["minItems"] = s["maxItems"] = self.length
        elif self.min_length:
            s["minItems"] = self.min_length
        return s

    def describe(self) -> str:
        n = f"{self.length} x " if self.length else ""
        return f"list of {n}{self.item.describe()}"


class MapOf(Type):
    """A mapping name -> item."""

    def __init__(self, item: Type, what: str) -> None:
        self.item, self.what = item, what

    def read(self, ctx: Ctx, key: str, value: Any, default: Any = None) -> dict[str, Any]:
        if not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
            raise self.fail(ctx, key, value)
        return {k: self.item.read(ctx, f"{key}.{k}", v) for k, v in value.items()}

    def accepts(self, value: Any) -> bool:
        return isinstance(value, Mapping)

    def schema(self) -> dict[str, Any]:
        return {"type": "object", "additionalProperties": self.item.schema()}

    def describe(self) -> str:
        return f"map name -> {self.item.describe()}"


class PerJoint(Type):
    """One number per joint: a number (every joint), a list in model order, or a map joint ->
    number (joints left out take `default`, or the map's own `default` entry)."""

    def __init__(self, item: Number | None = None) -> None:
        self.item = item or Number()

    @property
    def what(self) -> str:  # type: ignore[override]
        return "a number, a list of numbers (one per joint) or a map joint -> number"

    def read(self, ctx: Ctx, key: str, value: Any, default: Any = None) -> np.ndarray:
        names, n = ctx.names, len(ctx.names)
        if isinstance(value, np.ndarray) and value.ndim == 1:
            value = value.tolist()
        if is_number(value):
            return np.full(n, self.item.read(ctx, key, value))
        if isinstance(value, (list, tuple)):
            if len(value) != n:
                raise ctx.error(key, f"expected {n} values (one per joint: {_join(names)}), got {len(value)}: "
                                     f"{show(value)}")
            return np.array([self.item.read(ctx, f"{key}[{i}]", x) for i, x in enumerate(value)], dtype=float)
        if not isinstance(value, Mapping):
            raise ctx.error(key, f"expected a number, a list of {n} numbers or a map joint -> number, "
                                 f"got {show(value)}")
        allowed = set(names) | {DEFAULT_ENTRY}
        for k in value:
            if k not in allowed:
                raise ctx.error(f"{key}.{k}", f"unknown joint; {_suggest(k, names)}joints are: {_join(names)}"
                                              f" (or '{DEFAULT_ENTRY}' for the others)")
        if DEFAULT_ENTRY in value and DEFAULT_ENTRY not in names:
            base = np.full(n, self.item.read(ctx, f"{key}.{DEFAULT_ENTRY}", value[DEFAULT_ENTRY]))
        elif default is not None:
            base = np.broadcast_to(np.asarray(default, dtype=float), (n,))
        else:
            missing = [name for name in names if name not in value]
            if missing:
                raise ctx.error(key, f"missing joints {_join(missing)}: this key has no default; give every joint, "
                                     f"a '{DEFAULT_ENTRY}' entry for the others, a number or a list")
            base = np.zeros(n)
        return np.array([self.item.read(ctx, f"{key}.{name}", value[name]) if name in value else base[i]
                         for i, name in enumerate(names)], dtype=float)

    def accepts(self, value: Any) -> bool:
        return is_number(value) or isinstance(value, (list, tuple, Mapping, np.ndarray))

    def keys(self, ctx: Ctx) -> set[str]:
        return set(ctx.names) | {DEFAULT_ENTRY}

    def complete(self, ctx: Ctx, default: Any) -> np.ndarray:
        return np.array(np.broadcast_to(np.asarray(default, dtype=float), (len(ctx.names),)))

    def schema(self) -> dict[str, Any]:
        item = self.item.schema()
        return {"anyOf": [item, {"type": "array", "items": item, "minItems": 1},
                          {"type": "object", "additionalProperties": item}]}

    def describe(self) -> str:
        return f"per-joint {self.item.describe()}"


class Either(Type):
    """One of several types. A mapping goes to the first alternative whose keys hold all of
    its keys; anything else to the first alternative with its shape."""

    def __init__(self, *alternatives: Type, what: str) -> None:
        self.alternatives, self.what = alternatives, what

    def pick(self, ctx: Ctx, key: str, value: Any) -> Type:
        if isinstance(value, Mapping):
            spaces = [(t, k) for t in self.alternatives if (k := t.keys(ctx)) is not None]
            for t, k in spaces:
                if all(x in k for x in value):
                    return t
            if spaces:
                if all(any(x in k for _, k in spaces) for x in value):
                    raise ctx.error(key, f"mixes keys of different forms; expected {self.what}, got {show(value)}")
                # the closest alternative explains what is wrong (unknown joint, unknown key...)
                return max(spaces, key=lambda tk: sum(2 if x in tk[1] else int(bool(_suggest(x, tk[1], 0.6)))
                                                     for x in value))[0]
        for t in self.alternatives:
            if t.accepts(value):
                return t
        raise self.fail(ctx, key, value)

    def read(self, ctx: Ctx, key: str, value: Any, default: Any = None) -> Any:
        return self.pick(ctx, key, value).read(ctx, key, value, default)

    def accepts(self, value: Any) -> bool:
        return any(t.accepts(value) for t in self.alternatives)

    def schema(self) -> dict[str, Any]:
        return {"anyOf": [t.schema() for t in self.alternatives]}

    def describe(self) -> str:
        return self.what.removeprefix("a ")


# ============================================================================ sections
@dataclass(frozen=True)
class Key:
    """One key of a section."""

    name: str
    type: Type
    doc: str
    unit: str = ""
    default: Any = NO_DEFAULT  # a literal (read through `type`), Derived("how"), or NO_DEFAULT
    required: bool | str = False  # True, or the text of the "missing (required ...)" message
    nullable: bool = False  # `null` means "absent"
    only_with: tuple[str, Any] | tuple[tuple[str, Any], ...] | None = None  # allowed only when that key has
    # that value (or a tuple of such pairs: when any of them holds)

    @property
    def only_with_pairs(self) -> tuple[tuple[str, Any], ...]:
        """`only_with` as a tuple of (key, value) pairs (empty when unrestricted)."""
        if not self.only_with:
            return ()
        return (self.only_with,) if isinstance(self.only_with[0], str) else self.only_with


class Section(Type):
    """A mapping of known keys. `read` gives every key's value (defaults filled in), `check`
    only the mapping (unknown keys, required keys, exclusive groups), `get` one key."""

    def __init__(self, keys: Sequence[Key], doc: str = "", *, exactly_one: Sequence[tuple[str, ...]] = (),
                 build: Callable[[dict[str, Any]], Any] | None = None) -> None:
        self.by_name = {k.name: k for k in keys}
        assert len(self.by_name) == len(keys), "duplicate key in a section description"
        self.doc, self.exactly_one, self.build = doc, tuple(exactly_one), build

    @property
    def what(self) -> str:  # type: ignore[override]
        return f"a mapping with keys {sorted(self.by_name)}"

    def key(self, name: str) -> Key:
        return self.by_name[name]

    def keys(self, ctx: Ctx) -> set[str]:
        return set(self.by_name)

    def accepts(self, value: Any) -> bool:
        return isinstance(value, Mapping)

    def check(self, ctx: Ctx, path: str, value: Any) -> dict[str, Any]:
        """The mapping itself: no unknown key, every required key, one of each exclusive group."""
        if not isinstance(value, Mapping):
            raise self.fail(ctx, path, value)
        known = list(self.by_name)
        for k in value:
            if k not in self.by_name:
                hint = _suggest(k, known)
                hint = f"; {hint.rstrip()}" if hint else f"; known keys: {', '.join(sorted(known))}"
                raise ctx.error(_sub(path, k), f"unknown key{hint}")
        for key in self.by_name.values():
            if key.required and key.name not in value:
                note = f" {key.required}" if isinstance(key.required, str) else ""
                raise ctx.error(_sub(path, key.name), f"missing (required{note})")
            pairs = key.only_with_pairs
            if pairs and key.name in value and not any(value.get(o) == v for o, v in pairs):
                raise ctx.error(_sub(path, key.name),
                                f"{key.name} goes with " + " or ".join(f"{o}: {_yaml(v)}" for o, v in pairs))
        for group in self.exactly_one:
            if sum(g in value for g in group) != 1:
                raise ctx.error(path, f"give exactly one of {' or '.join(group)}, got {show(value)}")
        return dict(value)

    def get(self, ctx: Ctx, path: str, checked: Mapping[str, Any], name: str, default: Any = NO_DEFAULT) -> Any:
        """One key's checked value. When absent (or null, if nullable): the builder's `default`
        (computed, already checked: made into the type's value by `Type.complete`; None stays
        None), else the key's literal default read through the type, else None."""
        key = self.by_name[name]
        sub = _sub(path, name)
        given = default is not NO_DEFAULT
        if not given:
            default = key.default
            if isinstance(default, Derived):
                raise RuntimeError(f"the builder of {sub} must pass its default ({default.text})")
        if name in checked and not (key.nullable and checked[name] is None):
            return key.type.read(ctx, sub, checked[name], None if default is NO_DEFAULT else default)
        if default is NO_DEFAULT or default is None:
            return None
        return key.type.complete(ctx, default) if given else key.type.read(ctx, sub, default)

    def read(self, ctx: Ctx, key: str, value: Any, default: Any = None, **defaults: Any) -> Any:
        checked = self.check(ctx, key, value)
        values = {name: self.get(ctx, key, checked, name, defaults.get(name, NO_DEFAULT))
                  for name in self.by_name}
        return self.build(values) if self.build else values

    def schema(self) -> dict[str, Any]:
        props: dict[str, Any] = {}
        conditions: list[dict[str, Any]] = []
        for key in self.by_name.values():
            s = dict(key.type.schema())
            if key.nullable:
                s = {"anyOf": [{"type": "null"}, s]}
            s["description"] = _doc(key)
            if not isinstance(key.default, (Derived, _NoDefault)):
                s["default"] = key.default
            props[key.name] = s
            pairs = key.only_with_pairs
            if len(pairs) == 1:
                other, v = pairs[0]
                conditions.append({"if": {"properties": {other: {"const": v}}, "required": [other]},
                                   "else": {"not": {"required": [key.name]}}})
            elif pairs:
                conditions.append({"if": {"anyOf": [{"properties": {o: {"const": v}}, "required": [o]}
                                                    for o, v in pairs]},
                                   "else": {"not": {"required": [key.name]}}})
        s = {"type": "object", "properties": props, "additionalProperties": False}
        if self.doc:
            s = {"description": self.doc, **s}
        required = [k.name for k in self.by_name.values() if k.required]
        if required:
            s["required"] = required
        for group in self.exactly_one:
            conditions.append({"oneOf": [{"required": [g]} for g in group]})
        if conditions:
            s["allOf"] = conditions
        return s

    def describe(self) -> str:
        return "mapping"

    def rows(self, prefix: str = "") -> list[tuple[str, str, str, str, str]]:
        """(key, type, default, unit, meaning) for every key, sections expanded."""
        out = []
        for key in self.by_name.values():
            name = _sub(prefix, key.name)
            if isinstance(key.default, Derived):
                default = key.default.text
            elif key.required:
                default = "required"
            elif key.default is NO_DEFAULT:
                default = "none"
            else:
                default = f"`{_yaml(key.default)}`"
            kind = key.type.describe() + (" or null" if key.nullable else "")
            out.append((f"`{name}`", kind, default, key.unit, key.doc))
            if isinstance(key.type, Section):
                out += key.type.rows(name)
        return out


class Signal(Type):
    """x(t) = offset + amplitude sin(frequency t + phase), per joint: a constant (a per-joint
    value) or a mapping of those four keys. `read`'s default is the offset's default (0 if None)."""

    def __init__(self, offset: Number | None = None, unit: str = "") -> None:
        self.constant = PerJoint(offset)
        self.unit = unit
        self.section = signal_section(self.constant, unit)

    what = "a number, a list or map of numbers (a constant), or a mapping {offset, amplitude, frequency, phase}"

    def read(self, ctx: Ctx, key: str, value: Any, default: Any = None) -> Sinusoid:
        n = len(ctx.names)
        default = 0.0 if default is None else default  # the offset's default
        if isinstance(value, Mapping) and value and all(k in self.constant.keys(ctx) for k in value):
            return Sinusoid.constant(self.constant.read(ctx, key, value, default), n)
        if isinstance(value, Mapping):
            d = self.section.read(ctx, key, value, offset=default)
            return Sinusoid(d["offset"], d["amplitude"], d["frequency"], d["phase"])
        if value is None or not self.constant.accepts(value):
            raise self.fail(ctx, key, value)
        return Sinusoid.constant(self.constant.read(ctx, key, value, default), n)

    def accepts(self, value: Any) -> bool:
        return self.constant.accepts(value)

    def keys(self, ctx: Ctx) -> set[str]:
        return self.constant.keys(ctx) | set(self.section.by_name)

    def complete(self, ctx: Ctx, default: Any) -> Sinusoid:
        return Sinusoid.constant(self.constant.complete(ctx, default), len(ctx.names))

    def schema(self) -> dict[str, Any]:
        return {"anyOf": [self.constant.schema(), self.section.schema()]}

    def describe(self) -> str:
        return f"signal of {self.constant.item.describe()}"


def signal_section(offset: PerJoint, unit: str = "") -> Section:
    """The mapping form of a signal, its offset of type `offset`."""
    return Section([
        Key("offset", offset, "constant part", unit, default=Derived("the key's default")),
        Key("amplitude", PerJoint(), "amplitude of the sine", unit, default=0.0),
        Key("frequency", PerJoint(), "angular frequency", "rad/s", default=0.0),
        Key("phase", PerJoint(), "phase at t = 0", "rad", default=0.0),
    ], "x(t) = offset + amplitude sin(frequency t + phase), per joint")


def _sub(path: str, name: Any) -> str:
    name = name if isinstance(name, str) else show(name, 40)
    return f"{path}.{name}" if path else name


def _yaml(value: Any) -> str:
    if value is True or value is False:
        return "true" if value else "false"
    if value is None:
        return "null"
    if value == "":
        return '""'
    if isinstance(value, float) and math.isinf(value):
        return ".inf" if value > 0 else "-.inf"
    return str(value)


def _doc(key: Key) -> str:
    unit = f" [{key.unit}]" if key.unit else ""
    default = f" Default: {key.default.text}." if isinstance(key.default, Derived) else ""
    return f"{key.doc}{unit}.{default}"


def table(section: Section, extra: Sequence[tuple[str, Section]] = ()) -> str:
    """The README's Markdown table of keys (extra: more sections, e.g. the signal form)."""
    rows = section.rows()
    for prefix, sec in extra:
        rows += sec.rows(prefix)
    lines = ["| key | type | default | unit | meaning |", "|---|---|---|---|---|"]
    lines += ["| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"
