"""Direct force reflection: force and motion scaling, origin, validation."""

import pytest

from telerehab.config.master import ReflectionConfig
from telerehab.errors import ConfigError
from telerehab.teleoperator.reflection import ForceReflection


def test_unit_scaling_is_transparent() -> None:
    r = ForceReflection(ReflectionConfig())
    assert r.render_n(-4.5) == -4.5
    assert r.to_slave_position_m(0.12) == 0.12
    assert r.to_slave_velocity_m_s(-0.3) == -0.3
    assert r.to_master_position_m(0.12) == 0.12


def test_scales_and_origin() -> None:
    r = ForceReflection(ReflectionConfig(force_scale=0.5, position_scale=2.0), master_origin_m=0.1)
    assert r.render_n(-6.0) == pytest.approx(-3.0)  # same sign: the handle feels F_e
    assert r.to_slave_position_m(0.1) == 0.0
    assert r.to_slave_position_m(0.2) == pytest.approx(0.2)
    assert r.to_slave_velocity_m_s(0.05) == pytest.approx(0.1)
    for x_s in (-0.05, 0.0, 0.13, 0.25):
        assert r.to_slave_position_m(r.to_master_position_m(x_s)) == pytest.approx(x_s, abs=1e-15)
    r.reset(0.0)
    assert r.to_slave_position_m(0.1) == pytest.approx(0.2)


@pytest.mark.parametrize(
    "kwargs",
    [{"force_scale": 0.0}, {"force_scale": -1.0}, {"force_scale": 11.0},
     {"position_scale": 0.0}, {"position_scale": 0.05}, {"position_scale": float("inf")}],
)
def test_scaling_is_validated(kwargs: dict[str, float]) -> None:
    with pytest.raises(ConfigError, match=next(iter(kwargs))):
        ReflectionConfig(**kwargs)


def test_origin_must_be_finite() -> None:
    with pytest.raises(ConfigError, match="master_origin_m"):
        ForceReflection(ReflectionConfig(), master_origin_m=float("nan"))
