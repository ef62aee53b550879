"""cosearch.config: one loader for the frozen config dataclasses, by their annotations."""

from dataclasses import dataclass, field

import pytest

from cosearch.config import ConfigError, between, build, check_fields
from cosearch.scenario import ScenarioError


@dataclass(frozen=True)
class Inner:
    rate: float = field(default=0.5, metadata=between(0.0, 1.0))

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class Outer:
    count: int
    name: str = "x"
    on: bool = False
    sizes: tuple[int, ...] = (1,)
    limit: float | None = field(default=None, metadata=between(lo=0.0, lo_open=True))
    inner: Inner = Inner()

    def __post_init__(self) -> None:
        check_fields(self)


def test_build_converts_by_annotation():
    got = build(Outer, {"count": 3, "sizes": [2, 4], "limit": 2, "inner": {"rate": 1}})
    assert got == Outer(3, sizes=(2, 4), limit=2.0, inner=Inner(1.0))
    assert isinstance(got.limit, float) and isinstance(got.inner.rate, float)
    assert build(Outer, {"count": 1, "limit": None}).limit is None


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"count": 1, "bogus": 2}, "unknown key cfg.bogus (allowed: ['count', 'inner'"),
        ({"count": True}, "cfg.count must be int, got True"),  # a bool is no count
        ({"count": 1.5}, "cfg.count must be int, got 1.5"),
        ({"count": 1, "on": "yes"}, "cfg.on must be true or false, got 'yes'"),
        ({"count": 1, "sizes": [1, True]}, "cfg.sizes must be a list of integers"),
        ({"count": 1, "limit": 0.0}, "cfg.limit must be a finite number > 0, got 0.0"),
        ({"count": 1, "limit": float("nan")}, "cfg.limit must be a finite number > 0, got nan"),
        ({"count": 1, "inner": {"rate": 2}}, "cfg.inner.rate must lie in [0, 1], got 2.0"),
        ({"count": 1, "inner": [1]}, "cfg.inner must be a mapping, got [1]"),
        ({}, "missing 1 required positional argument: 'count'"),
    ],
)
def test_build_names_the_key_and_what_was_expected(data, message):
    with pytest.raises(ConfigError) as info:
        build(Outer, data, lambda k: f"cfg.{k}")
    assert message in str(info.value)


def test_direct_construction_is_checked_and_scenario_errors_are_config_errors():
    with pytest.raises(ConfigError, match="rate must lie in"):
        Inner(rate=-0.1)
    assert issubclass(ScenarioError, ConfigError) and issubclass(ConfigError, ValueError)
