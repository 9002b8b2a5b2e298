"""--set overrides of the onboard constants: typed, nested, validated, recorded."""
import pytest

from gsl_mujoco.autonomy import AutonomyConfig
from gsl_mujoco.config import ConfigError
from gsl_mujoco.config.overrides import apply_overrides, parse_overrides


def test_overrides_convert_to_each_fields_type_and_leave_the_rest():
    base = AutonomyConfig()
    cfg = apply_overrides(base, parse_overrides(["supervisor.d_sigma=30", "pf.particles=500",
                                                 "mle.nonnegative=false", "supervisor.pf_fusion=mle_valid",
                                                 "flight_band=5,50"]))
    assert cfg.supervisor.d_sigma == 30.0 and isinstance(cfg.supervisor.d_sigma, float)
    assert cfg.pf.particles == 500 and isinstance(cfg.pf.particles, int)
    assert cfg.mle.nonnegative is False
    assert cfg.supervisor.pf_fusion == "mle_valid"
    assert cfg.flight_band == (5.0, 50.0)
    assert cfg.supervisor.n_0 == base.supervisor.n_0 and cfg.kl == base.kl
    assert apply_overrides(base, {}) == base


@pytest.mark.parametrize("item, words", [
    ("supervisor.d_sigmaa=3", "SupervisorConfig has no field 'd_sigmaa'"),
    ("supervisor=3", "'supervisor' is a section"),
    ("v_max.x=3", "'v_max' is a value, not a section"),
    ("pf.particles=many", "expected a int like the default 2000"),
    ("mle.nonnegative=maybe", "expected a bool"),
    ("supervisor.d_sigma=-1", "d_sigma = -1.0 is outside the allowed range"),
    ("d_sigma", "must look like section.field=value"),
])
def test_bad_overrides_name_the_field_and_what_is_allowed(item, words):
    with pytest.raises(ConfigError, match=words.replace("(", r"\(").replace("[", r"\[")):
        apply_overrides(AutonomyConfig(), parse_overrides([item]))
