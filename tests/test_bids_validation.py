"""The study folder run-study writes passes the BIDS validators; its SNIRF passes the SNIRF validator.

One participant of ``studies/quick`` (its protocol, montage and physiology: a
~34-minute session) is simulated with a seeded stand-in for the closed-loop
trial simulator (the trial logs are not BIDS files: ``.bidsignore`` lists them),
then checked by

- the npm ``bids-validator`` (1.15, the release the npm registry serves; the
  legacy JavaScript validator, which knows fNIRS-BIDS: its JSON schema of
  ``_nirs.json`` and the NIRS file rules) — installed by ``scripts/bootstrap.sh``
  under ``.venv/npm``;
- the schema-based validator (``bids-validator-deno`` from PyPI, the BIDS
  schema's own reference validator, which also checks the REQUIRED fNIRS
  sidecar keys and files);
- the ``snirf`` package's ``validateSnirf`` (the SNIRF 1.1 specification).

The warnings left are listed in :data:`ALLOWED_WARNINGS` with the reason.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from sim.study import load_study, run_study
from sim.trial_metrics import TrialSummary

ROOT = Path(__file__).resolve().parents[1]
NPM_VALIDATOR = ROOT / ".venv" / "npm" / "node_modules" / ".bin" / "bids-validator"

ALLOWED_WARNINGS = {
    # a simulated dataset has no authors, licence, README, HED tags or source data
    "README_FILE_MISSING", "NO_AUTHORS", "TOO_FEW_AUTHORS", "JSON_KEY_RECOMMENDED",
    # RECOMMENDED sidecar keys a simulation has no value for (institution, device
    # serial number, head circumference, Cognitive Atlas ids, instructions, …)
    "SIDECAR_KEY_RECOMMENDED",
}


def _stand_in_trial(spec, *, config, out, progress=False):
    """A seeded stand-in for sim.trial.run_trial (the trial log is not a BIDS file)."""
    import numpy as np

    rng = np.random.default_rng(np.random.SeedSequence([spec.study_seed, spec.participant_index,
                                                        spec.run]))
    duration = round(20.0 + 8.0 * spec.delay_s + rng.uniform(0.0, 4.0), 3)
    from sim.trial_log_writer import TrialLogWriter

    route = {"centerline": [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]],
             "target": {"center": [1.0, 0.0, 0.0], "radius": 0.5}}
    t0 = int(round(spec.session_onset_s * 1e9))
    t1 = t0 + int(round(duration * 1e9))
    with TrialLogWriter(Path(out), trial={}, route=route) as w:  # a straight 1 m run
        w.sync(t0, "trial_start")
        for t, x in ((t0, 0.0), ((t0 + t1) // 2, 0.5), (t1, 1.0)):
            w.state(t, position=[x, 0.0, 0.0], orientation=[0, 0, 0, 1.0],
                    linear_velocity=[1.0 / duration, 0, 0], angular_velocity=[0, 0, 0],
                    in_collision=False, min_clearance=1.0)
        w.sync(t1, "target_reached")
    return TrialSummary(True, False, duration, duration, 0.1, 0.2, 0, 1, 10, 0.4)


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    cfg = load_study(ROOT / "studies" / "quick" / "study.toml")
    cfg = cfg.model_copy(update={"study": cfg.study.model_copy(update={"participants": 1})})
    out = tmp_path_factory.mktemp("quick") / "STUDY"
    run_study(cfg, out, trial_runner=_stand_in_trial)
    return out


def _schema_validator(folder: Path) -> list[dict]:
    exe = shutil.which("bids-validator-deno", path=str(ROOT / ".venv" / "bin"))
    if exe is None:
        pytest.skip("bids-validator-deno is not installed (pip install -e '.[test]')")
    res = subprocess.run([exe, str(folder), "--json"], capture_output=True, text=True,
                         timeout=120)
    return json.loads(res.stdout)["issues"]["issues"]


def test_npm_bids_validator_reports_no_error(study):
    if not NPM_VALIDATOR.exists():
        pytest.skip("npm bids-validator not installed (scripts/bootstrap.sh installs it)")
    res = subprocess.run([str(NPM_VALIDATOR), str(study), "--json"], capture_output=True,
                         text=True, timeout=120)
    report = json.loads(res.stdout)
    errors = [(i["key"], [f["file"]["relativePath"] for f in i["files"] if f.get("file")])
              for i in report["issues"]["errors"]]
    assert errors == [] and res.returncode == 0
    assert report["summary"]["modalities"] == ["NIRS"]
    assert {"nirs", "channels", "optodes", "coordsystem", "events"} <= set(
        report["summary"]["dataTypes"])
    warnings = {i["key"] for i in report["issues"]["warnings"]}
    assert warnings <= {"README_FILE_MISSING", "NO_AUTHORS"}, warnings


def test_schema_validator_reports_no_error(study):
    issues = _schema_validator(study)
    errors = [(i["code"], i.get("subCode"), i.get("location")) for i in issues
              if i["severity"] == "error"]
    assert errors == []
    warnings = {i["code"] for i in issues if i["severity"] == "warning"}
    assert warnings <= ALLOWED_WARNINGS, warnings - ALLOWED_WARNINGS


def test_schema_validator_catches_a_missing_nirs_sidecar(study, tmp_path):
    """The check can fail: without its _nirs.json the recording lacks REQUIRED keys."""
    broken = tmp_path / "STUDY"
    shutil.copytree(study, broken, ignore=shutil.ignore_patterns("*.mcap", "derivatives"))
    (broken / "sub-01" / "nirs" / "sub-01_task-teleop_nirs.json").unlink()
    codes = {(i["code"], i.get("subCode")) for i in _schema_validator(broken)
             if i["severity"] == "error"}
    assert ("SIDECAR_KEY_REQUIRED", "SamplingFrequency") in codes


def test_sidecars_describe_the_recording(study):
    import mne
    import pandas as pd

    nirs = study / "sub-01" / "nirs"
    raw = mne.io.read_raw_snirf(nirs / "sub-01_task-teleop_nirs.snirf", verbose="error")
    side = json.loads((nirs / "sub-01_task-teleop_nirs.json").read_text())
    assert side["SamplingFrequency"] == raw.info["sfreq"]
    assert side["NIRSChannelCount"] == len(raw.ch_names)
    ch = pd.read_csv(nirs / "sub-01_task-teleop_channels.tsv", sep="\t")
    assert list(ch["name"]) == raw.ch_names
    assert set(ch["wavelength_nominal"]) == {760, 850}
    opt = pd.read_csv(nirs / "sub-01_optodes.tsv", sep="\t")
    assert side["NIRSSourceOptodeCount"] == (opt["type"] == "source").sum() == ch.source.nunique()
    assert side["NIRSDetectorOptodeCount"] == (opt["type"] == "detector").sum() == \
        ch.detector.nunique()
    dist = mne.preprocessing.nirs.source_detector_distances(raw.info)
    assert side["ShortChannelCount"] == int((dist < 0.015).sum()) > 0


def test_snirf_passes_the_snirf_validator(study):
    snirf = pytest.importorskip("snirf")
    result = snirf.validateSnirf(str(study / "sub-01" / "nirs" / "sub-01_task-teleop_nirs.snirf"))
    problems = [(i.name, i.location) for i in result.issues if i.severity >= 2]
    assert result.is_valid() and problems == []
