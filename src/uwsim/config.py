"""Typed configuration: TOML tables checked into frozen dataclasses.

``load_typed(cls, table, file)`` walks a dataclass's annotated fields and
checks every value once: unknown keys (with a did-you-mean), missing keys,
types, fixed-length vectors, choices (``Literal``), nested tables and arrays
of tables. Errors name the file, the dotted field, what was found and what was
expected, so a scenario or controller file is fixed in one go.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
import re
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

import numpy as np

from .errors import ConfigError


class Vec:
    """Annotation marker for a fixed-length list of numbers: ``Annotated[tuple, Vec(3)]``."""

    def __init__(self, n: int):
        self.n = n


class Positive:
    """Annotation marker: the number must be > 0."""


class NonNegative:
    """Annotation marker: the number must be >= 0."""


def read_toml(path: Path) -> dict:
    """Parse a TOML file, turning syntax errors into a ConfigError naming the file and line."""
    try:
        return tomllib.loads(Path(path).read_text())
    except FileNotFoundError as exc:
        raise ConfigError("file not found", file=str(path)) from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"not UTF-8 text: {exc}", file=str(path)) from exc
    except OSError as exc:
        raise ConfigError(f"cannot read: {exc.strerror or exc}", file=str(path)) from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML: {exc}", file=str(path)) from exc


def _describe(value) -> str:
    return f"{type(value).__name__} {value!r}"


# ------------------------------------------------------- Python arguments
def real_number(value, field: str, *, positive: bool = False, non_negative: bool = False) -> float:
    """A real-number argument as a float, or a ConfigError naming ``field``.

    Accepted: int, float and numpy's real scalars (``np.float32(0.01)``), finite.
    Refused: bool (``True`` is not 1.0 s), str, None, arrays, NaN and infinities.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ConfigError(f"expected a real number, found {_describe(value)}", field=field)
    x = float(value)
    if positive and not (math.isfinite(x) and x > 0):
        raise ConfigError(f"must be a positive finite number, found {value!r}", field=field)
    if non_negative and not (math.isfinite(x) and x >= 0):
        raise ConfigError(f"must be a finite number >= 0, found {value!r}", field=field)
    if not math.isfinite(x):
        raise ConfigError(f"expected a finite number, found {value!r}", field=field)
    return x


def real_array(value, shape: tuple[int, ...], field: str) -> np.ndarray:
    """An array argument of real numbers with the given shape (as floats), or a ConfigError
    naming ``field``: strings, booleans, None, ragged or non-numeric entries and non-finite
    values are refused."""
    if isinstance(value, (str, bytes)):
        raise ConfigError(f"expected numbers of shape {shape}, found {_describe(value)}", field=field)
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged nesting
        raise ConfigError(f"expected numbers of shape {shape}, found {value!r}", field=field) from exc
    if arr.dtype.kind not in "iuf":
        raise ConfigError(f"expected numbers of shape {shape}, found {value!r}", field=field)
    if arr.shape != shape:
        raise ConfigError(f"expected shape {shape}, found {arr.shape}", field=field)
    arr = arr.astype(float)
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"non-finite value in {arr.tolist()}", field=field)
    return arr


SAFE_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9_.-]{0,99}")
"""Names that become file, folder, MJCF or record entity names: letters, digits, ``_-.``,
no leading dot, at most 100 characters (no path separators, no NUL, nothing hidden)."""


def check_safe_name(value: str, *, file: str | None = None, field: str) -> None:
    """ConfigError unless ``value`` matches :data:`SAFE_NAME` (the message shows it, shortened)."""
    if not SAFE_NAME.fullmatch(value):
        shown = repr(value) if len(value) <= 60 else f"{value[:40]!r}... ({len(value)} characters)"
        raise ConfigError(f"found {shown}, expected 1 to 100 letters, digits, '_', '-' or '.' "
                          f"(not starting with '.')", file=file, field=field)


def load_typed(cls, table: Any, *, file: str, path: str = ""):
    """Check ``table`` against dataclass ``cls`` and build it (recursively)."""
    where = path or "(top level)"
    if not isinstance(table, dict):
        raise ConfigError(f"expected a table, found {_describe(table)}", file=file, field=where)
    hints = typing.get_type_hints(cls, include_extras=True)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = [k for k in table if k not in fields]
    if unknown:
        key = unknown[0]
        close = difflib.get_close_matches(key, list(fields), n=1)
        hint = f"; did you mean '{close[0]}'?" if close else f"; expected one of {sorted(fields)}"
        raise ConfigError(f"unknown field '{key}'{hint}", file=file, field=_join(path, key))
    values = {}
    for name, f in fields.items():
        sub = _join(path, name)
        if name not in table:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError("missing required field", file=file, field=sub)
            continue
        values[name] = _convert(hints[name], table[name], file=file, path=sub)
    try:
        return cls(**values)
    except ConfigError as exc:
        if exc.file is None:
            raise ConfigError(exc.message, file=file, field=_join(path, exc.field or "")) from exc
        raise


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path and key else path or key


def _convert(tp, value, *, file: str, path: str):
    origin = get_origin(tp)
    if origin is typing.Annotated:
        base, *marks = get_args(tp)
        for mark in marks:
            if isinstance(mark, Vec):
                return _vector(value, mark.n, file=file, path=path)
        out = _convert(base, value, file=file, path=path)
        for mark in marks:
            if isinstance(mark, Positive) and not out > 0:
                raise ConfigError(f"must be > 0, found {out!r}", file=file, field=path)
            if isinstance(mark, NonNegative) and not out >= 0:
                raise ConfigError(f"must be >= 0, found {out!r}", file=file, field=path)
        return out
    if origin in (typing.Union, types.UnionType):
        options = [a for a in get_args(tp) if a is not type(None)]
        if value is None and len(options) < len(get_args(tp)):
            return None
        errors = []
        for option in options:
            try:
                return _convert(option, value, file=file, path=path)
            except ConfigError as exc:
                errors.append(exc)
        raise errors[0]
    if origin is Literal:
        choices = get_args(tp)
        if value not in choices:
            raise ConfigError(f"found {value!r}, expected one of {list(choices)}", file=file, field=path)
        return value
    if origin in (tuple, list):
        (item_tp, *_rest) = get_args(tp)
        if not isinstance(value, list):
            raise ConfigError(f"expected an array, found {_describe(value)}", file=file, field=path)
        return tuple(_convert(item_tp, v, file=file, path=f"{path}[{i}]") for i, v in enumerate(value))
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"expected a table, found {_describe(value)}", file=file, field=path)
        return dict(value)
    if dataclasses.is_dataclass(tp):
        return load_typed(tp, value, file=file, path=path)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"expected a number, found {_describe(value)}", file=file, field=path)
        if not math.isfinite(value):
            raise ConfigError(f"expected a finite number, found {value!r}", file=file, field=path)
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"expected an integer, found {_describe(value)}", file=file, field=path)
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"expected true or false, found {_describe(value)}", file=file, field=path)
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"expected a string, found {_describe(value)}", file=file, field=path)
        return value
    if tp is Any:
        return value
    raise TypeError(f"unsupported annotation {tp!r} at {path}")


def _vector(value, n: int, *, file: str, path: str) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) != n:
        raise ConfigError(f"expected an array of {n} numbers, found {_describe(value)}", file=file, field=path)
    return tuple(_convert(float, v, file=file, path=f"{path}[{i}]") for i, v in enumerate(value))
