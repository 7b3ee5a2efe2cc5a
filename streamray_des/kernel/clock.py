"""Clock domains: simulation time is an integer number of core clock cycles.

A `Clock` converts cycles to seconds/nanoseconds and back. Conversions into cycles round up
(a result is usable at the first clock edge at or after it is ready); arithmetic is exact
(`fractions.Fraction`), so 11 DRAM clocks of 1.25 ns map to exactly ceil(13.75 / 2) = 7
core cycles at 500 MHz, with no floating-point surprises.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

#: A cycle later than any simulation reaches ("never"; fits int64 for compiled code).
NEVER = 1 << 62


def _exact(value: float | int | str | Fraction) -> Fraction:
    """A decimal value as an exact fraction (1.25 -> 5/4, 750 -> 750, "1.333" -> 1333/1000)."""
    if isinstance(value, Fraction):
        return value
    if isinstance(value, int):
        return Fraction(value)
    return Fraction(str(value))


@dataclass(frozen=True)
class Clock:
    """A clock of `freq_mhz` megahertz; one cycle lasts 1000 / freq_mhz nanoseconds."""

    freq_mhz: float

    def __post_init__(self) -> None:
        if not isinstance(self.freq_mhz, int | float | Fraction) or isinstance(self.freq_mhz, bool):
            raise TypeError(f"Clock frequency must be a number of MHz, got {self.freq_mhz!r}")
        if not self.freq_mhz > 0 or not math.isfinite(self.freq_mhz):
            raise ValueError(f"Clock frequency must be positive and finite: {self.freq_mhz} MHz")

    @classmethod
    def from_period_ns(cls, period_ns: float) -> Clock:
        """The clock whose cycle lasts `period_ns` nanoseconds (DDR3-1600: tCK = 1.25 ns)."""
        if not period_ns > 0:
            raise ValueError(f"Clock period must be positive, got {period_ns} ns")
        return cls(Fraction(1000) / _exact(period_ns))  # type: ignore[arg-type]

    @property
    def _mhz(self) -> Fraction:
        return _exact(self.freq_mhz)

    @property
    def period_ns(self) -> float:
        """Length of one cycle in nanoseconds."""
        return float(Fraction(1000) / self._mhz)

    def cycles_to_ns(self, cycles: int | float) -> float:
        """Duration of `cycles` cycles in nanoseconds."""
        return float(_exact(cycles) * 1000 / self._mhz)

    def cycles_to_seconds(self, cycles: int | float) -> float:
        """Duration of `cycles` cycles in seconds."""
        return float(_exact(cycles) / (self._mhz * 1_000_000))

    def ns_to_cycles(self, ns: float) -> int:
        """Nanoseconds to whole cycles, rounded up to the next clock edge."""
        return math.ceil(_exact(ns) * self._mhz / 1000)

    def from_other_domain(self, other_cycles: int | float, other: Clock) -> int:
        """Cycles of clock `other` as whole cycles of this clock, rounded up.

        The one place where a block with its own clock (DRAM) enters core time: a DRAM
        latency of 11 tCK (1.25 ns) is 13.75 ns, which a 500 MHz core sees as 7 cycles.
        """
        return math.ceil(_exact(other_cycles) * self._mhz / other._mhz)

    def __str__(self) -> str:
        return f"{float(self._mhz):g} MHz"
