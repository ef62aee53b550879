"""One loader for configuration: the scenario files, the heuristics' parameters, the PPO
training config and the JSON files of learned weights.

A frozen config dataclass is read by :func:`build`, driven by its annotations: a field's
annotation says what its value must be (``bool``, ``int``, ``float``, ``str``,
``tuple[T, ...]``, a fixed ``tuple[float, float]``, ``T | None``, a nested config
dataclass) and its metadata the range of a number (``field(default=...,
metadata=between(lo=0.0))``); :func:`check_fields` checks an instance built directly (call it
in ``__post_init__``). A section whose shape the annotations cannot say (a count or a list,
angles in degrees, entries checked against each other) is read key by key with a
:class:`Section`, whose checks are the same functions. Every mistake is one
:class:`ConfigError` (a ValueError; scenarios raise its subclass ``ScenarioError``) naming
the key path and what was expected, in one wording: ``region.cell_size must be > 0.0, got
0.0``, ``agents.count must be an integer, got 2.5``, ``unknown key robot.sped (allowed here:
[...])``, ``missing key robot.speed``.
"""

from __future__ import annotations

import dataclasses
import math
import reprlib
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

import numpy as np

from cosearch._checks import BOOLS, INTEGERS

__all__ = [
    "ConfigError",
    "Section",
    "between",
    "build",
    "check_fields",
    "integer",
    "key_text",
    "number",
    "preview",
    "vector",
]

T = TypeVar("T")
Where = Callable[[str], str]


class ConfigError(ValueError):
    """A bad configuration value or key; the message names where and what was expected."""


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxstring, _REPR.maxother, _REPR.maxlong = 2, 40, 40, 40
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = 4


def preview(value: object, width: int = 120) -> str:
    """A bounded repr: an error message never formats a huge or deeply shared value."""
    try:
        text = _REPR.repr(value)
    except (ValueError, RecursionError):  # e.g. an int past Python's str digit limit
        text = f"<{type(value).__name__}>"
    return text if len(text) <= width else text[: width - 3] + "..."


def key_text(key: object) -> str:
    """A mapping key as a message shows it: a string as is, anything else by its repr."""
    return key[:60] if isinstance(key, str) else preview(key, 60)


