"""The HTML report of ``analyse-study``: one self-contained page beside the results.

It reads like a results section: a table of contents, then numbered
sections — **Quality control** first (who and what went into the statistics:
participants, trials, source–detector pairs kept and excluded, the design and
the configuration); **Behaviour** (Table I, the RMSE table, Fig. 4);
**Prefrontal activation** (Table II, Fig. 5, Fig. 6); **Further tables and
figures** (any other ``tables/*.csv``, when there are some); **Data files**;
**Per-participant details**, each participant collapsed (``<details>``). Tables and figures carry the paper's
captions (:func:`nirsflow.report.tables.table_titles`,
:func:`nirsflow.report.figures.figure_captions`); text cells are left-aligned,
numbers right-aligned; wide tables scroll inside their box, never the page.

Figures are linked by relative path (``figures/*.png``) so the page stays
small and opens from the results folder. Plain HTML and CSS written here, no
template engine, no script; no time stamp, so the same results give the same
page.
"""

from __future__ import annotations

import html
import os
import re
from pathlib import Path

import numpy as np
import pandas as pd

from .. import __version__
from ..config import config_hash
from ..config.design import PAPER_DESIGN
from ..io.study_folder import participant_label

__all__ = ["participant_label", "write_report"]

_LINKED_ONLY = {"measures.csv", "tests.csv", "trials.csv"}
_BEHAVIOUR_TABLES = ("table1_behaviour", "table_rmse")
_ACTIVATION_TABLES = ("table2_hbo", "table2_hbr", "table_tlx")  # TLX beside HbO
_QC_COLUMNS = ["channel", "distance_mm", "is_short", "sci", "psp", "saturated_fraction",
               "kept", "reason"]
_TRIAL_COLUMNS = ["run", "modality", "delay", "complete", "truncated", "completion_time_s",
                  "average_speed_m_s", "path_length_m", "collision_rate_pct", "rmse_m"]

_CSS = """
body{font-family:system-ui,sans-serif;margin:2em auto;max-width:64em;padding:0 1em;
  color:#222;line-height:1.45}
h1,h2,h3{font-weight:600} h2{border-bottom:1px solid #ddd;padding-bottom:.2em;margin-top:2em}
nav.toc{background:#f7f7f7;border:1px solid #e3e3e3;padding:.6em 1.2em;display:inline-block}
nav.toc ol{margin:.3em 0;padding-left:1.4em}
.scroll{overflow-x:auto;max-width:100%;margin:.5em 0 1.5em}
table{border-collapse:collapse;font-size:90%}
caption{caption-side:top;text-align:left;font-weight:600;padding:.3em 0}
td,th{border:1px solid #ccc;padding:.2em .5em;text-align:left;vertical-align:top}
td.num,th.num{text-align:right;font-variant-numeric:tabular-nums}
th{background:#f3f3f3}
figure{margin:1em 0 2em} figcaption{font-size:92%;color:#333;max-width:48em}
img{max-width:100%;height:auto;border:1px solid #eee}
details{margin:.4em 0} summary{cursor:pointer;font-weight:600}
details details{margin-left:1em} details summary{font-weight:500}
code{background:#f6f6f6;overflow-wrap:anywhere}
"""

#: A cell is a number when it reads as one: ``12``, ``-0.5``, ``1e-07``,
#: ``0.975 ± 0.029``, ``0.540 (Large)``, ``< 0.001``.
_NUMBER = re.compile(r"^\s*(<\s*)?[−+-]?(\d+\.?\d*|\.\d+)(e[−+-]?\d+)?"
                     r"(\s*±\s*([−+-]?(\d+\.?\d*|\.\d+)|—))?(\s*\([A-Za-z]+\))?\s*$")


def _e(x) -> str:
    return html.escape(str(x))


def _is_number(v) -> bool:
    if isinstance(v, bool | np.bool_):
        return False
    if isinstance(v, int | float | np.integer | np.floating):
        return True
    return bool(_NUMBER.match(str(v))) if str(v).strip() else False


def _fmt(v) -> str:
    """Floats with 4 significant digits, never fewer than their integer digits (+ one)."""
    if isinstance(v, float | np.floating):
        if not np.isfinite(v):
            return ""
        digits = int(np.floor(np.log10(abs(v)))) + 1 if v != 0 else 1
        return f"{v:.{min(12, max(4, digits + 1))}g}"
    return str(v)


