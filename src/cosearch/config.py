"""One loader for the frozen config dataclasses, driven by their annotations.

A dataclass field's annotation says what its value must be (``bool``, ``int``, ``float``,
``str``, ``tuple[T, ...]``, ``T | None``, a nested config dataclass) and its metadata the
range of a number (``field(default=..., metadata=between(lo=0.0))``). :func:`build` turns a
mapping read from YAML or JSON into the dataclass, refusing unknown keys and wrong types,
and :func:`check_fields` checks an instance built directly (call it in ``__post_init__``).
Every mistake is one :class:`ConfigError` (a ValueError) naming the key path and what was
expected. Used by the heuristics' parameters, the PPO training config, the fusion-weight
and paper-weight JSON files and the scenario's ``communication`` section.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

__all__ = ["ConfigError", "between", "build", "check_fields"]

T = TypeVar("T")


class ConfigError(ValueError):
    """A bad configuration value or key; the message names where and what was expected."""


def between(
    lo: float | None = None, hi: float | None = None, *, lo_open: bool = False
) -> dict[str, Any]:
    """Field metadata: a finite number in [lo, hi] (``lo_open``: > lo)."""
    return {"lo": lo, "hi": hi, "lo_open": lo_open}


def _g(x: float) -> str:
    return f"{x:g}"


def check_number(value: Any, where: str, meta: Mapping[str, Any]) -> None:
    """``value`` against a field's :func:`between` bounds (a bool or NaN is refused)."""
    lo, hi, lo_open = meta.get("lo"), meta.get("hi"), meta.get("lo_open", False)
    if (lo is None and hi is None) or value is None:  # None: an optional field left unset
        return
    number = isinstance(value, int | float) and not isinstance(value, bool)
    ok = number and math.isfinite(value)
    if ok and lo is not None:
        ok = value > lo if lo_open else value >= lo
    if ok and hi is not None:
        ok = value <= hi
    if ok:
        return
    if lo is not None and hi is not None:
        left = "(" if lo_open else "["
        raise ConfigError(f"{where} must lie in {left}{_g(lo)}, {_g(hi)}], got {value!r}")
    if lo is not None:
        sign = ">" if lo_open else ">="
        raise ConfigError(f"{where} must be a finite number {sign} {_g(lo)}, got {value!r}")
    assert hi is not None
    raise ConfigError(f"{where} must be a finite number <= {_g(hi)}, got {value!r}")


def check_fields(instance: Any, where: Callable[[str], str] = str) -> None:
    """Check the bounded fields of a config dataclass instance (its ``__post_init__``)."""
    for f in dataclasses.fields(instance):
        check_number(getattr(instance, f.name), where(f.name), f.metadata)


def _type_name(tp: Any) -> str:
    return {bool: "true or false", int: "int", float: "float", str: "str"}.get(
        tp, getattr(tp, "__name__", str(tp))
    )


def _convert(tp: Any, value: Any, where: str) -> Any:
    """``value`` as annotation ``tp`` wants it (an int becomes a float where a float is
    due), or a ConfigError."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _convert(inner, value, where)
    if tp is Any:
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, got {value!r}")
        return value
    if tp is int or tp is float or tp is str:
        # a bool is an int to Python, never a count or a rate
        ok = isinstance(value, tp) and not isinstance(value, bool)
        if tp is float and isinstance(value, int) and not isinstance(value, bool):
            return float(value)
        if not ok:
            raise ConfigError(f"{where} must be {_type_name(tp)}, got {value!r}")
        return value
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        item = args[0]
        if item is Any and isinstance(value, list | tuple):  # items checked by the caller
            return tuple(value)
        bad = not isinstance(value, list | tuple) or any(isinstance(v, bool) for v in value)
        if bad or not all(isinstance(v, item) or (item is float and isinstance(v, int))
                          for v in value):  # fmt: skip
            names = {int: "integers", float: "numbers", str: "strings"}
            raise ConfigError(
                f"{where} must be a list of {names.get(item, _type_name(item))}, got {value!r}"
            )
        return tuple(float(v) if item is float else v for v in value)
    if origin is dict:
        if not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
            raise ConfigError(f"{where} must be a mapping of names, got {value!r}")
        return {k: _convert(args[1], v, f"{where}.{k}") for k, v in value.items()}
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where} must be a mapping, got {value!r}")
        return build(tp, value, lambda k: f"{where}.{k}")
    raise TypeError(f"config fields of type {tp!r} are not supported")  # a programming error


def build(
    cls: type[T],
    data: Mapping[str, Any],
    where: Callable[[str], str] = str,
    unknown: Callable[[str, list[str]], str] | None = None,
) -> T:
    """The config dataclass ``cls`` from ``data``: missing keys take the field defaults,
    unknown keys, wrong types and out-of-range numbers raise a ConfigError. ``where``
    spells a key for messages (e.g. ``"paper.w2"``); ``unknown`` the unknown-key message
    from the key and the allowed ones."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where('')} must be a mapping, got {data!r}".lstrip())
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    extra = sorted((k for k in data if k not in fields), key=str)
    if extra:
        allowed = sorted(fields)
        text = unknown(str(extra[0]), allowed) if unknown else None
        raise ConfigError(text or f"unknown key {where(str(extra[0]))} (allowed: {allowed})")
    hints = typing.get_type_hints(cls)
    values = {k: _convert(hints[k], v, where(k)) for k, v in data.items()}
    for k, v in values.items():
        check_number(v, where(k), fields[k].metadata)
    try:
        return cls(**values)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:  # a missing field or a cross-field check
        raise ConfigError(str(exc)) from None
