"""Config files, overrides and strict validation."""
import dataclasses
import typing

import pytest

from mjxgait.core import schema
from mjxgait.scenario import config
from mjxgait.core.schema_base import FrozenTable
from mjxgait.scenario.config import (DEFAULTS, OPEN_TABLES, SWEEPS_DIR, Config, ConfigError, load_config,
                                     parse_override, to_toml)

REQUIRED_CONFIGS = ("default", "single_joint", "joint6_walk", "muscle8_walk", "muscle8_fog",
                    "phase4_init", "balance")


def test_default_file_equals_embedded_default():
    assert load_config("default").to_dict() == DEFAULTS
    assert load_config(None).to_dict() == DEFAULTS
    assert load_config("default") == load_config(None)


@pytest.mark.parametrize("name", sorted(p.stem for p in SWEEPS_DIR.glob("*.toml")))
def test_every_shipped_config_validates(name):
    cfg = load_config(name)
    assert cfg.name == name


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
        node = getattr(node, part)
    assert node == v


def test_unknown_key_suggests():
    with pytest.raises(ConfigError, match="did you mean 'optimizer.population'"):
        load_config(None, ["optimizer.populaton=8"])
    with pytest.raises(ConfigError, match="unknown config key 'nonsense'"):
        load_config(None, ["nonsense=1"])


@pytest.mark.parametrize("given, nearest", [
    ("simm.push_duration_s=1", "'sim.push_duration_s'"),      # a misspelt section, the key right
    ("simm.duration_s=1", "'duration_s'"),                    # there is no sim.duration_s: the top-level key
    ("sim.duration_s=1", "'duration_s'"),                     # a key put in the wrong section
    ("optimiser.population=8", "'optimizer.population'"),
    ("optimizer.fidelity.stage_s=[1.0]", "'optimizer.fidelity.stages_s'"),
    ("duraton_s=1", "'duration_s'"),
    ("simm=1", "'sim'"),
])
def test_unknown_dotted_keys_suggest_the_nearest_full_key(given, nearest):
    with pytest.raises(ConfigError) as e:
        load_config(None, [given])
    msg = str(e.value)
    assert msg.startswith(f"--set {given}: unknown config key") and f"(did you mean {nearest}?)" in msg, msg
    assert "\n" not in msg


def test_a_key_with_no_near_name_lists_its_section(tmp_path):
    with pytest.raises(ConfigError) as e:
        load_config(None, ["sim.bogus=1"])
    assert "'sim' has: control_dt, record_dt" in str(e.value)
    f = tmp_path / "typo.toml"                    # the same in a file: the nearest key, file named
    f.write_text("[simm]\npush_duration_s = 0.1\n")
    with pytest.raises(ConfigError, match=r"typo.toml: unknown config key 'simm' \(did you mean 'sim.push_duration_s'\?\)"):
        load_config(f)
    from mjxgait.scenario.config import DEFAULTS, known_keys
    keys = known_keys()
    assert "duration_s" in keys and "sim.push_duration_s" in keys and "objective.weights" in keys
    assert not [k for k in keys if k.startswith("objective.weights.")]        # an open table is one key
    assert set(DEFAULTS) <= set(keys)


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


def _check_mirrors(cls, defaults: dict, prefix: str = ""):
    """The dataclass ``cls`` has exactly the keys of ``defaults``, each annotated with the
    type its default value has (lists as tuples, open tables as FrozenTable)."""
    hints = typing.get_type_hints(cls)
    assert [f.name for f in dataclasses.fields(cls)] == list(defaults), prefix or "top level"
    for k, ref in defaults.items():
        hint, dotted = hints[k], prefix + k
        if isinstance(ref, dict) and dotted not in OPEN_TABLES:
            _check_mirrors(hint, ref, dotted + ".")
        elif isinstance(ref, dict):
            assert hint is FrozenTable, dotted
        elif isinstance(ref, list):
            assert typing.get_origin(hint) is tuple, dotted
        else:
            assert hint is type(ref), dotted