def _table(df: pd.DataFrame, *, caption: str = "", table_id: str = "") -> str:
    """An HTML table: numeric columns right-aligned, text left-aligned, in a scroll box.

    A column is numeric when every non-empty cell reads as a number.
    """
    numeric = {c: all(_is_number(v) for v in df[c] if str(v).strip() not in ("", "nan", "—"))
               and any(str(v).strip() not in ("", "nan", "—") for v in df[c])
               for c in df.columns}
    cls = {c: ' class="num"' if numeric[c] else "" for c in df.columns}
    head = "".join(f'<th{cls[c]} scope="col">{_e(c)}</th>' for c in df.columns)
    rows = []
    for row in df.itertuples(index=False):
        cells = "".join(f"<td{cls[c]}>{_e(_fmt(v))}</td>" for c, v in zip(df.columns, row))
        rows.append(f"<tr>{cells}</tr>")
    cap = f"<caption>{_e(caption)}</caption>" if caption else ""
    tid = f" id=\"{_e(table_id)}\"" if table_id else ""
    return (f"<div class=\"scroll\"><table{tid}>{cap}<thead><tr>{head}</tr></thead>"
            f"<tbody>{''.join(rows)}</tbody></table></div>")


def _qc_overview(results, trials: pd.DataFrame) -> pd.DataFrame:
    """One row per participant: recording, pairs kept/excluded, trials."""
    rows = []
    for r in results:
        s = r.summary or {}
        mine = trials[trials["participant"] == r.id] if "participant" in trials else trials
        n_inc = int((~mine["complete"].astype(bool)).sum()) if "complete" in mine else 0
        rows.append({
            "Participant": participant_label(r.id),
            "Recording (s)": float(s.get("duration_s", np.nan)),
            "Sampling (Hz)": float(s.get("sfreq_hz", np.nan)),
            "Pairs": s.get("n_pairs", len(r.qc)),
            "Kept": s.get("n_kept", ""),
            "Excluded": s.get("n_excluded", ""),
            "Trials": len(mine),
            "Incomplete trials": n_inc,
        })
    return pd.DataFrame(rows)


def _participant_details(result, trials: pd.DataFrame, design) -> str:
    s = result.summary
    label = participant_label(result.id)
    parts = [f"<details id=\"{_e(result.id)}\"><summary>{_e(label.capitalize())} "
             f"(<code>{_e(result.id)}</code>)</summary>"]
    if s:
        parts.append(
            f"<p>{_e(s.get('input', ''))} input, {s.get('n_pairs', '?')} pairs, "
            f"{float(s.get('duration_s', float('nan'))):.1f} s at "
            f"{float(s.get('sfreq_hz', float('nan'))):.2f} Hz; kept "
            f"<b>{s.get('n_kept', '?')}</b>, excluded <b>{s.get('n_excluded', '?')}</b>.</p>")
        excluded = s.get("excluded") or {}
        if excluded:
            parts.append("<p>Excluded pairs:</p><ul>" + "".join(
                f"<li>{_e(k)}: {_e(v)}</li>" for k, v in excluded.items()) + "</ul>")
        steps = pd.DataFrame(s.get("steps", []))
        if len(steps):
            parts.append(f"<details><summary>Preprocessing steps ({len(steps)})</summary>"
                         f"{_table(steps)}</details>")
    qc = result.qc[[c for c in _QC_COLUMNS if c in result.qc.columns]]
    parts.append(f"<details><summary>Source–detector pairs ({len(qc)})</summary>"
                 f"{_table(qc)}</details>")
    cols = ["run", *design.names, *[c for c in _TRIAL_COLUMNS if c not in
                                    ("run", "modality", "delay")]]
    trials = trials[[c for c in dict.fromkeys(cols) if c in trials.columns]]
    if len(trials):
        parts.append(f"<details><summary>Trials ({len(trials)})</summary>"
                     f"{_table(trials)}</details>")
    parts.append("</details>")
    return "\n".join(parts)


