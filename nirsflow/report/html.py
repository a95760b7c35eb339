"""The HTML report of ``analyse-study``: one self-contained page beside the results.

Sections: summary (study, participants, trials, configuration hash), the
tables (every ``tables/*.csv`` except the long tidy ones, which are linked),
the figures (``figures/*.png``, linked by relative path so the page stays
small and opens from the results folder), and a quality-control section per
participant (preprocessing steps, kept and excluded source–detector pairs
with their SCI, the behaviour of each trial). Plain HTML and CSS written
here, no template engine; no time stamp, so the same results give the same
page.
"""

from __future__ import annotations

import html
import os
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from .. import __version__
from ..config import config_hash

__all__ = ["write_report"]

_LINKED_ONLY = {"measures.csv", "tests.csv", "trials.csv"}
_QC_COLUMNS = ["channel", "distance_mm", "is_short", "sci", "psp", "saturated_fraction",
               "kept", "reason"]
_TRIAL_COLUMNS = ["run", "modality", "delay", "complete", "truncated", "completion_time_s",
                  "average_speed_m_s", "path_length_m", "collision_rate_pct", "rmse_m"]

_CSS = """
body{font-family:system-ui,sans-serif;margin:2em auto;max-width:70em;color:#222}
h1,h2,h3{font-weight:600} table{border-collapse:collapse;margin:.5em 0 1.5em;font-size:90%}
td,th{border:1px solid #ccc;padding:.2em .5em;text-align:right}
th{background:#f3f3f3} img{max-width:100%;border:1px solid #eee}
details{margin:.5em 0 1em} code{background:#f6f6f6}
"""


def _e(x) -> str:
    return html.escape(str(x))


def _table(df: pd.DataFrame, *, classes: Sequence[str] = ()) -> str:
    return df.to_html(index=False, float_format=lambda v: f"{v:.4g}", na_rep="",
                      classes=list(classes) or None, border=0)


def _qc_section(result, trials: pd.DataFrame) -> str:
    s = result.summary
    parts = [f"<h3 id=\"{_e(result.id)}\">{_e(result.id)}</h3>"]
    if s:
        parts.append(
            f"<p>{_e(s.get('input', ''))} input, {s.get('n_pairs', '?')} pairs, "
            f"{float(s.get('duration_s', float('nan'))):.1f} s at "
            f"{float(s.get('sfreq_hz', float('nan'))):.2f} Hz; kept "
            f"<b>{s.get('n_kept', '?')}</b>, excluded <b>{s.get('n_excluded', '?')}</b>.</p>")
        steps = pd.DataFrame(s.get("steps", []))
        if len(steps):
            parts.append(_table(steps))
        excluded = s.get("excluded") or {}
        if excluded:
            parts.append("<ul>" + "".join(f"<li>{_e(k)}: {_e(v)}</li>"
                                          for k, v in excluded.items()) + "</ul>")
    qc = result.qc[[c for c in _QC_COLUMNS if c in result.qc.columns]]
    some_out = "kept" in qc and not qc["kept"].astype(bool).all()
    parts.append(f"<details{' open' if some_out else ''}><summary>Source–detector pairs "
                 f"({len(qc)})</summary>{_table(qc)}</details>")
    trials = trials[[c for c in _TRIAL_COLUMNS if c in trials.columns]]
    if len(trials):
        parts.append(f"<details open><summary>Trials ({len(trials)})</summary>"
                     f"{_table(trials)}</details>")
    return "\n".join(parts)


def write_report(results_dir: str | os.PathLike, *, study, results, trials: pd.DataFrame,
                 measures: pd.DataFrame, tests: pd.DataFrame, config) -> Path:
    """Write ``report.html`` into a results folder whose tables and figures exist.

    Parameters
    ----------
    results_dir : path
        The (temporary) results folder holding ``tables/`` and ``figures/``.
    study : Study
    results : sequence of ParticipantResult
        Per-participant QC, ROI betas and trials, in participant order.
    trials : DataFrame
        Behaviour of every trial (the one the measures came from).
    measures, tests : DataFrame
        The group inputs and outputs.
    config : AnalysisConfig

    Returns
    -------
    Path
        ``results_dir/report.html``.
    """
    root = Path(results_dir)
    n_inc = int((~trials["complete"].astype(bool)).sum()) if "complete" in trials else 0
    n_trunc = int(trials["truncated"].astype(bool).sum()) if "truncated" in trials else 0
    body = [
        "<h1>nirsflow — study analysis</h1>",
        "<h2>Summary</h2><ul>",
        f"<li>Study: <code>{_e(study.root)}</code></li>",
        f"<li>Participants: {len(results)}; trials: {len(trials)} "
        f"({n_inc} incomplete, {n_trunc} with a truncated log)</li>",
        f"<li>Measures: {_e(', '.join(pd.unique(measures['measure'])))} "
        f"({len(measures)} values); tests: {len(tests)}</li>",
        f"<li>ROIs: {_e(', '.join(study.roi_map))}</li>",
        f"<li>nirsflow {_e(__version__)}, configuration hash <code>{config_hash(config)}</code> "
        "(<a href=\"config.json\">config.json</a>)</li></ul>",
        "<h2>Tables</h2>",
    ]
    tables = sorted((root / "tables").glob("*.csv"))
    for p in tables:
        if p.name in _LINKED_ONLY:
            continue
        body.append(f"<h3>{_e(p.stem)}</h3>{_table(pd.read_csv(p, keep_default_na=False))}")
    links = [f"<a href=\"tables/{_e(p.name)}\">{_e(p.name)}</a>" for p in tables
             if p.name in _LINKED_ONLY]
    if links:
        body.append(f"<p>Tidy tables: {', '.join(links)}.</p>")
    body.append("<h2>Figures</h2>")
    for p in sorted((root / "figures").glob("*.png")):
        body.append(f"<figure><img src=\"figures/{_e(p.name)}\" alt=\"{_e(p.stem)}\">"
                    f"<figcaption>{_e(p.stem)}</figcaption></figure>")
    body.append("<h2>Quality control per participant</h2>")
    body.append("<p>" + " · ".join(f"<a href=\"#{_e(r.id)}\">{_e(r.id)}</a>"
                                   for r in results) + "</p>")
    for r in results:
        mine = trials[trials["participant"] == r.id] if "participant" in trials else trials
        body.append(_qc_section(r, mine))
    page = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>nirsflow report</title><style>{_CSS}</style></head><body>\n"
            + "\n".join(body) + "\n</body></html>\n")
    dest = root / "report.html"
    dest.write_text(page, encoding="utf-8")
    return dest
