"""Building settings dataclasses from mappings (YAML, checkpoints) with one clear error for a bad key or value."""
from __future__ import annotations

from dataclasses import asdict, fields
from typing import Any, ClassVar, TypeVar

import yaml

from .errors import InputError

T = TypeVar("T")


def from_mapping(cls: type[T], data: dict[str, Any], what: str) -> T:
    """``cls(**data)``, refusing keys ``cls`` does not have (``unknown <what> settings: a, b``); a value its
    checks refuse is the same :class:`InputError` (what a user wrote in a preset or config, not a bug)."""
    known = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - known)
    if unknown:
        raise InputError(f"unknown {what} settings: {', '.join(unknown)}")
    try:
        return cls(**data)
    except InputError:
        raise
    except ValueError as exc:
        raise InputError(f"{what} settings: {exc}") from None


class Settings:
    """Mixin for a settings dataclass: ``from_dict`` (strict, :func:`from_mapping`) and ``to_dict``.
    ``SECTION`` names the settings in the error for unknown keys."""

    SECTION: ClassVar[str] = "settings"

    @classmethod
    def from_dict(cls, data: dict[str, Any]):
        return from_mapping(cls, data, cls.SECTION)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)  # type: ignore[call-overload]


def apply_settings(data: dict[str, Any], settings: list[str], option: str = "--set") -> dict[str, Any]:
    """``data`` with each ``KEY=VALUE`` of ``settings`` set (VALUE read as YAML; a dotted KEY such as
    ``data.refresh_every`` or ``lrcr.accumulate`` sets a key inside a mapping, creating it if absent)."""
    data = dict(data)
    for text in settings:
        key, sep, raw = text.partition("=")
        if not sep or not key.strip():
            raise InputError(f"{option} needs KEY=VALUE (a dotted KEY reaches into a mapping), not {text!r}")
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError as exc:
            raise InputError(f"{option} {text}: the value is not valid YAML: {exc}") from None
        *parents, leaf = key.strip().split(".")
        node = data
        for i, name in enumerate(parents):
            child = node.get(name)
            if child is None:
                child = {}
            elif not isinstance(child, dict):
                raise InputError(f"{option} {text}: {'.'.join(parents[:i + 1])} is {child!r}, not a mapping")
            node[name] = child = dict(child)
            node = child
        node[leaf] = value
    return data
