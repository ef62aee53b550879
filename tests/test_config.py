"""cosearch.config: one loader for the frozen config dataclasses (by their annotations) and
the hand-shaped sections, in one wording."""

from dataclasses import dataclass, field

import pytest

from cosearch.config import ConfigError, Section, between, build, check_fields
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
    xy: tuple[float, float] = (0.0, 0.0)
    share: float = field(default=0.0, metadata=between(0.0, 1.0, hi_open=True))

    def __post_init__(self) -> None:
        check_fields(self)


def test_build_converts_by_annotation():
    data = {"count": 3, "sizes": [2, 4], "limit": 2, "inner": {"rate": 1}, "xy": [1, 2]}
    got = build(Outer, data)
    assert got == Outer(3, sizes=(2, 4), limit=2.0, inner=Inner(1.0), xy=(1.0, 2.0))
    assert isinstance(got.limit, float) and isinstance(got.inner.rate, float)
    assert build(Outer, {"count": 1, "limit": None}).limit is None


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"count": 1, "bogus": 2}, "unknown key cfg.bogus (allowed here: ['count', 'inner'"),
        ({"count": True}, "cfg.count must be an integer, got True"),  # a bool is no count
        ({"count": 1.5}, "cfg.count must be an integer, got 1.5"),
        ({"count": 1, "on": "yes"}, "cfg.on must be true or false, got 'yes'"),
        ({"count": 1, "sizes": [1, True]}, "cfg.sizes must be a list of integers"),
        ({"count": 1, "limit": 0.0}, "cfg.limit must be > 0.0, got 0.0"),
        ({"count": 1, "limit": float("nan")}, "cfg.limit must be finite, got nan"),
        ({"count": 1, "limit": "big"}, "cfg.limit must be a number, got 'big'"),
        ({"count": 1, "inner": {"rate": 2}}, "cfg.inner.rate must be <= 1.0, got 2.0"),
        ({"count": 1, "share": 1}, "cfg.share must be < 1.0, got 1.0"),
        ({"count": 1, "inner": [1]}, "cfg.inner must be a mapping, got [1]"),
        ({"count": 1, "xy": [1]}, "cfg.xy must be a list of 2 numbers, got [1]"),
        ({"count": 1, "xy": [1, float("inf")]}, "cfg.xy[1] must be finite, got inf"),
        ({}, "missing key cfg.count"),
        # found by the scenario fuzz: float() of an integer beyond every float overflowed
        ({"count": 1, "share": 10**400}, "cfg.share must be a number a float can hold"),
    ],
)
def test_build_names_the_key_and_what_was_expected(data, message):
    with pytest.raises(ConfigError) as info:
        build(Outer, data, lambda k: f"cfg.{k}")
    assert message in str(info.value)


def test_direct_construction_is_checked_and_scenario_errors_are_config_errors():
    with pytest.raises(ConfigError, match=r"rate must be >= 0\.0, got -0\.1"):
        Inner(rate=-0.1)
    assert issubclass(ScenarioError, ConfigError) and issubclass(ConfigError, ValueError)


class _Strict(ConfigError):
    pass


class _StrictSection(Section):
    error = _Strict


def test_a_section_reads_key_by_key_with_the_same_checks():
    s = _StrictSection({"n": 3, "w": 0.5, "v": [1, 2], "sub": {"rate": 0.2}, "extra": 1}, "top")
    assert s.integer("n", lo=1) == 3 and s.number("w", hi=1.0) == 0.5
    assert s.vector("v", 2) == (1.0, 2.0) and s.build("sub", Inner) == Inner(0.2)
    assert s.number("missing", 7.0) == 7.0
    with pytest.raises(_Strict, match=r"unknown key top\.extra \(allowed here: \['missing'"):
        s.done()
    with pytest.raises(_Strict, match=r"missing key top\.gone"):
        s.get("gone")
    with pytest.raises(_Strict, match=r"top\.n must be <= 2, got 3"):
        s.integer("n", hi=2)
    with pytest.raises(_Strict, match=r"top\.sub\.rate must be <= 1\.0, got 5\.0"):
        _StrictSection({"sub": {"rate": 5}}, "top").build("sub", Inner)
    with pytest.raises(_Strict, match=r"top must be a mapping, got \[1\]"):
        _StrictSection([1], "top")