def test_sections_mirror_the_defaults():
    _check_mirrors(Config, DEFAULTS)


def test_resolved_config_is_frozen_and_typed():
    cfg = load_config("human_walk")
    assert cfg.optimizer.fidelity.stages_s == (2.0, 5.0, 10.0) and isinstance(cfg.objective.speed_band, tuple)
    assert isinstance(cfg.duration_s, float) and isinstance(cfg.optimizer.population, int)
    assert cfg.controller.options == {"variant": "gh2010"}
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.duration_s = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.optimizer.population = 3
    with pytest.raises(TypeError):
        cfg.objective.weights["alive"] = 0.0
    nested = load_config("phase4_init").mlr.schedules["theta_mlr"]
    assert nested == ((0.0, 5.0), (1.4, 0.0))            # nested lists are tuples too
    hash(cfg)


def test_with_derives_a_validated_copy():
    cfg = load_config("muscle8_walk")
    short = cfg.with_(duration_s=1)
    assert short.duration_s == 1.0 and isinstance(short.duration_s, float) and cfg.duration_s == 10.0
    assert short.objective.skip_s == cfg.objective.skip_s        # not re-clamped (a derived copy)
    assert short.with_(duration_s=10.0) == cfg
    w = cfg.with_({"objective.weights.alive": 3.0, "optimizer.population": 8})
    assert w.objective.weights == {**cfg.objective.weights, "alive": 3.0} and w.optimizer.population == 8
    assert cfg.with_({"optimizer.fidelity.keep": [0.5]}).optimizer.fidelity.keep == (0.5,)
    with pytest.raises(ConfigError, match="did you mean 'optimizer.population'"):
        cfg.with_({"optimizer.populaton": 8})
    with pytest.raises(ConfigError, match="must be > 0"):
        cfg.with_(duration_s=0.0)
    with pytest.raises(ConfigError, match="objective.weights.alive must be a finite number"):
        cfg.with_({"objective.weights.alive": "x"})


def _write(d, name, text):
    (d / f"{name}.toml").write_text(text)
    return d / f"{name}.toml"


def test_extends_merges_over_the_parent(tmp_path):
    _write(tmp_path, "base", 'name = "base"\nduration_s = 4.0\n[sim]\ninit_speed = 0.5\n'
                             '[objective]\nweights = { alive = 1.0, xcorr = 2.0 }\nskip_s = 1.0\n')
    _write(tmp_path, "mid", 'extends = "base.toml"\n[sim]\nfall_height = 0.4\n[optimizer]\npopulation = 8\n')
    leaf = _write(tmp_path, "leaf", 'extends = "mid"\n[objective]\nweights = { distance = 0.1 }\n')
    cfg = load_config(leaf)
    assert cfg.name == "leaf"                                         # never inherited
    assert (cfg.duration_s, cfg.sim.init_speed, cfg.sim.fall_height) == (4.0, 0.5, 0.4)   # tables merge
    assert cfg.optimizer.population == 8 and cfg.objective.skip_s == 1.0
    assert cfg.objective.weights == {"distance": 0.1}                 # an open table is replaced
    assert cfg.sim.record_dt == DEFAULTS["sim"]["record_dt"]
    text = to_toml(cfg)
    assert "extends" not in text
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "config.toml").write_text(text)
    assert load_config(tmp_path / "run" / "config.toml") == cfg       # the run folder's copy is resolved


