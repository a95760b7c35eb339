"""A synthetic NASA-TLX per trial, from the same demand model as the fNIRS (paper IV-B has none).

Six subscales on the TLX's 0–100 scale in steps of 5 (21 marks; Hart &
Staveland 1988, in Human Mental Workload, pp. 139–183) and the raw total, the
unweighted mean of the six ("Raw TLX", Hart 2006, Proc HFES 50:904). Each
subscale reads one quantity of the trial's workload (``sim.physio.workload``)::

    mental       mean demand D(t) (all resources, with conflict)
    physical     mean stick activity |u| (``/operator/command``)
    temporal     mean time pressure + decision rate (pace)
    performance  collision share, stall share, target not reached (0 = perfect)
    effort       mean invested effort D(t)·s(t)
    frustration  1 − mean success expectancy E(t), + collisions

and is rated by a person with their own anchor and gain (response style:
log-normal gain, normal anchor, per participant and subscale) plus rating
noise per trial. So high demand with low effort and high frustration (the
paper's "disengagement") and high demand with high effort (effortful
success) give different profiles: the measure that can tell them apart
beside HbO. Values are calibrated (docs/parameter-register.md), not fitted.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from .config import TlxConfig

__all__ = ["SUBSCALES", "TLX_COLUMNS", "rate_tlx", "tlx_json", "tlx_tsv"]

#: TLX subscales, in the questionnaire's order.
SUBSCALES = ("mental", "physical", "temporal", "performance", "effort", "frustration")
#: Columns of a ``*_beh.tsv`` TLX row.
TLX_COLUMNS = ("run", "trial_type", *(f"tlx_{s}" for s in SUBSCALES), "tlx_raw")


def _quantities(series, workload) -> dict[str, float]:
    ch = series.channels
    activity = float(series.info.get("activity", np.nan))
    if not np.isfinite(activity):
        activity = 0.5
    reached = bool(series.info.get("reached", True))
    coll = float(np.mean(series.colliding)) if series.colliding.size else 0.0
    stall = float(np.mean(series.stalled)) if series.stalled.size else 0.0
    d = workload.demand
    return {
        "mental": float(np.mean(d)) if d.size else 0.0,
        "physical": activity,
        "temporal": float(np.mean(ch["time_pressure"]) + np.mean(ch["decision"])),
        "performance": coll * 10.0 + stall + (0.0 if reached else 1.0),
        "effort": float(np.mean(d * workload.engaged)) if d.size else 0.0,
        "frustration": float(1.0 - np.mean(workload.success)) + coll * 10.0
        if d.size else 0.0,
    }


def rate_tlx(loads: Sequence, runs: Sequence[int], trial_types: Sequence[str],
             rng: np.random.Generator, cfg: TlxConfig) -> pd.DataFrame:
    """One TLX row per trial (columns :data:`TLX_COLUMNS`).

    Parameters
    ----------
    loads : sequence of (DemandSeries, TrialWorkload)
        Each trial's demand series and workload.
    runs, trial_types : sequences
        The trials' run numbers and ``trial_type`` labels.
    rng : numpy.random.Generator
        The participant's TLX stream (person-level response style, then per-trial noise).
    cfg : TlxConfig
    """
    anchor = {s: rng.normal(cfg.anchor[s], cfg.anchor_sd) for s in SUBSCALES}
    gain = {s: cfg.gain[s] * float(np.exp(rng.normal(0.0, cfg.gain_sd) - cfg.gain_sd**2 / 2))
            for s in SUBSCALES}
    rows = []
    for (series, wl), run, tt in zip(loads, runs, trial_types):
        q = _quantities(series, wl)
        row = {"run": int(run), "trial_type": tt}
        for s in SUBSCALES:
            v = anchor[s] + gain[s] * (q[s] - cfg.reference[s]) + rng.normal(0.0, cfg.noise_sd)
            row[f"tlx_{s}"] = float(np.clip(5.0 * np.round(v / 5.0), 0.0, 100.0)) + 0.0
        row["tlx_raw"] = round(float(np.mean([row[f"tlx_{s}"] for s in SUBSCALES])), 4)
        rows.append(row)
    return pd.DataFrame(rows, columns=list(TLX_COLUMNS))


def tlx_tsv(row: pd.Series) -> str:
    """One trial's ``sub-XX_task-teleop_run-RR_beh.tsv`` (a header and one row)."""
    cols = [c for c in TLX_COLUMNS if c != "run"]
    vals = [str(row[c]) if c == "trial_type" else f"{float(row[c]):.10g}" for c in cols]
    return "\t".join(cols) + "\n" + "\t".join(vals) + "\n"


def tlx_json() -> str:
    """The BIDS sidecar ``task-teleop_beh.json`` describing the TLX columns."""
    import json

    desc = {
        "trial_type": {"Description": "Condition of the run: modality/delay (s)."},
        "tlx_raw": {"Description": "Raw TLX: unweighted mean of the six subscales (Hart 2006).",
                    "Units": "0-100"},
    }
    names = {"mental": "Mental Demand", "physical": "Physical Demand",
             "temporal": "Temporal Demand", "performance": "Performance (0 = perfect)",
             "effort": "Effort", "frustration": "Frustration"}
    for s in SUBSCALES:
        desc[f"tlx_{s}"] = {"Description": f"NASA-TLX {names[s]} (Hart & Staveland 1988), "
                            "rated after the run", "Units": "0-100, steps of 5"}
    desc["TaskName"] = "teleop"
    return json.dumps(desc, indent=2, sort_keys=True) + "\n"
