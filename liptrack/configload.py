"""Load TOML into frozen dataclasses, validated once, with errors that name the field.

A dataclass field may be a bool, int, float, str, ``Literal[...]``, an optional
(``X | None``), a tuple (``tuple[float, ...]`` or fixed length), or another
dataclass. Unknown keys are errors. Each dataclass may define
``validate(self) -> None`` raising :class:`ConfigError` (or ``ValueError``) for
cross-field rules; the loader prefixes the field path.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args, get_origin, get_type_hints

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration value that is missing, of the wrong type or out of range.

    The message starts with the dotted path of the field, and the file.
    """


def load_toml(path: str | Path, cls: type[T]) -> T:
    """Read ``path`` and convert it to ``cls``; raises :class:`ConfigError`."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise ConfigError(f"{p}: cannot read: {e.strerror or e}") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: not valid TOML: {e}") from None
    try:
        return from_dict(cls, raw)
    except ConfigError as e:
        raise ConfigError(f"{p}: {e}") from None


def from_dict(cls: type[T], raw: Any, path: str = "") -> T:
    """Convert a dict (as parsed from TOML) into the dataclass ``cls``."""
    return _convert(cls, raw, path)


def _name(path: str) -> str:
    return path or "<root>"


def _convert(tp: Any, raw: Any, path: str) -> Any:
    origin = get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return _convert_dataclass(tp, raw, path)
    if tp is Any:
        return raw
    if origin is Literal:
        options = get_args(tp)
        if raw not in options:
            raise ConfigError(f"{_name(path)}: must be one of {list(options)}, got {raw!r}")
        return raw
    if origin in (typing.Union, types.UnionType):
        args = get_args(tp)
        if raw is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(a, raw, path)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(errors[0] if len(errors) == 1 else f"{_name(path)}: {'; '.join(errors)}")
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(raw, list | tuple):
            raise ConfigError(f"{_name(path)}: expected a list, got {type(raw).__name__}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{path}[{i}]") for i, v in enumerate(raw))
        if len(raw) != len(args):
            raise ConfigError(f"{_name(path)}: expected {len(args)} values, got {len(raw)}")
        return tuple(_convert(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, raw)))
    if tp is bool:
        if not isinstance(raw, bool):
            raise ConfigError(f"{_name(path)}: expected true or false, got {raw!r}")
        return raw
    if tp is int:
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise ConfigError(f"{_name(path)}: expected an integer, got {raw!r}")
        return raw
    if tp is float:
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            raise ConfigError(f"{_name(path)}: expected a number, got {raw!r}")
        if not math.isfinite(raw):
            raise ConfigError(f"{_name(path)}: must be finite, got {raw!r}")
        return float(raw)
    if tp is str:
        if not isinstance(raw, str):
            raise ConfigError(f"{_name(path)}: expected a string, got {raw!r}")
        return raw
    raise TypeError(f"{_name(path)}: unsupported config type {tp!r}")


def _convert_dataclass(cls: Any, raw: Any, path: str) -> Any:
    if isinstance(raw, cls):
        return raw
    if not isinstance(raw, dict):
        raise ConfigError(f"{_name(path)}: expected a table, got {type(raw).__name__}")
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(raw) - set(fields))
    if unknown:
        sub = f"{path}." if path else ""
        raise ConfigError(f"{sub}{unknown[0]}: unknown key (known: {', '.join(sorted(fields))})")
    kwargs = {}
    for name, f in fields.items():
        sub = f"{path}.{name}" if path else name
        if name in raw:
            kwargs[name] = _convert(hints[name], raw[name], sub)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{sub}: missing")
    try:
        obj = cls(**kwargs)
        validate = getattr(obj, "validate", None)
        if validate is not None:
            validate()
    except ConfigError as e:
        msg = str(e)
        raise ConfigError(f"{path}.{msg}" if path else msg) from None
    except ValueError as e:
        raise ConfigError(f"{_name(path)}: {e}") from None
    return obj


def to_dict(obj: Any) -> Any:
    """A dataclass as plain dicts/lists (for JSON, TOML-like dumps and MCAP metadata)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple | list):
        return [to_dict(v) for v in obj]
    return obj


def check(cond: bool, field: str, message: str) -> None:
    """Raise ConfigError(``field: message``) unless ``cond``."""
    if not cond:
        raise ConfigError(f"{field}: {message}")