def test_extends_by_shipped_name_and_errors(tmp_path):
    child = _write(tmp_path, "child", 'extends = "muscle8_walk"\n[optimizer]\npopulation = 12\n')
    assert load_config(child) == load_config("muscle8_walk", ["optimizer.population=12"]).with_(name="child")
    _write(tmp_path, "a", 'extends = "b"\n')
    _write(tmp_path, "b", 'extends = "a.toml"\n')
    with pytest.raises(ConfigError, match="extends cycle"):
        load_config(tmp_path / "a.toml")
    with pytest.raises(ConfigError, match="extends cycle"):
        load_config(_write(tmp_path, "self", 'extends = "self"\n'))
    with pytest.raises(ConfigError, match="extends 'nowhere'.*config not found"):
        load_config(_write(tmp_path, "orphan", 'extends = "nowhere"\n'))
    with pytest.raises(ConfigError, match="extends must be a config name"):
        load_config(_write(tmp_path, "num", 'extends = 3\n'))
    _write(tmp_path, "badparent", '[optimizer]\npopulation = "many"\n')
    with pytest.raises(ConfigError, match="badparent.toml.*integer"):
        load_config(_write(tmp_path, "goodchild", 'extends = "badparent"\n'))


@pytest.mark.parametrize("name", sorted(p.stem for p in SWEEPS_DIR.glob("*.toml")
                                        if "extends" in p.read_text()))
def test_shipped_child_configs_state_only_what_differs(name):
    """A shipped file that extends a parent states only keys whose values differ from it."""
    import tomllib
    given = tomllib.loads((SWEEPS_DIR / f"{name}.toml").read_text())
    parent = load_config(given.pop("extends")).to_dict()
    given.pop("name", None)

    def check(table, ref, prefix):
        for k, v in table.items():
            if isinstance(v, dict) and f"{prefix}{k}" not in OPEN_TABLES:
                check(v, ref[k], f"{prefix}{k}.")
            else:
                assert v != ref[k], f"{name}: {prefix}{k} repeats its parent's value"
    check(given, parent, "")


def test_readme_key_table_is_the_generated_one():
    """The README's config-key table is :func:`mjxgait.core.schema.config_table` with the
    registries' choices (``config.RULES``; regenerate it after changing the schema)."""
    import re
    from pathlib import Path
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    m = re.search(r"<!-- config-keys:begin -->\n(.*?)\n<!-- config-keys:end -->", readme, re.S)
    assert m, "README: no <!-- config-keys:begin --> ... <!-- config-keys:end --> table"
    assert m.group(1) == schema.config_table(key_rules=config.RULES)
    assert len(m.group(1).splitlines()) == 2 + sum(1 for k in _dotted(DEFAULTS))


def _dotted(d: dict, prefix: str = ""):
    for k, v in d.items():
        if isinstance(v, dict) and f"{prefix}{k}" not in OPEN_TABLES:
            yield from _dotted(v, f"{prefix}{k}.")
        else:
            yield prefix + k


def test_every_key_is_documented_once_in_the_schema():
    """Each key's metadata has a one-line doc; the rules the loader applies are the schema's."""
    for k in _dotted(DEFAULTS):
        *tables, name = k.split(".")
        cls = schema.ConfigSchema
        for t in tables:
            cls = schema.meta_of(cls, t)["section"]
        doc = schema.meta_of(cls, name)["doc"]
        assert doc and "\n" not in doc, k
    assert DEFAULTS == schema.ConfigSchema().to_dict()


def test_harness_and_remat_keys():
    """harness.follow / attach_height and sim.remat / optimizer.refine_remat are config keys
    whose defaults are the values the rollout used before they were (com, 0.5 m, off, on)."""
    cfg = load_config(None)
    assert (cfg.harness.follow, cfg.harness.attach_height) == ("com", 0.5)
    assert cfg.sim.remat is False and cfg.optimizer.refine_remat is True
    assert isinstance(cfg.harness, schema.HarnessConfig)          # the rollout's own settings
    assert load_config(None, ["harness.follow=feet"]).harness.follow == "feet"
    with pytest.raises(ConfigError, match="harness.follow.*one of"):
        load_config(None, ["harness.follow=rail"])
    with pytest.raises(ConfigError, match="harness: harness.window_s must be"):
        load_config(None, ["harness.window_s=[2.0, 1.0]"])
    with pytest.raises(ConfigError, match="must be > 0"):
        load_config(None, ["harness.rest_length=0"])