def _humanise(stem: str) -> str:
    return stem.replace("_", " ").capitalize()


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
    from .figures import figure_captions
    from .tables import table_titles

    root = Path(results_dir)
    design = getattr(config, "design", PAPER_DESIGN)
    alpha = config.stats.alpha
    titles = table_titles(design)
    captions = figure_captions(tests, alpha=alpha, design=design)
    n_inc = int((~trials["complete"].astype(bool)).sum()) if "complete" in trials else 0
    n_trunc = int(trials["truncated"].astype(bool).sum()) if "truncated" in trials else 0
    tables = {p.stem: p for p in sorted((root / "tables").glob("*.csv"))}
    figures = {p.stem: p for p in sorted((root / "figures").glob("*.png"))}

    def table_block(stem: str) -> str:
        df = pd.read_csv(tables[stem], keep_default_na=False)
        return _table(df, caption=titles.get(stem, _humanise(stem)), table_id=stem)

    def figure_block(stem: str) -> str:
        p = figures[stem]
        cap = captions.get(stem, _humanise(stem))
        return (f"<figure id=\"{_e(stem)}\"><img src=\"figures/{_e(p.name)}\" "
                f"alt=\"{_e(cap)}\"><figcaption>{_e(cap)}</figcaption></figure>")

    sections: list[tuple[str, str, list[str]]] = []  # (id, heading, blocks)
    qc = [
        "<ul>",
        f"<li>Study folder: <code>{_e(study.root)}</code></li>",
        f"<li>Design: {_e(design.describe())}, within subjects</li>",
        f"<li>Participants: {len(results)}; trials: {len(trials)} "
        f"({n_inc} incomplete, {n_trunc} with a truncated log)</li>",
        f"<li>Measures: {_e(', '.join(pd.unique(measures['measure'])))} "
        f"({len(measures)} values); tests: {len(tests)}; significance: BH-adjusted "
        f"p &lt; {alpha:g}</li>",
        f"<li>ROIs: {_e(', '.join(study.roi_map))}</li>",
        f"<li>nirsflow {_e(__version__)}, configuration hash <code>{config_hash(config)}</code> "
        "(<a href=\"config.json\">config.json</a>)</li></ul>",
        _table(_qc_overview(results, trials),
               caption="Recordings and source–detector pairs kept after SCI screening, "
                       "per participant (details under Per-participant details)", table_id="qc_overview"),
    ]
    sections.append(("qc", "Quality control", qc))
    beh = [table_block(s) for s in _BEHAVIOUR_TABLES if s in tables]
    beh += [figure_block("fig4_rmse")] if "fig4_rmse" in figures else []
    if beh:
        sections.append(("behaviour", "Behaviour", beh))
    act = [table_block(s) for s in _ACTIVATION_TABLES if s in tables]
    act += [figure_block(s) for s in ("fig5_heatmap", "fig6_boxplots") if s in figures]
    if act:
        sections.append(("activation", "Prefrontal activation", act))
    shown = {*_BEHAVIOUR_TABLES, *_ACTIVATION_TABLES}
    other = [table_block(s) for s, p in tables.items()
             if s not in shown and p.name not in _LINKED_ONLY]
    other += [figure_block(s) for s in figures
              if s not in ("fig4_rmse", "fig5_heatmap", "fig6_boxplots")]
    if other:
        sections.append(("further", "Further tables and figures", other))
    links = [f"<li><a href=\"tables/{_e(p.name)}\">{_e(p.name)}</a></li>"
             for p in tables.values() if p.name in _LINKED_ONLY]
    sections.append(("files", "Data files", [
        "<p>Every number a test used and every test, as tidy CSV:</p><ul>" + "".join(links)
        + "<li><a href=\"config.json\">config.json</a> (the resolved configuration)</li></ul>"]))
    per = []
    for r in results:
        mine = trials[trials["participant"] == r.id] if "participant" in trials else trials
        per.append(_participant_details(r, mine, design))
    sections.append(("participants", "Per-participant details", per))

    toc = "".join(f"<li><a href=\"#{sid}\">{_e(h)}</a></li>" for sid, h, _ in sections)
    body = ["<h1>nirsflow — study analysis</h1>",
            f"<nav class=\"toc\" aria-label=\"Contents\"><strong>Contents</strong><ol>{toc}"
            "</ol></nav>"]
    for k, (sid, heading, blocks) in enumerate(sections, start=1):
        body.append(f"<h2 id=\"{sid}\">{k}. {_e(heading)}</h2>")
        body.extend(blocks)
    page = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>nirsflow report</title><style>{_CSS}</style></head><body>\n"
            + "\n".join(body) + "\n</body></html>\n")
    dest = root / "report.html"
    dest.write_text(page, encoding="utf-8")
    return dest