def between(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> dict[str, Any]:
    """Field metadata: a finite number in [lo, hi] (``lo_open``: > lo, ``hi_open``: < hi)."""
    return {"lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open}


# NumPy's scalars are numbers too (np.float32 is no float subclass); booleans are not
_REALS = (*INTEGERS, float, np.floating)


def number(
    value: Any,
    where: str,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    error: type[ConfigError] = ConfigError,
) -> float:
    """``value`` as a finite float within the bounds, or ``error`` naming ``where``."""
    if isinstance(value, BOOLS) or not isinstance(value, _REALS):
        raise error(f"{where} must be a number, got {preview(value)}")
    try:
        value = float(value)
    except OverflowError:  # an int beyond the float range
        value = math.inf
    if not math.isfinite(value):
        raise error(f"{where} must be finite, got {preview(value)}")
    if lo is not None and (value < lo or (lo_open and value == lo)):
        raise error(f"{where} must be {'>' if lo_open else '>='} {lo}, got {preview(value)}")
    if hi is not None and (value > hi or (hi_open and value == hi)):
        raise error(f"{where} must be {'<' if hi_open else '<='} {hi}, got {preview(value)}")
    return value


def integer(
    value: Any,
    where: str,
    lo: int | None = None,
    hi: int | None = None,
    error: type[ConfigError] = ConfigError,
) -> int:
    """``value`` as an int within [lo, hi] (a bool is no count), or ``error``."""
    if isinstance(value, BOOLS) or not isinstance(value, INTEGERS):
        raise error(f"{where} must be an integer, got {preview(value)}")
    if lo is not None and value < lo:
        raise error(f"{where} must be >= {lo}, got {preview(value)}")
    if hi is not None and value > hi:
        raise error(f"{where} must be <= {hi}, got {preview(value)}")
    return int(value)


def vector(
    value: Any, where: str, size: int, error: type[ConfigError] = ConfigError, **bounds: Any
) -> tuple[Any, ...]:
    """``size`` checked numbers (:func:`number`'s bounds; typed Any: callers hold
    fixed-size tuples)."""
    if not isinstance(value, list | tuple) or len(value) != size:
        raise error(f"{where} must be a list of {size} numbers, got {preview(value)}")
    return tuple(number(v, f"{where}[{i}]", error=error, **bounds) for i, v in enumerate(value))


def _bounded(value: Any, where: str, meta: Mapping[str, Any], error: type[ConfigError]) -> Any:
    """``value`` checked against a field's :func:`between` bounds (unset: unchecked; None:
    an optional field left unset)."""
    if ("lo" not in meta and "hi" not in meta) or value is None:
        return value
    lo, hi, lo_open, hi_open = (meta.get(k) for k in ("lo", "hi", "lo_open", "hi_open"))
    checked = number(value, where, lo, hi, bool(lo_open), bool(hi_open), error)
    return value if isinstance(value, int) and not isinstance(value, bool) else checked


def check_fields(instance: Any, where: Where = str, error: type[ConfigError] = ConfigError) -> None:
    """Check the bounded fields of a config dataclass instance (its ``__post_init__``)."""
    for f in dataclasses.fields(instance):
        _bounded(getattr(instance, f.name), where(f.name), f.metadata, error)


_NAMES = {int: "integers", float: "numbers", str: "strings"}


def _convert(tp: Any, value: Any, where: str, error: type[ConfigError]) -> Any:
    """``value`` as annotation ``tp`` wants it (an int becomes a float where a float is
    due), or ``error``."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _convert(inner, value, where, error)
    if tp is Any:
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise error(f"{where} must be true or false, got {preview(value)}")
        return value
    if tp is int:
        return integer(value, where, error=error)
    if tp is float:
        if isinstance(value, BOOLS) or not isinstance(value, _REALS):
            raise error(f"{where} must be a number, got {preview(value)}")
        try:
            return float(value)
        except OverflowError:  # an integer beyond every float
            raise error(
                f"{where} must be a number a float can hold, got {preview(value)}"
            ) from None
    if tp is str:
        if not isinstance(value, str):
            raise error(f"{where} must be a string, got {preview(value)}")
        return value
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        item = args[0]
        if item is Any and isinstance(value, list | tuple):  # items checked by the caller
            return tuple(value)
        bad = not isinstance(value, list | tuple) or any(isinstance(v, bool) for v in value)
        if bad or not all(isinstance(v, item) or (item is float and isinstance(v, int))
                          for v in value):  # fmt: skip
            what = _NAMES.get(item, getattr(item, "__name__", str(item)))
            raise error(f"{where} must be a list of {what}, got {preview(value)}")
        return tuple(float(v) if item is float else v for v in value)
    if origin is tuple and args and all(a is float for a in args):  # a fixed-size vector
        return vector(value, where, len(args), error)
    if origin is dict:
        if not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
            raise error(f"{where} must be a mapping of names, got {preview(value)}")
        return {k: _convert(args[1], v, f"{where}.{k}", error) for k, v in value.items()}
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return build(tp, value, lambda k: f"{where}.{k}", error=error)
    raise TypeError(f"config fields of type {tp!r} are not supported")  # a programming error


def build(
    cls: type[T],
    data: Any,
    where: Where = str,
    unknown: Callable[[str, list[str]], str] | None = None,
    error: type[ConfigError] = ConfigError,
) -> T:
    """The config dataclass ``cls`` from the mapping ``data``: missing keys take the field
    defaults; unknown or missing keys, wrong types and out-of-range numbers raise
    ``error``. ``where`` spells a key for messages (e.g. ``"paper.w2"``); ``unknown`` the
    unknown-key message from the key and the allowed ones."""
    if not isinstance(data, Mapping):
        name = where("").rstrip(".").strip() or "config"
        raise error(f"{name} must be a mapping, got {preview(data)}")
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    extra = sorted((k for k in data if k not in fields), key=str)
    if extra:
        allowed = sorted(fields)
        text = unknown(str(extra[0]), allowed) if unknown else None
        raise error(text or f"unknown key {where(key_text(extra[0]))} (allowed here: {allowed})")
    for name, f in fields.items():
        no_default = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        if f.init and no_default and name not in data:
            raise error(f"missing key {where(name)}")
    hints = typing.get_type_hints(cls)
    values = {
        k: _bounded(_convert(hints[k], v, where(k), error), where(k), fields[k].metadata, error)
        for k, v in data.items()
    }
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:  # a field's or a cross-field check (ConfigError too)
        raise error(str(exc)) from None


class Section:
    """Reads one mapping of a config key by key, recording which keys were used:
    :meth:`done` refuses the others. For sections :func:`build` cannot read from
    annotations alone; every check is the loader's."""

    error: type[ConfigError] = ConfigError

    def __init__(self, data: object, path: str) -> None:
        if not isinstance(data, Mapping):
            raise self.error(f"{path or 'scenario'} must be a mapping, got {preview(data)}")
        self.data = dict(data)
        self.path = path
        self.used: set[str] = set()

    def key(self, name: str) -> str:
        """The key path of ``name`` in this section (``region.walls[0]``)."""
        return f"{self.path}.{name}" if self.path else name

    def get(self, name: str, default: Any = ...) -> Any:
        """The raw value of ``name`` (``default`` if absent; without one, a missing key)."""
        self.used.add(name)
        if name not in self.data:
            if default is ...:
                raise self.error(f"missing key {self.key(name)}")
            return default
        return self.data[name]

    def number(self, name: str, default: Any = ..., **bounds: Any) -> float:
        """:func:`number` of ``name``."""
        return number(self.get(name, default), self.key(name), error=self.error, **bounds)

    def integer(
        self, name: str, default: Any = ..., *, lo: int | None = None, hi: int | None = None
    ) -> int:
        """:func:`integer` of ``name``."""
        return integer(self.get(name, default), self.key(name), lo, hi, self.error)

    def vector(self, name: str, size: int, default: Any = ..., **bounds: Any) -> tuple[Any, ...]:
        """:func:`vector` of ``name``."""
        return vector(self.get(name, default), self.key(name), size, self.error, **bounds)

    def items(self, name: str, default: Any = ..., *, most: int | None = None) -> list[Any]:
        """``name`` as a list of at most ``most`` entries."""
        value = self.get(name, default)
        if not isinstance(value, list):
            raise self.error(f"{self.key(name)} must be a list, got {preview(value)}")
        if most is not None and len(value) > most:
            raise self.error(f"{self.key(name)} may list at most {most} entries, got {len(value)}")
        return value

    def section(self, name: str, default: Any = ...) -> Section:
        """The mapping ``name`` as a section of the same kind."""
        return type(self)(self.get(name, default), self.key(name))

    def build(self, name: str, cls: type[T], default: Any = ...) -> T:
        """The mapping ``name`` read by :func:`build` into ``cls``."""
        prefix = self.key(name)
        return build(cls, self.get(name, default), lambda k: f"{prefix}.{k}", error=self.error)

    def done(self) -> None:
        """Refuse the keys that were not read."""
        unknown = sorted(set(self.data) - self.used, key=str)
        if unknown:
            raise self.error(
                f"unknown key {self.key(key_text(unknown[0]))} (allowed here: {sorted(self.used)})"
            )
