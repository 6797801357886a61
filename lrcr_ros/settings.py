"""Building settings dataclasses from mappings (YAML, checkpoints) with one clear error for unknown keys."""
from __future__ import annotations

from dataclasses import asdict, fields
from typing import Any, ClassVar, TypeVar

T = TypeVar("T")


def from_mapping(cls: type[T], data: dict[str, Any], what: str) -> T:
    """``cls(**data)``, refusing keys ``cls`` does not have: ``unknown <what> settings: a, b``."""
    known = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"unknown {what} settings: {', '.join(unknown)}")
    return cls(**data)


class Settings:
    """Mixin for a settings dataclass: ``from_dict`` (strict, :func:`from_mapping`) and ``to_dict``.
    ``SECTION`` names the settings in the error for unknown keys."""

    SECTION: ClassVar[str] = "settings"

    @classmethod
    def from_dict(cls, data: dict[str, Any]):
        return from_mapping(cls, data, cls.SECTION)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)  # type: ignore[call-overload]
