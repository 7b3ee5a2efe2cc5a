"""Statistics: declared counters, time-weighted levels and derived probes, by hierarchical name.

Every statistic has a dotted name (``filter_engine.lane3.busy_cycles``), a unit and a
description, and is declared once (a second declaration of the same name is an error). A
`StatsRegistry` holds one simulation's statistics and exports them, with the intervals that
blocks trace, as pandas DataFrames. Counters are always on; they are plain objects whose
``value`` a block may bump directly (``counter.value += 1``) on hot paths.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING

import pandas as pd

if TYPE_CHECKING:
    import simpy

    from streamray_des.kernel.trace import Timeline


class Counter:
    """A count of events or cycles; `value` is public so hot loops can add to it directly."""

    __slots__ = ("description", "name", "unit", "value")

    def __init__(self, name: str, unit: str, description: str) -> None:
        self.name = name
        self.unit = unit
        self.description = description
        self.value: int | float = 0

    def add(self, amount: int | float = 1) -> None:
        """Add `amount` (default 1) to the counter."""
        self.value += amount

    def __repr__(self) -> str:
        return f"Counter({self.name}={self.value} {self.unit})"


class Level:
    """A time-weighted level (occupancy, queue depth) integrated over simulated cycles.

    Exports two rows: ``<name>.mean`` (time-weighted mean since creation) and ``<name>.max``.
    """

    __slots__ = (
        "_area",
        "_env",
        "_last_change",
        "_start",
        "description",
        "max_value",
        "name",
        "unit",
        "value",
    )

    def __init__(
        self, env: simpy.Environment, name: str, unit: str, description: str, initial: float = 0
    ) -> None:
        self._env = env
        self.name = name
        self.unit = unit
        self.description = description
        self.value: float = initial
        self.max_value: float = initial
        self._start = env.now
        self._last_change = env.now
        self._area: float = 0.0

    def set(self, value: float) -> None:
        """Change the level to `value` at the current simulation time."""
        now = self._env.now
        self._area += self.value * (now - self._last_change)
        self._last_change = now
        self.value = value
        if value > self.max_value:
            self.max_value = value

    def add(self, delta: float) -> None:
        """Change the level by `delta` at the current simulation time."""
        self.set(self.value + delta)

    def integral(self, now: float | None = None) -> float:
        """Area under the level from creation to `now` (default: current time), unit x cycles."""
        end = self._env.now if now is None else now
        return self._area + self.value * (end - self._last_change)

    def mean(self, now: float | None = None) -> float:
        """Time-weighted mean from creation to `now` (the current value if no time has passed)."""
        end = self._env.now if now is None else now
        span = end - self._start
        return self.integral(end) / span if span > 0 else float(self.value)

    def __repr__(self) -> str:
        return f"Level({self.name}={self.value} {self.unit})"


class Probe:
    """A statistic computed when exported (e.g. a link's message count kept as a plain int)."""

    __slots__ = ("description", "function", "name", "unit")

    def __init__(
        self, name: str, unit: str, description: str, function: Callable[[], float]
    ) -> None:
        self.name = name
        self.unit = unit
        self.description = description
        self.function = function

    @property
    def value(self) -> float:
        return self.function()


Statistic = Counter | Level | Probe


class StatsRegistry:
    """All statistics and traced timelines of one simulation, by full dotted name."""

    def __init__(self, env: simpy.Environment) -> None:
        self.env = env
        self._stats: dict[str, Statistic] = {}
        self._timelines: list[Timeline] = []

    def scope(self, prefix: str) -> StatsScope:
        """A view that declares statistics under ``prefix.`` (``""`` for top-level names)."""
        return StatsScope(self, prefix)

    def _declare(self, stat: Statistic) -> None:
        if not stat.name or any(not part for part in stat.name.split(".")):
            raise ValueError(f"statistic name {stat.name!r} has an empty component")
        if not stat.unit:
            raise ValueError(f"statistic {stat.name!r} needs a unit")
        if not stat.description:
            raise ValueError(f"statistic {stat.name!r} needs a description")
        if stat.name in self._stats:
            raise ValueError(f"statistic {stat.name!r} is declared twice")
        self._stats[stat.name] = stat

    def _add_timeline(self, timeline: Timeline) -> None:
        self._timelines.append(timeline)

    @property
    def timelines(self) -> list[Timeline]:
        """Every block timeline, in creation order."""
        return list(self._timelines)

    def __getitem__(self, name: str) -> Statistic:
        try:
            return self._stats[name]
        except KeyError:
            raise KeyError(f"no statistic named {name!r}") from None

    def __contains__(self, name: object) -> bool:
        return name in self._stats

    def __iter__(self) -> Iterator[Statistic]:
        return iter(self._stats.values())

    def value(self, name: str) -> float:
        """Current value of a counter or probe, or the time-weighted mean of a level."""
        stat = self[name]
        return stat.mean() if isinstance(stat, Level) else stat.value

    def rows(self, now: float | None = None) -> list[tuple[str, float, str, str]]:
        """(name, value, unit, description) for every statistic; a level gives .mean and .max."""
        out: list[tuple[str, float, str, str]] = []
        for stat in self._stats.values():
            if isinstance(stat, Level):
                out.append((f"{stat.name}.mean", stat.mean(now), stat.unit, stat.description))
                out.append((f"{stat.name}.max", stat.max_value, stat.unit, stat.description))
            else:
                out.append((stat.name, stat.value, stat.unit, stat.description))
        return out

    def to_dict(self, now: float | None = None) -> dict[str, float]:
        """{name: value} for every exported row (for JSON)."""
        return {name: value for name, value, _unit, _desc in self.rows(now)}

    def counters_frame(self, now: float | None = None) -> pd.DataFrame:
        """DataFrame with columns name, value, unit, description (levels as .mean/.max rows)."""
        return pd.DataFrame(self.rows(now), columns=["name", "value", "unit", "description"])

    def intervals_frame(self) -> pd.DataFrame:
        """DataFrame with columns block, start, end, state (cycles) from traced timelines."""
        records = [
            (timeline.block_name, start, end, str(cause))
            for timeline in self._timelines
            for start, end, cause in timeline.intervals
        ]
        frame = pd.DataFrame(records, columns=["block", "start", "end", "state"])
        return frame.astype({"start": "int64", "end": "int64"})


class StatsScope:
    """Declares statistics under one block's dotted prefix."""

    __slots__ = ("prefix", "registry")

    def __init__(self, registry: StatsRegistry, prefix: str) -> None:
        self.registry = registry
        self.prefix = prefix

    def full_name(self, name: str) -> str:
        return f"{self.prefix}.{name}" if self.prefix else name

    def counter(self, name: str, unit: str, description: str) -> Counter:
        """Declare a counter ``<prefix>.<name>``, starting at 0."""
        counter = Counter(self.full_name(name), unit, description)
        self.registry._declare(counter)
        return counter

    def level(self, name: str, unit: str, description: str, initial: float = 0) -> Level:
        """Declare a time-weighted level ``<prefix>.<name>`` (exported as .mean and .max)."""
        level = Level(self.registry.env, self.full_name(name), unit, description, initial)
        self.registry._declare(level)
        return level

    def probe(self, name: str, unit: str, description: str, function: Callable[[], float]) -> Probe:
        """Declare a statistic ``<prefix>.<name>`` whose value `function()` gives at export."""
        probe = Probe(self.full_name(name), unit, description, function)
        self.registry._declare(probe)
        return probe

    def scope(self, name: str) -> StatsScope:
        """A nested scope ``<prefix>.<name>``."""
        return StatsScope(self.registry, self.full_name(name))
