"""Study-folder discovery (DESIGN.md, "The data a study leaves")."""

from __future__ import annotations

import logging

import pytest

from nirsflow.errors import UserError
from nirsflow.io.study_folder import discover_study, parse_condition

ROIS = '[rois]\nAPFC = ["S1_D1", "S2_D1"]\nLDLPFC = ["S3_D2"]\n'
EVENTS = (
    "onset\tduration\ttrial_type\trun\n"
    "0.0\t30.0\tbaseline\tn/a\n"
    "40.0\t90.0\texocentric/0.5\t1\n"
    "200.0\t120.0\thaptic/0\t2\n"
    "330.0\t60.0\trest\tn/a\n"
)


def _study(root, subs=("sub-02", "sub-01"), events=EVENTS, runs=(1, 2), rois=ROIS):
    root.mkdir(exist_ok=True)
    if rois is not None:
        (root / "rois.toml").write_text(rois)
    for sub in subs:
        (root / sub / "nirs").mkdir(parents=True)
        (root / sub / "beh").mkdir()
        (root / sub / "nirs" / f"{sub}_task-teleop_nirs.snirf").write_bytes(b"")
        (root / sub / "nirs" / f"{sub}_task-teleop_events.tsv").write_text(events)
        for r in runs:
            (root / sub / "beh" / f"{sub}_task-teleop_run-{r:02d}_beh.mcap").write_bytes(b"")
    return root


def test_discovers_the_layout(tmp_path):
    study = discover_study(_study(tmp_path / "S"))
    assert [p.id for p in study.participants] == ["sub-01", "sub-02"]
    p = study.participants[0]
    assert p.snirf.name == "sub-01_task-teleop_nirs.snirf"
    assert sorted(p.logs) == [1, 2] and p.logs[2].name.endswith("run-02_beh.mcap")
    ev = p.events
    assert list(ev.trial_type) == ["exocentric/0.5", "haptic/0"]  # baseline, rest dropped
    assert list(ev.modality) == ["exocentric", "haptic"]
    assert list(ev.delay) == [0.5, 0.0]
    assert list(ev.run) == [1, 2]
    assert list(ev.onset) == [40.0, 200.0] and list(ev.duration) == [90.0, 120.0]
    assert study.roi_map == {"APFC": ["S1_D1", "S2_D1"], "LDLPFC": ["S3_D2"]}


def test_no_participants_is_user_error(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(UserError, match="no participants"):
        discover_study(tmp_path / "empty")
    with pytest.raises(UserError, match="not found"):
        discover_study(tmp_path / "missing")


def test_unknown_condition_is_user_error(tmp_path):
    bad = EVENTS.replace("haptic/0", "telepathic/0")
    with pytest.raises(UserError, match="unknown condition 'telepathic/0'"):
        discover_study(_study(tmp_path / "S", events=bad))


def test_missing_and_extra_logs_warn(tmp_path, caplog):
    root = _study(tmp_path / "S", subs=("sub-01",), runs=(1, 7))
    with caplog.at_level(logging.WARNING):
        study = discover_study(root)
    assert sorted(study.participants[0].logs) == [1]
    assert "no trial log for run(s) 2" in caplog.text
    assert "run(s) 7 not in the events file" in caplog.text


def test_roi_map(tmp_path):
    root = _study(tmp_path / "S", rois=None)
    with pytest.raises(UserError, match="ROI map not found"):
        discover_study(root)
    other = tmp_path / "mine.toml"
    other.write_text('[rois]\nRDLPFC = ["S4_D4"]\n')
    assert discover_study(root, roi_map=other).roi_map == {"RDLPFC": ["S4_D4"]}
    other.write_text('[rois]\nRDLPFC = ["left side"]\n')
    with pytest.raises(UserError, match="not a source-detector pair"):
        discover_study(root, roi_map=other)


def test_two_recordings_is_user_error(tmp_path):
    root = _study(tmp_path / "S", subs=("sub-01",))
    (root / "sub-01" / "nirs" / "other.snirf").write_bytes(b"")
    with pytest.raises(UserError, match="expected one SNIRF"):
        discover_study(root)


@pytest.mark.parametrize("tt, expected", [("exocentric/0.5", ("exocentric", 0.5)),
                                          ("haptic/1", ("haptic", 1.0)),
                                          ("egocentric/0.20", ("egocentric", 0.2))])
def test_parse_condition(tt, expected):
    assert parse_condition(tt) == expected


@pytest.mark.parametrize("tt", ["exocentric", "visual/0.5", "haptic/fast", "haptic/-1"])
def test_parse_condition_rejects(tt):
    with pytest.raises(ValueError, match="unknown condition"):
        parse_condition(tt)


def test_trial_type_grammar_follows_the_design():
    from nirsflow.config import DesignConfig

    two = DesignConfig.model_validate({"factors": [
        {"name": "display", "levels": ["monitor", "headset"]},
        {"name": "load", "levels": [1, 2, 3], "unit": "items"}]})
    assert parse_condition("headset/2", two) == ("headset", 2.0)
    assert parse_condition("monitor/3.00", two) == ("monitor", 3.0)  # numbers match by value
    assert two.trial_type(("headset", 2.0)) == "headset/2" and two.grammar == "DISPLAY/LOAD"
    one = DesignConfig.model_validate({"factors": [{"name": "cue", "levels": ["none", "tone"]}]})
    assert parse_condition("tone", one) == ("tone",)
    for bad, why in (("headset/4", "load '4' is not a level"), ("headset", "expected DISPLAY/LOAD"),
                     ("goggles/1", "display 'goggles' is not a level"),
                     ("headset/2/1", "expected DISPLAY/LOAD")):
        with pytest.raises(ValueError, match=why):
            parse_condition(bad, two)
    with pytest.raises(ValueError, match="expected CUE"):
        parse_condition("tone/1", one)
    # the paper's delays are the default design's levels: 0.3 s is not one of them
    with pytest.raises(ValueError, match="delay '0.3' is not a level"):
        parse_condition("haptic/0.3")
