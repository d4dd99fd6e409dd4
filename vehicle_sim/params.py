"""The vehicle's parameter table: a small set of ArduPilot-named parameters with real effects.

Every parameter is a float (MAV_PARAM_TYPE_REAL32 on the wire, as ArduPilot sends them) with a
unit and an admissible range. The table is pure data plus validation; what a change *does* is
applied by :class:`vehicle_sim.node.VehicleNode` through the ``apply`` callable each spec carries.

Ranges may depend on other parameters (the loiter radius must stay above 1.2 x the minimum turn
radius at the cruise airspeed, the scenario's own rule), so each spec has a ``check`` callable
that returns an error text or ``None``. Read-only parameters (``SYSID_THISMAV``, the gimbal's
mechanical limits) have ``lo == hi`` and refuse any other value.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

PARAM_ID_LEN = 16  #: MAVLink param_id is char[16]


class ParamError(ValueError):
    """A parameter set was refused: unknown name, non-finite value or out of range."""


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name (<= 16 chars), unit, default, [lo, hi] range, description.

    ``apply(value)`` makes the change take effect; ``check(value)`` returns an error text for a
    value that the current state forbids beyond the static range (or None).
    """

    name: str
    unit: str
    default: float
    lo: float
    hi: float
    description: str
    apply: Callable[[float], None] | None = field(default=None, compare=False)
    check: Callable[[float], str | None] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if not 0 < len(self.name) <= PARAM_ID_LEN:
            raise ValueError(f"parameter name {self.name!r} must have 1..{PARAM_ID_LEN} characters")
        if not self.lo <= self.default <= self.hi:
            raise ValueError(f"{self.name}: default {self.default} outside [{self.lo}, {self.hi}]")

    @property
    def read_only(self) -> bool:
        return self.lo == self.hi


class ParamTable:
    """Ordered parameters (index = position, as PARAM_VALUE.param_index) and their values."""

    def __init__(self, specs: list[ParamSpec]) -> None:
        names = [s.name for s in specs]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate parameter names in {names}")
        self._specs = list(specs)
        self._index = {s.name: i for i, s in enumerate(specs)}
        self._values = [float(s.default) for s in specs]

    def __len__(self) -> int:
        return len(self._specs)

    @property
    def names(self) -> list[str]:
        return [s.name for s in self._specs]

    def index_of(self, name: str) -> int | None:
        return self._index.get(name)

    def spec(self, index: int) -> ParamSpec:
        return self._specs[index]

    def value(self, index: int) -> float:
        return self._values[index]

    def get(self, name: str) -> float:
        """Current value by name; KeyError if unknown."""
        return self._values[self._index[name]]

    def set(self, name: str, value: float) -> float:
        """Validate, apply and store a new value; returns it. Raises :class:`ParamError`."""
        index = self._index.get(name)
        if index is None:
            raise ParamError(f"unknown parameter {name!r}")
        spec = self._specs[index]
        try:
            value = float(value)
        except (TypeError, ValueError) as exc:
            raise ParamError(f"{name}: not a number: {value!r}") from exc
        if not math.isfinite(value):
            raise ParamError(f"{name}: value must be finite, got {value}")
        if spec.read_only:
            if value != spec.lo:
                raise ParamError(f"{name} is read-only ({spec.lo:g} {spec.unit})")
            return value
        if not spec.lo <= value <= spec.hi:
            raise ParamError(f"{name}: {value:g} {spec.unit} is outside [{spec.lo:g}, {spec.hi:g}]")
        if spec.check is not None:
            problem = spec.check(value)
            if problem is not None:
                raise ParamError(f"{name}: {problem}")
        if spec.apply is not None:
            spec.apply(value)
        self._values[index] = value
        return value

    def force(self, name: str, value: float) -> None:
        """Store a value without checks or effects (to mirror a change made another way)."""
        self._values[self._index[name]] = float(value)
