"""ROI map loading and SCI-weighted ROI averages (hand-computed references)."""

from __future__ import annotations

import logging

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose

from nirsflow.errors import UserError
from nirsflow.roi import ROI_COLUMNS, load_roi_map, roi_betas

MAP = '[rois]\nAPFC = ["S1_D1", "S2_D1"]\nRDLPFC = ["S3_D2"]\nLDLPFC = ["S4_D3", "S9_D9"]\n'


def _glm_df():
    rows = []
    betas = {"S1_D1": 1.0, "S2_D1": 3.0, "S3_D2": -2.0, "S4_D3": 5.0}
    for pair, b in betas.items():
        for chroma, sign in (("hbo", 1.0), ("hbr", -0.5)):
            for cond, scale in (("ego", 1.0), ("exo", 2.0)):
                rows.append({"ch_name": f"{pair} {chroma}", "chroma": chroma, "condition": cond,
                             "beta": b * sign * scale, "se": 1.0, "t": 0.0, "p": 1.0, "dof": 10.0,
                             "method": "ar-irls"})
    return pd.DataFrame(rows)


def _qc_df():
    return pd.DataFrame({"channel": ["S1_D1", "S2_D1", "S3_D2", "S4_D3"],
                         "sci": [0.9, 0.6, 0.3, 0.8], "kept": [True, True, False, True]})


def test_load_roi_map_and_montage_check(tmp_path, caplog):
    path = tmp_path / "rois.toml"
    path.write_text(MAP)
    assert load_roi_map(path) == {"APFC": ["S1_D1", "S2_D1"], "RDLPFC": ["S3_D2"],
                                  "LDLPFC": ["S4_D3", "S9_D9"]}
    with caplog.at_level(logging.WARNING):
        rois = load_roi_map(path, montage=["S1_D1 hbo", "S2_D1 hbo", "S3_D2 hbo", "S4_D3 hbr"])
    assert rois["LDLPFC"] == ["S4_D3"] and "S9_D9" in caplog.text


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("APFC = ['S1_D1']\n", "no \\[rois\\] table"),
        ("[rois]\nAPFC = 'S1_D1'\n", "non-empty list"),
        ("[rois]\nAPFC = []\n", "non-empty list"),
        ("[rois]\nAPFC = ['S1-D1']\n", "not a source-detector pair"),
        ("[rois]\nAPFC = ['S1_D1', 'S1_D1']\n", "twice"),
        ("[rois\n", "not valid TOML"),
    ],
)
def test_bad_roi_maps(tmp_path, text, match):
    path = tmp_path / "rois.toml"
    path.write_text(text)
    with pytest.raises(UserError, match=match):
        load_roi_map(path)
    with pytest.raises(UserError, match="not found"):
        load_roi_map(tmp_path / "none.toml")


def test_sci_weighted_roi_betas(caplog):
    roi_map = {"APFC": ["S1_D1", "S2_D1"], "RDLPFC": ["S3_D2"], "LDLPFC": ["S4_D3", "S9_D9"]}
    with caplog.at_level(logging.WARNING):
        out = roi_betas(_glm_df(), _qc_df(), roi_map)
    assert list(out.columns) == list(ROI_COLUMNS)
    assert len(out) == 3 * 2 * 2
    row = out[(out.roi == "APFC") & (out.condition == "ego") & (out.chroma == "hbo")].iloc[0]
    assert_allclose(row.beta, (0.9 * 1.0 + 0.6 * 3.0) / 1.5)  # weights = SCI
    assert row.n_channels == 2 and row.weight_sum == pytest.approx(1.5)
    row = out[(out.roi == "APFC") & (out.condition == "exo") & (out.chroma == "hbr")].iloc[0]
    assert_allclose(row.beta, (0.9 * -1.0 + 0.6 * -3.0) / 1.5)
    rd = out[out.roi == "RDLPFC"]
    assert rd.beta.isna().all() and (rd.n_channels == 0).all() and (rd.weight_sum == 0).all()
    assert "RDLPFC" in caplog.text  # excluded pair -> weight 0 -> NaN with a warning naming it
    ld = out[(out.roi == "LDLPFC") & (out.condition == "ego") & (out.chroma == "hbo")].iloc[0]
    assert ld.beta == 5.0 and ld.n_channels == 1


def test_equal_weights_and_nan_betas_weigh_zero():
    glm = _glm_df()
    glm.loc[glm.ch_name == "S2_D1 hbo", "beta"] = np.nan
    out = roi_betas(glm, _qc_df(), {"APFC": ["S1_D1", "S2_D1"]}, weighting="equal")
    hbo = out[(out.chroma == "hbo") & (out.condition == "ego")].iloc[0]
    assert hbo.beta == 1.0 and hbo.n_channels == 1
    hbr = out[(out.chroma == "hbr") & (out.condition == "ego")].iloc[0]
    assert_allclose(hbr.beta, (-0.5 - 1.5) / 2)


def test_qc_rows_per_wavelength_are_combined_and_missing_columns_fail():
    qc = pd.DataFrame({"channel": ["S1_D1 760", "S1_D1 850", "S2_D1 760", "S2_D1 850"],
                       "sci": [0.8, 0.8, 0.7, 0.7], "kept": [True, True, True, False]})
    out = roi_betas(_glm_df(), qc, {"APFC": ["S1_D1", "S2_D1"]})
    row = out[(out.chroma == "hbo") & (out.condition == "ego")].iloc[0]
    assert row.beta == 1.0 and row.weight_sum == pytest.approx(0.8)
    with pytest.raises(UserError, match="lacks column"):
        roi_betas(_glm_df(), qc.drop(columns="sci"), {"APFC": ["S1_D1"]})
