"""Configuration: the file equals the defaults; bad files name the field."""

import pytest

from liptrack.config import DEFAULT_CONFIG_FILE, Config, load_config
from liptrack.configload import ConfigError, load_toml


def test_config_file_is_the_defaults():
    assert load_toml(DEFAULT_CONFIG_FILE, Config) == Config()


@pytest.mark.parametrize(
    "text, field",
    [
        ("[sim]\nsubsteps = 'five'\n", "sim.substeps"),
        ("[sim]\nterain = 'flat'\n", "sim.terain"),
        ("[sim]\nterrain = 'lava'\n", "terrain"),
        ("[sim]\ndt = -1.0\n", "dt"),
        ("[controller.gains]\npoles = [-1.0, 2.0, -3.0]\n", "poles"),
        ("[controller.gains]\npoles = [-13.0, -3.0, 'omeg']\n", "poles"),
        ("[controller.gains]\nforce_method = 'stilts'\n", "force_method"),
        ("[controller.gains]\nk_c = nan\n", "controller.gains.k_c"),
        ("[network]\nendpoint = 'localhost'\n", "endpoint"),
        ("[dashboard]\nport = 0\n", "port"),
        ("[sim\n", "not valid TOML"),
        ("[sim.noise]\ngyro_bias_rad_s = [0.1]\n", "sim.noise.gyro_bias_rad_s"),
    ],
)
def test_bad_config_names_the_field(tmp_path, text, field):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_config(p)
    assert field in str(e.value)
    assert str(p) in str(e.value)


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "nope.toml")


def test_env_connect_adds_endpoints(monkeypatch):
    monkeypatch.setenv("LIPTRACK_CONNECT", "tcp/10.0.0.2:7447, tcp/10.0.0.3:7447")
    cfg = load_config(DEFAULT_CONFIG_FILE)
    assert cfg.network.connect == ("tcp/10.0.0.2:7447", "tcp/10.0.0.3:7447")
