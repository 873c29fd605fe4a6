"""A small typed loader: plain YAML data -> frozen dataclasses, errors with key paths.

Field types come from the dataclasses' annotations (float, int, str, bool-free numbers,
nested dataclasses, ``X | None``, ``tuple``, ``dict``); a field's metadata may carry a
sign check (``">0"``, ``">=0"``). Unknown keys are rejected with the legal ones listed.
What the values mean physically is checked in :mod:`halfcar_opt.config.config`.
"""

from __future__ import annotations

import math
import re
import types
import typing
from dataclasses import MISSING, field, fields, is_dataclass
from typing import Any


class ConfigError(ValueError):
    """A config value is missing, unknown, mistyped or physically impossible.

    Parameters
    ----------
    path : str
        Dotted key path of the offending value (``road.kind``).
    reason : str
        What is wrong, in one line.
    """

    def __init__(self, path: str, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__(f"{path}: {reason}" if path else reason)


def meta_field(default: Any = MISSING, *, unit: str = "", doc: str = "", check: str | None = None,
       factory: Any = MISSING) -> Any:
    """A dataclass field carrying its unit, meaning and value check ('>0', '>=0')."""
    meta = {"unit": unit, "doc": doc, "check": check}
    if factory is not MISSING:
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


_SCI = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)[eE][+-]?\d+$")


def as_number(v: Any, path: str) -> float:
    """A config number: int or float, or a string in scientific notation."""
    # PyYAML (YAML 1.1) reads 1e-3 as a string; accept exactly that spelling.
    if isinstance(v, str) and _SCI.match(v.strip()):
        v = float(v)
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ConfigError(path, f"expected a number, got {type(v).__name__} {v!r}")
    if not math.isfinite(v):
        raise ConfigError(path, f"must be finite, got {v}")
    return float(v)


def _check(value: float, check: str | None, path: str) -> None:
    if check == ">0" and not value > 0:
        raise ConfigError(path, f"must be > 0, got {value:g}")
    if check == ">=0" and not value >= 0:
        raise ConfigError(path, f"must be >= 0, got {value:g}")


def _coerce(tp: Any, v: Any, path: str, check: str | None = None) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if v is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _coerce(inner, v, path, check)
    if tp is float:
        out = as_number(v, path)
        _check(out, check, path)
        return out
    if tp is int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(path, f"expected an integer, got {type(v).__name__} {v!r}")
        _check(v, check, path)
        return v
    if tp is str:
        if not isinstance(v, str):
            raise ConfigError(path, f"expected a string, got {type(v).__name__} {v!r}")
        return v
    if tp is typing.Any:
        if v is None:  # the field's own validation says whether null is meaningful
            return None
        if not isinstance(v, str | int | float | bool):
            raise ConfigError(path, f"expected a number or string, got {type(v).__name__}")
        return v
    if is_dataclass(tp):
        return build(tp, v, path)
    if origin is tuple:
        if not isinstance(v, list | tuple):
            raise ConfigError(path, f"expected a list, got {type(v).__name__} {v!r}")
        if len(args) == 2 and args[1] is not Ellipsis and len(v) != 2:
            raise ConfigError(path, f"expected a list of 2 values, got {len(v)}")
        item = args[0]
        return tuple(_coerce(item, x, f"{path}[{i}]", check) for i, x in enumerate(v))
    if origin is dict:
        if not isinstance(v, dict):
            raise ConfigError(path, f"expected a mapping, got {type(v).__name__} {v!r}")
        return {str(k): _coerce(args[1], x, f"{path}.{k}", check) for k, x in v.items()}
    raise TypeError(f"unsupported config type {tp!r}")  # a bug in this module, not input


def build(cls: type, data: Any, path: str) -> Any:
    """Build dataclass ``cls`` from ``data`` found at key ``path``."""
    if not isinstance(data, dict):
        raise ConfigError(path or "<top>", f"expected a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    legal = [f.name for f in fields(cls)]
    for key in data:
        if key not in legal:
            raise ConfigError(join(path, str(key)),
                              f"unknown key, expected one of {', '.join(legal)}")
    kwargs = {}
    for f in fields(cls):
        sub = join(path, f.name)
        if f.name in data:
            kwargs[f.name] = _coerce(hints[f.name], data[f.name], sub, f.metadata.get("check"))
        elif f.default is MISSING and f.default_factory is MISSING:
            raise ConfigError(sub, "missing required key")
    return cls(**kwargs)


def join(path: str, key: str) -> str:
    """``a.b`` + ``c`` -> ``a.b.c``."""
    return f"{path}.{key}" if path else key


def choice(value: str, legal: tuple[str, ...], path: str) -> None:
    if value not in legal:
        raise ConfigError(path, f"unknown {value!r}, expected one of {', '.join(legal)}")
