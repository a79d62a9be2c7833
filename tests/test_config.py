"""Config files, overrides and strict validation."""
import pytest

from mjxgait.scenario.config import DEFAULTS, SWEEPS_DIR, ConfigError, load_config, parse_override, to_toml

REQUIRED_CONFIGS = ("default", "single_joint", "joint6_walk", "muscle8_walk", "muscle8_fog",
                    "phase4_init", "balance")


def test_default_file_equals_embedded_default():
    assert load_config("default") == DEFAULTS
    assert load_config(None) == DEFAULTS


@pytest.mark.parametrize("name", sorted(p.stem for p in SWEEPS_DIR.glob("*.toml")))
def test_every_shipped_config_validates(name):
    cfg = load_config(name)
    assert cfg["name"] == name


def test_contract_configs_exist():
    for n in REQUIRED_CONFIGS:
        assert (SWEEPS_DIR / f"{n}.toml").is_file(), n


@pytest.mark.parametrize("key", ["seed=3", "duration_s=1.5", "harness.enabled=false", "mlr.sigma_s=40",
                                 "optimizer.population=64", "optimizer.generations=2"])
def test_contract_override_keys(key):
    k, v = parse_override(key)
    cfg = load_config("muscle8_walk", [key])
    node = cfg
    for part in k:
        node = node[part]
    assert node == v


def test_unknown_key_suggests():
    with pytest.raises(ConfigError, match="did you mean 'optimizer.population'"):
        load_config(None, ["optimizer.populaton=8"])
    with pytest.raises(ConfigError, match="unknown config key 'nonsense'"):
        load_config(None, ["nonsense=1"])


@pytest.mark.parametrize("bad, msg", [
    ("optimizer.population=1.5", "integer"), ("harness.enabled=3", "true/false"),
    ("duration_s=-1", "> 0"), ("controller.arch=cpg9", "one of"), ("duration_s=nan", "finite"),
    ("sim", "key=value"), ("sim=3", "table"),
])
def test_bad_values_rejected(bad, msg):
    with pytest.raises(ConfigError, match=msg):
        load_config(None, [bad])


def test_bad_file(tmp_path):
    p = tmp_path / "x.toml"
    p.write_text("[optimizer]\npopulation = 'many'\n")
    with pytest.raises(ConfigError, match="x.toml.*integer"):
        load_config(p)
    p.write_text("this is = = not toml")
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_config(p)
    with pytest.raises(ConfigError, match="config not found"):
        load_config(tmp_path / "missing.toml")


def test_resolved_config_round_trips(tmp_path):
    cfg = load_config("muscle8_fog", ["optimizer.population=12"])
    p = tmp_path / "config.toml"
    p.write_text(to_toml(cfg))
    assert load_config(p) == cfg
