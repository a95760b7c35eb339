"""Number formatting and table rendering (CSV, Markdown, LaTeX) shared by tables and figures.

Every function here is deterministic: the same table gives the same bytes,
so that two analyses of the same study give identical files.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..stats import MODALITIES

#: Float format of the tidy CSVs: 10 significant digits, NaN written empty.
CSV_FLOAT_FORMAT = "%.10g"

#: Long names of the paper's ROIs (Table II); other ROIs print as given.
ROI_NAMES = {
    "APFC": "Anterior Prefrontal Cortex (APFC)",
    "LDLPFC": "Left Dorsolateral Prefrontal Cortex (LDLPFC)",
    "RDLPFC": "Right Dorsolateral Prefrontal Cortex (RDLPFC)",
}

#: Short modality names for figure labels.
MODALITY_ABBREV = {"egocentric": "Ego", "haptic": "Hap", "exocentric": "Exo"}


def modality_rank(m: str) -> int:
    """Position of a modality in the paper's order (egocentric, haptic, exocentric)."""
    return MODALITIES.index(m) if m in MODALITIES else len(MODALITIES)


def fmt_delay(d: float) -> str:
    """``0.0 s``, ``0.2 s``, ``1.0 s`` (one decimal unless more are needed)."""
    return f"{d:.1f} s" if round(d, 1) == d else f"{d:g} s"


def fmt_p(p: float) -> str:
    """``p = 0.014`` style value part: three decimals, ``< 0.001`` below; "" for NaN."""
    if not np.isfinite(p):
        return ""
    return "< 0.001" if p < 0.001 else f"= {p:.3f}"


def fmt_mean_sd(values, decimals: int) -> str:
    """``mean ± SD`` of ``values`` with sample SD (ddof = 1), ``decimals`` places.

    One value gives ``mean ± —``; none gives "".
    """
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return ""
    mean = f"{x.mean():.{decimals}f}"
    sd = f"{x.std(ddof=1):.{decimals}f}" if x.size > 1 else "—"
    return f"{mean} ± {sd}"


def fmt_effect(value: float, label: str) -> str:
    """``0.540 (Large)``; "" for NaN."""
    if not np.isfinite(value):
        return ""
    return f"{value:.3f} ({label.capitalize()})" if label else f"{value:.3f}"


def fmt_omnibus(row: pd.Series) -> str:
    """Main-effect text of a Friedman or one-way RM-ANOVA row of ``tests``."""
    if row is None or not np.isfinite(row["statistic"]):
        return "—"
    p = fmt_p(row["p"])
    if row["test"] == "friedman":
        return (f"χ²({int(row['df1'])}) = {row['statistic']:.2f}, p {p}, "
                f"W = {row['effect_size']:.3f}")
    df1, df2 = row["df1"], row["df2"]
    return f"F({df1:g}, {df2:g}) = {row['statistic']:.2f}, p {p}, ηp² = {row['effect_size']:.3f}"


def fmt_contrast(row: pd.Series, *, title=str.capitalize) -> str:
    """``Egocentric < Exocentric (p = 0.014)``: lower modality first, BH-adjusted p.

    The direction comes from ``rank_diff`` (W+ − W−, or t: the signed ranks, as
    in ``nirsflow.compare.verdicts``), or from ``estimate`` (a − b) for a tests
    table without that column; zero prints ``≠``.
    ``title`` prints a level (``str.capitalize`` for the paper's modalities).
    """
    a, b = title(str(row["a"])), title(str(row["b"]))
    est = row.get("rank_diff", np.nan)
    if not np.isfinite(est):
        est = row["estimate"]
    if est > 0:
        text = f"{b} < {a}"
    elif est < 0:
        text = f"{a} < {b}"
    else:
        text = f"{a} ≠ {b}"
    return f"{text} (p {fmt_p(row['p_adj'])})"


def to_csv(df: pd.DataFrame) -> str:
    """CSV text with ``\\n`` line ends, floats as :data:`CSV_FLOAT_FORMAT`, NaN empty."""
    return df.to_csv(index=False, lineterminator="\n", float_format=CSV_FLOAT_FORMAT, na_rep="")


def _blank_repeats(df: pd.DataFrame, columns: list[str]) -> pd.DataFrame:
    """Blank grouping columns where they repeat the row above, as printed tables do.

    Hierarchical: column k is blanked only where it and every grouping column
    before it equal the row above.
    """
    out = df.copy()
    same = pd.Series(True, index=df.index)
    for c in columns:
        col = df[c].astype(str)
        same &= col == col.shift()
        out[c] = col.where(~same, "")
    return out


def to_markdown(df: pd.DataFrame, *, title: str, group: list[str] = ()) -> str:
    """A pipe table under a bold title line; ``group`` columns print once per run."""
    body = _blank_repeats(df, list(group))
    cells = [[str(v).replace("|", "\\|") for v in row] for row in body.itertuples(index=False)]
    lines = [f"**{title}**", "", "| " + " | ".join(df.columns) + " |",
             "|" + "|".join("---" for _ in df.columns) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in cells]
    return "\n".join(lines) + "\n"


_TEX_ESCAPES = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#",
                "_": r"\_", "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}",
                "^": r"\textasciicircum{}"}
_TEX_SYMBOLS = {"±": r"$\pm$", "χ²": r"$\chi^2$", "ηp²": r"$\eta_p^2$", "<": r"$<$",
                ">": r"$>$", "≠": r"$\neq$", "—": "--", "≥": r"$\geq$"}


def tex_escape(text: str) -> str:
    """Escape LaTeX specials and spell the unicode symbols the tables use in math mode."""
    out = "".join(_TEX_ESCAPES.get(ch, ch) for ch in str(text))
    for sym, tex in _TEX_SYMBOLS.items():
        out = out.replace(sym, tex)
    return out


def to_latex(df: pd.DataFrame, *, title: str, label: str, group: list[str] = ()) -> str:
    """A ``table`` float with a booktabs ``tabular`` (needs ``\\usepackage{booktabs}``)."""
    body = _blank_repeats(df, list(group))
    lines = [
        "% requires \\usepackage{booktabs}",
        "\\begin{table}[t]",
        "\\centering",
        f"\\caption{{{tex_escape(title)}}}",
        f"\\label{{{label}}}",
        "\\begin{tabular}{" + "l" * len(df.columns) + "}",
        "\\toprule",
        " & ".join(tex_escape(c) for c in df.columns) + " \\\\",
        "\\midrule",
    ]
    for row in body.itertuples(index=False):
        lines.append(" & ".join(tex_escape(v) for v in row) + " \\\\")
    lines += ["\\bottomrule", "\\end{tabular}", "\\end{table}"]
    return "\n".join(lines) + "\n"
