"""The field check shared by the control configs."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from siamsa_core.errors import ConfigError


def require_finite_non_negative(config: Any) -> None:
    """Raise :class:`ConfigError` unless every field of the dataclass ``config`` is a finite
    number >= 0 (the configs then add their own stricter bounds)."""
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise ConfigError(f'{field.name} must be a finite non-negative number, got '
                              f'{value!r}')
