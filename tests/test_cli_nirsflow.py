"""The ``nirsflow qc`` and ``nirsflow preprocess`` commands, good and bad input."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from cli.nirsflow_cmd import main
from nirsflow.io import read_raw
from nirsflow.quality import qc_table

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_io_raw import nan_copy, single_wavelength_copy  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SMALL = "snirf/mnenirs_20220217_nirx_15_3_recording.snirf"
SATURATED = "nirx/nirsport1_15_3_recording_w_saturation"


def test_qc_prints_the_table(real_fnirs, capsys):
    assert main(["qc", str(real_fnirs / SATURATED)]) == 0
    out = capsys.readouterr().out
    expected = qc_table(read_raw(real_fnirs / SATURATED))
    for name in expected["channel"]:
        assert name in out
    assert "saturated 22.0% > 5%" in out
    assert f"kept {int(expected['kept'].sum())} of {len(expected)} pairs" in out


def test_qc_csv(real_fnirs, capsys, tmp_path):
    assert main(["qc", "--csv", str(real_fnirs / SATURATED)]) == 0
    (tmp_path / "qc.csv").write_text(capsys.readouterr().out)
    qc = pd.read_csv(tmp_path / "qc.csv", keep_default_na=False)
    expected = qc_table(read_raw(real_fnirs / SATURATED))
    assert list(qc["kept"]) == list(expected["kept"])


def test_preprocess_writes_outputs(real_fnirs, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["preprocess", str(real_fnirs / SATURATED), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [".nirsflow-output.json", "channels.tsv", "haemo.snirf", "qc.csv", "summary.json", "summary.txt"]
    )  # the output-policy marker (nirsflow.io.output) lets a later run recognise the folder
    printed = capsys.readouterr().out
    assert (out / "summary.txt").read_text() in printed
    assert "S5_D2" in printed and "saturated" in printed
    haemo = read_raw(out / "haemo.snirf")
    assert set(haemo.get_channel_types()) == {"hbo", "hbr"}


def test_preprocess_config_changes_screening(real_fnirs, tmp_path):
    config = tmp_path / "strict.toml"
    config.write_text("[quality]\nsci_threshold = 0.999\n")
    out = tmp_path / "out"
    assert main(["preprocess", str(real_fnirs / SATURATED), "--out", str(out), "--config", str(config)]) == 0
    qc = pd.read_csv(out / "qc.csv", keep_default_na=False)
    assert list(qc["kept"]) == list((qc["sci"] >= 0.999) & (qc["saturated_fraction"] <= 0.05))
    assert qc["kept"].sum() < len(qc) - 1


def _bad_inputs(real_fnirs: Path, tmp: Path) -> dict[str, tuple[list[str], Path]]:
    """name -> (extra arguments, the file the message must name)."""
    small = real_fnirs / SMALL
    truncated = tmp / "half.snirf"
    blob = small.read_bytes()
    truncated.write_bytes(blob[: len(blob) // 2])
    text = tmp / "notes.snirf"
    text.write_text("this is not HDF5\n")
    one_wl = tmp / "one_wavelength.snirf"
    single_wavelength_copy(small, one_wl)
    nans = tmp / "nans.snirf"
    nan_copy(small, nans)
    config = tmp / "typo.toml"
    config.write_text("[quality]\nsci_treshold = 0.6\n")
    return {
        "missing": ([str(tmp / "absent.snirf")], tmp / "absent.snirf"),
        "truncated": ([str(truncated)], truncated),
        "not_snirf": ([str(text)], text),
        "single_wavelength": ([str(one_wl)], one_wl),
        "nans": ([str(nans)], nans),
        "unknown_config_key": ([str(small), "--config", str(config)], config),
    }


BAD = ["missing", "truncated", "not_snirf", "single_wavelength", "nans", "unknown_config_key"]


@pytest.mark.parametrize("case", BAD)
@pytest.mark.parametrize("command", ["preprocess", "qc"])
def test_bad_input_one_line_exit_2_nothing_written(real_fnirs, tmp_path, capsys, case, command):
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    args, named = _bad_inputs(real_fnirs, inputs)[case]
    out = tmp_path / "out"
    argv = [command, *args] + (["--out", str(out)] if command == "preprocess" else [])
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("error: ")
    assert str(named) in lines[0]
    assert "Traceback" not in captured.err
    assert captured.out == ""
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["inputs"]


def test_console_script_bad_input_no_traceback(tmp_path):
    """The installed entry point, in a process of its own."""
    missing = tmp_path / "absent.snirf"
    proc = subprocess.run(
        [sys.executable, "-m", "cli.nirsflow_cmd", "preprocess", str(missing), "--out", str(tmp_path / "o")],
        capture_output=True, text=True, cwd=ROOT, env={**os.environ, "PYTHONWARNINGS": "ignore"},
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"error: {missing}: no such file or folder; check the path"
    ]
    assert not (tmp_path / "o").exists()


def test_missing_out_is_a_usage_error(real_fnirs, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["preprocess", str(real_fnirs / SMALL)])
    assert exc.value.code == 2
    assert "--out" in capsys.readouterr().err


def test_demo_recording_is_deterministic_and_preprocesses(tmp_path, capsys):
    """The README's main job: generate the demo recording, preprocess it."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_demo", ROOT / "scripts" / "make_demo_recording.py")
    make_demo = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make_demo)
    from _synthetic_session import synthetic_session

    a, b = tmp_path / "a.snirf", tmp_path / "b.snirf"
    assert make_demo.main([str(a)]) == 0
    assert make_demo.main([str(b)]) == 0
    assert a.read_bytes() == b.read_bytes()
    assert main(["preprocess", str(a), "--out", str(tmp_path / "out")]) == 0
    qc = pd.read_csv(tmp_path / "out" / "qc.csv", keep_default_na=False)
    _, truth = synthetic_session(**make_demo.DEMO, seed=0)
    assert sorted(qc.loc[~qc["kept"], "channel"]) == sorted(truth["poor"])
    assert sorted(qc.loc[qc["is_short"], "channel"]) == sorted(truth["short"])
    assert "kept: 14 of 16 pairs" in capsys.readouterr().out
