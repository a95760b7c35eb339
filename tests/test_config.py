"""Configuration: defaults are the paper's, unknown keys and bad values are one-line errors."""

from __future__ import annotations

import pytest

from nirsflow.config import AnalysisConfig, PreprocessConfig, config_hash, load_toml
from nirsflow.errors import UserError


def test_defaults_are_the_papers():
    cfg = AnalysisConfig()
    # paper IV-C: SCI < 0.5 excluded, FIR band-pass 0.04-0.15 Hz, wavelet artifact removal
    assert cfg.preprocess.quality.sci_threshold == 0.5
    assert (cfg.preprocess.filter.l_freq, cfg.preprocess.filter.h_freq) == (0.04, 0.15)
    assert cfg.preprocess.motion.method == "wavelet"


def test_load_toml_overrides_and_hash_changes(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[quality]\nsci_threshold = 0.7\n")
    cfg = load_toml(path, PreprocessConfig)
    assert cfg.quality.sci_threshold == 0.7
    assert config_hash(cfg) != config_hash(PreprocessConfig())
    assert config_hash(cfg) == config_hash(load_toml(path, PreprocessConfig))


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("[quality]\nsci_treshold = 0.7\n", "unknown key 'quality.sci_treshold'"),
        ("[quality]\nsci_threshold = 2.0\n", "'quality.sci_threshold'"),
        ("[quality\n", "not valid TOML"),
    ],
)
def test_bad_config_is_one_line_naming_the_file(tmp_path, text, expected):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(UserError) as info:
        load_toml(path, PreprocessConfig)
    line = info.value.one_line()
    assert "\n" not in line
    assert line.startswith(str(path))
    assert expected in line


def test_missing_config_file(tmp_path):
    with pytest.raises(UserError, match="config file not found"):
        load_toml(tmp_path / "nope.toml", PreprocessConfig)


def test_configuration_reference_page_is_current():
    import runpy
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    render = runpy.run_path(str(root / "scripts" / "dump_config_defaults.py"))["render"]
    page = (root / "docs" / "configuration.md").read_text(encoding="utf-8")
    assert page == render(), "docs/configuration.md is stale: run scripts/dump_config_defaults.py"
