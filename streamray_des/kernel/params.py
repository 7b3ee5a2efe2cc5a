"""Declared, documented, validated parameters: the base of every block's frozen config.

A block's config is a frozen dataclass deriving from `Config`, each field declared with
`param(default, unit, why, ...)` (gem5 refuses a Param without a description; so do we)::

    @dataclass(frozen=True)
    class BankConfig(Config):
        access_cycles: int = param(2, "cycles", "Table 2: 2-cycle buffer access", min=1)
        ports: int = param(1, "ports", "Section 3: single-ported banks", choices=(1, 2))

        def validate(self) -> None:        # optional cross-field checks
            ...                             # raise ConfigError(None, "field", "reason")

Construction type-checks every field against its annotation, applies `min`/`max`/`choices`/
`check` (every float must be finite, and a number without its own `max` gets its unit's
ceiling, `default_ceiling`), then calls `validate()`. Errors are `ConfigError` (a
`BadInputError`), so the command line reports them on one line naming the file and the
dotted key. `merge_mapping` overlays a
(TOML) mapping, rejecting unknown keys; `apply_overrides` applies ``key=value`` strings
(``--set``); `to_dict` and `describe` list every parameter.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TypeVar, Union

from streamray_des.kernel.errors import BadInputError

C = TypeVar("C", bound="Config")


class ConfigError(BadInputError):
    """A configuration value is unknown, of the wrong type, or out of range."""


def param(
    default: Any,
    unit: str,
    why: str,
    *,
    min: float | None = None,
    max: float | None = None,
    choices: Iterable[Any] | None = None,
    check: Callable[[Any], str | None] | None = None,
    max_why: str | None = None,
) -> Any:
    """A config field with its unit, the one-line reason for its default, and its checks.

    min/max: inclusive bounds (for numbers; None values skip them). A number without `max`
    gets the default ceiling of its unit (`default_ceiling`); every float must be finite.
    max_why: the reason for `max`, quoted in the error when a value passes it.
    choices: the allowed values (a `Literal` annotation gives the same check for free).
    check: a function returning None if the value is fine, else the reason it is not.
    """
    if not unit or not why:
        raise TypeError("param() needs a unit and a reason (why) for its default")
    metadata = {
        "unit": unit,
        "why": why,
        "min": min,
        "max": max,
        "choices": None if choices is None else tuple(choices),
        "check": check,
        "max_why": max_why,
    }
    if isinstance(default, list | dict | set):
        raise TypeError("param() defaults must be immutable (use a tuple)")
    return field(default=default, metadata=metadata)


def section_doc(why: str) -> dict[str, str]:
    """Metadata for a nested config field (a block's config inside `ArchConfig`)::

    ray_buffer: RayBufferConfig = field(
        default_factory=RayBufferConfig, metadata=section_doc("two banked ray buffers")
    )
    """
    return {"unit": "section", "why": why}


# --------------------------------------------------------------------------- type handling
_HINTS: dict[type, dict[str, Any]] = {}


def _hints(cls: type) -> dict[str, Any]:
    hints = _HINTS.get(cls)
    if hints is None:
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            if "unit" not in f.metadata or "why" not in f.metadata:
                raise TypeError(
                    f"{cls.__name__}.{f.name} must be declared with param(default, unit, why) "
                    "or field(default_factory=ConfigType, metadata=section_doc(why))"
                )
        _HINTS[cls] = hints
    return hints


def _is_config_type(hint: Any) -> bool:
    return isinstance(hint, type) and issubclass(hint, Config)


def _describe_type(hint: Any) -> str:
    origin = typing.get_origin(hint)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(hint))
    if origin in (Union, types.UnionType):
        return " or ".join(_describe_type(a) for a in typing.get_args(hint))
    if origin is tuple:
        return f"a list of {_describe_type(typing.get_args(hint)[0])}"
    if hint is type(None):
        return "none"
    return {int: "an integer", float: "a number", str: "a string", bool: "true or false"}.get(
        hint, getattr(hint, "__name__", str(hint))
    )


class _MismatchError(Exception):
    pass


def _coerce(value: Any, hint: Any) -> Any:
    """`value` as type `hint` (ints widen to floats, lists to tuples), or raise _MismatchError."""
    origin = typing.get_origin(hint)
    if origin is Literal:
        for choice in typing.get_args(hint):
            if value == choice and type(value) is type(choice):
                return value
        raise _MismatchError
    if origin in (Union, types.UnionType):
        for option in typing.get_args(hint):
            try:
                return _coerce(value, option)
            except _MismatchError:
                continue
        raise _MismatchError
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise _MismatchError
        args = typing.get_args(hint)
        return tuple(_coerce(v, args[0]) for v in value)
    if hint is type(None):
        if value is None:
            return None
        raise _MismatchError
    if hint is bool:
        if isinstance(value, bool):
            return value
        raise _MismatchError
    if hint is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise _MismatchError
    if hint is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        raise _MismatchError
    if hint is str:
        if isinstance(value, str):
            return value
        raise _MismatchError
    if isinstance(hint, type) and isinstance(value, hint):
        return value
    raise _MismatchError


def _parse_text(text: str, hint: Any) -> Any:
    """A command-line string as type `hint`, or raise _MismatchError."""
    origin = typing.get_origin(hint)
    stripped = text.strip()
    if origin is Literal:
        for choice in typing.get_args(hint):
            if stripped == str(choice):
                return choice
        raise _MismatchError
    if origin in (Union, types.UnionType):
        options = typing.get_args(hint)
        if type(None) in options and stripped.lower() in ("none", "null", "auto"):
            return None
        for option in options:
            if option is type(None):
                continue
            try:
                return _parse_text(text, option)
            except _MismatchError:
                continue
        raise _MismatchError
    if origin is tuple:
        args = typing.get_args(hint)
        return tuple(_parse_text(part, args[0]) for part in stripped.split(",") if part.strip())
    if hint is bool:
        lowered = stripped.lower()
        if lowered in ("true", "yes", "on", "1"):
            return True
        if lowered in ("false", "no", "off", "0"):
            return False
        raise _MismatchError
    if hint is int:
        try:
            return int(stripped)
        except ValueError:
            raise _MismatchError from None
    if hint is float:
        try:
            return float(stripped)
        except ValueError:
            raise _MismatchError from None
    if hint is str:
        return stripped
    raise _MismatchError


# --------------------------------------------------------------------------- the base class
@dataclass(frozen=True)
class Config:
    """Base of every frozen, validated config dataclass (see the module docstring)."""

    def __post_init__(self) -> None:
        hints = _hints(type(self))
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            hint = hints[f.name]
            try:
                coerced = _coerce(value, hint)
            except _MismatchError:
                raise ConfigError(
                    None, f.name, f"must be {_describe_type(hint)}, got {value!r}"
                ) from None
            if coerced is not value:
                object.__setattr__(self, f.name, coerced)
            _check_bounds(f, coerced)
        self.validate()

    def validate(self) -> None:
        """Cross-field checks; override and raise `ConfigError(None, field, reason)`."""

    def to_dict(self) -> dict[str, Any]:
        """Every parameter as a nested dict of plain values (tuples become lists), for JSON."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, Config):
                out[f.name] = value.to_dict()
            elif isinstance(value, tuple):
                out[f.name] = list(value)
            else:
                out[f.name] = value
        return out

    def replace(self: C, **changes: Any) -> C:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


#: Longest latency or overhead in core cycles: 1000 is 100x the paper's slowest unit
#: (8 cycles) and keeps a group's bookings within the fast model's 8192-cycle bank ring
#: (`components.fast_pricing.BANK_RING_SLOTS`); beyond it the fast path cannot run.
CYCLES_CEILING = 1000
#: Longest DRAM timing in DRAM clocks (tCK): 10^6 tCK is 1.25 ms at DDR3-1600, 100x the
#: refresh interval tREFI (7800), the longest timing any DRAM standard has.
TCK_CEILING = 10**6
#: No other parameter of a modelled chip reaches 10^9 of its unit (bytes, KB, lanes, mA, pJ,
#: mm^2), and below it a product of two parameters stays inside a 64-bit integer.
PARAMETER_CEILING = 10**9


def default_ceiling(unit: str) -> tuple[int, str]:
    """(the largest value, the reason) for a number of `unit` declared without a `max`."""
    if unit == "cycles":
        return CYCLES_CEILING, "100x the slowest unit; the fast model books 8192 cycles ahead"
    if unit == "tCK":
        return TCK_CEILING, "1.25 ms at DDR3-1600, 100x the refresh interval"
    return PARAMETER_CEILING, "no modelled chip reaches 10^9 of this unit"


def _check_bounds(f: dataclasses.Field[Any], value: Any) -> None:
    meta = f.metadata
    if value is None or isinstance(value, Config):
        return
    low, high, choices, check = (
        meta.get("min"),
        meta.get("max"),
        meta.get("choices"),
        meta.get("check"),
    )
    number = isinstance(value, int | float) and not isinstance(value, bool)
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(None, f.name, f"must be a finite number of {meta['unit']}, got {value!r}")
    if low is not None and value < low:
        raise ConfigError(None, f.name, f"must be >= {low} {meta['unit']}, got {value!r}")
    why = meta.get("max_why")
    if high is None and number and choices is None:
        high, why = default_ceiling(meta["unit"])
    if high is not None and value > high:
        reason = f" ({why})" if why else ""
        raise ConfigError(
            None, f.name, f"must be <= {high:,} {meta['unit']}{reason}, got {value!r}"
        )
    if choices is not None and value not in choices:
        shown = ", ".join(repr(c) for c in choices)
        raise ConfigError(None, f.name, f"must be one of {shown}, got {value!r}")
    if check is not None:
        reason = check(value)
        if reason:
            raise ConfigError(None, f.name, f"{reason}, got {value!r}")


# --------------------------------------------------------------------------- documentation
@dataclass(frozen=True)
class ParamDoc:
    """One parameter: dotted name, value, unit and the reason for its default."""

    name: str
    value: Any
    unit: str
    why: str
    default: Any


def describe(config: Config, prefix: str = "") -> list[ParamDoc]:
    """Every leaf parameter of `config` (recursively), in declaration order."""
    docs: list[ParamDoc] = []
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        name = f"{prefix}{f.name}"
        if isinstance(value, Config):
            docs.extend(describe(value, f"{name}."))
        else:
            default = f.default if f.default is not dataclasses.MISSING else None
            docs.append(ParamDoc(name, value, f.metadata["unit"], f.metadata["why"], default))
    return docs


# --------------------------------------------------------------------------- loading
def _field_map(cls: type) -> dict[str, dataclasses.Field[Any]]:
    return {f.name: f for f in dataclasses.fields(cls)}


def merge_mapping(base: C, data: Mapping[str, Any], source: str | Path, prefix: str = "") -> C:
    """`base` with the values in `data` (nested tables for sections); unknown keys are errors.

    Every error is a `ConfigError` naming `source` and the dotted key.
    """
    cls = type(base)
    fields_by_name = _field_map(cls)
    hints = _hints(cls)
    changes: dict[str, Any] = {}
    for key, value in data.items():
        dotted = f"{prefix}{key}"
        if key not in fields_by_name:
            known = ", ".join(sorted(fields_by_name))
            raise ConfigError(source, dotted, f"unknown key (known keys here: {known})")
        hint = hints[key]
        if _is_config_type(hint):
            if not isinstance(value, Mapping):
                raise ConfigError(source, dotted, "is a section: give a table of its keys")
            changes[key] = merge_mapping(getattr(base, key), value, source, f"{dotted}.")
            continue
        try:
            changes[key] = _coerce(value, hint)
        except _MismatchError:
            raise ConfigError(
                source, dotted, f"must be {_describe_type(hint)}, got {value!r}"
            ) from None
    try:
        return dataclasses.replace(base, **changes)
    except BadInputError as error:
        field_name = f"{prefix}{error.field}" if error.field else prefix.rstrip(".") or None
        raise ConfigError(source, field_name, error.reason) from None


def read_toml(path: str | Path) -> dict[str, Any]:
    """The tables of a TOML file; unreadable or malformed files are `ConfigError`s."""
    try:
        with open(path, "rb") as handle:
            return tomllib.load(handle)
    except OSError as error:
        raise ConfigError(path, None, f"cannot read: {error.strerror or error}") from None
    except UnicodeDecodeError as error:
        raise ConfigError(
            path, None, f"not UTF-8 text (byte 0x{error.object[error.start]:02x} at offset "
            f"{error.start})",
        ) from None  # fmt: skip
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(path, None, f"not valid TOML: {error}") from None


def parse_assignment(text: str, source: str = "--set") -> tuple[str, str]:
    """``"key=value"`` as (key, value text)."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise ConfigError(source, text, "expected key=value")
    return key.strip(), value


def resolve_dotted(config: Config, dotted: str, source: str = "--set") -> Any:
    """The annotation of the leaf parameter `dotted` (e.g. ``core.simd_width``)."""
    cls: type = type(config)
    parts = dotted.split(".")
    for depth, part in enumerate(parts):
        fields_by_name = _field_map(cls)
        if part not in fields_by_name:
            where = ".".join(parts[:depth]) or "the top level"
            known = ", ".join(sorted(fields_by_name))
            raise ConfigError(source, dotted, f"unknown parameter (known keys in {where}: {known})")
        hint = _hints(cls)[part]
        if depth == len(parts) - 1:
            if _is_config_type(hint):
                raise ConfigError(source, dotted, "is a section: set one of its keys")
            return hint
        if not _is_config_type(hint):
            raise ConfigError(source, dotted, f"'{part}' is a parameter, not a section")
        cls = hint
    raise ConfigError(source, dotted, "empty parameter name")  # pragma: no cover


def apply_overrides(
    config: C,
    assignments: Iterable[str],
    aliases: Mapping[str, str] | None = None,
    source: str = "--set",
) -> C:
    """`config` with ``key=value`` assignments applied in order (dotted names or aliases).

    Values are parsed by the parameter's type: integers, numbers, true/false, strings, the
    choices of a Literal, ``none`` for optional parameters, comma-separated lists for tuples.
    """
    for text in assignments:
        key, value_text = parse_assignment(text, source)
        dotted = (aliases or {}).get(key, key)
        hint = resolve_dotted(config, dotted, source)
        try:
            value = _parse_text(value_text, hint)
        except _MismatchError:
            raise ConfigError(
                source, key, f"must be {_describe_type(hint)}, got {value_text!r}"
            ) from None
        nested: dict[str, Any] = {}
        cursor = nested
        parts = dotted.split(".")
        for part in parts[:-1]:
            cursor = cursor.setdefault(part, {})
        cursor[parts[-1]] = value
        try:
            config = merge_mapping(config, nested, source)
        except ConfigError as error:
            if error.field == dotted and key != dotted:  # name it as the user typed it
                raise ConfigError(source, key, error.reason) from None
            if error.field is not None and error.field != dotted:  # a rule across fields
                raise ConfigError(
                    source, key, f"{error.reason} (a rule on {error.field})"
                ) from None
            raise
    return config
