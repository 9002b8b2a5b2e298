import pytest

from gsl_mujoco.config import ConfigError, PlumeConfig, SensorConfig, check_obstacles


@pytest.mark.parametrize("kwargs, words", [
    ({"control_dt": -0.1}, ["control_dt", "-0.1", "(0, inf]"]),
    ({"grid": (64, 32, 2)}, ["grid[2]", "2", "[4, 1024]"]),
    ({"stability_class": "H"}, ["stability_class", "'H'", "'D'"]),
    ({"domain": (256.0, -1.0, 128.0)}, ["domain[1]", "-1.0"]),
    ({"sor_omega": 2.5}, ["sor_omega", "2.5", "(0, 2)"]),
])
def test_bad_plume_config_names_field_value_and_range(kwargs, words):
    with pytest.raises(ConfigError) as err:
        PlumeConfig(**kwargs)
    for w in words:
        assert w in str(err.value)


def test_source_outside_domain_and_covered_source_are_rejected():
    cfg = PlumeConfig()
    with pytest.raises(ConfigError, match=r"source\[0\] = 300"):
        cfg.check_source((300.0, 10.0, 5.0))
    with pytest.raises(ConfigError, match="covers the source"):
        check_obstacles([(100.0, 60.0, 5.0, 10.0)], cfg.domain, source=(104.0, 60.0, 5.0))
    check_obstacles([(100.0, 60.0, 5.0, 10.0)], cfg.domain, source=(130.0, 60.0, 5.0))


def test_derived_constants_follow_their_definitions():
    cfg = PlumeConfig()
    assert cfg.cell_size == (4.0, 4.0, 4.0)
    assert cfg.puff_mass == pytest.approx(5.0 * 0.2)
    assert cfg.langevin_intensity[0] ** 2 == pytest.approx(2 * 1.5)
    assert cfg.shear_exponent == 0.25
    assert SensorConfig().detection_threshold == pytest.approx(3e-4)
