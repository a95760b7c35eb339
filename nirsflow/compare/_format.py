"""Text of numbers, tests and tables in the comparison's markdown."""

from __future__ import annotations

import numpy as np
import pandas as pd

ABBREV = {"egocentric": "Ego", "haptic": "Hap", "exocentric": "Exo"}
PAIRS = (("egocentric", "haptic"), ("egocentric", "exocentric"), ("haptic", "exocentric"))
ROI_ORDER = ("APFC", "LDLPFC", "RDLPFC")
#: measure → (title, decimals of the paper's values, decimals of the simulated ones)
MEASURES = {
    "completion_time_s": ("Completion time (s)", 2, 2),
    "average_speed_m_s": ("Average speed (m/s)", 3, 3),
    "collision_rate_pct": ("Collision rate (%)", 3, 3),
    "rmse_m": ("RMSE (m)", 2, 3),
    "hbo_beta": ("HbO β", 3, 3),
}
TABLE1_MEASURES = ("completion_time_s", "average_speed_m_s", "collision_rate_pct")


def _f(x: float | None, dec: int) -> str:
    return "—" if x is None or not np.isfinite(x) else f"{x:.{dec}f}"


def _p(p: float | None) -> str:
    return "—" if p is None or not np.isfinite(p) else f"{p:.3g}"


def _mean_sd(mean: float, sd: float, dec: int) -> str:
    if not np.isfinite(mean):
        return "—"
    return f"{mean:.{dec}f} ± {_f(sd, dec)}"


def _delay(d: float) -> str:
    return f"{d:.1f} s"


def _md(header: list[str], rows: list[list[str]]) -> str:
    def line(cells: list[str]) -> str:
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"

    return "\n".join([line(header), line(["---"] * len(header))] + [line(r) for r in rows])


def _omnibus_text(row: pd.Series | None) -> str:
    if row is None or not np.isfinite(row["statistic"]):
        return "—"
    n = f", n = {int(row['n'])}" if np.isfinite(row["n"]) else ""
    if row["test"] == "friedman":
        return (f"χ²({int(row['df1'])}) = {row['statistic']:.2f}, p = {_p(row['p'])}, "
                f"W = {row['effect_size']:.3f}{n}")
    return (f"F({row['df1']:g}, {row['df2']:g}) = {row['statistic']:.2f}, p = {_p(row['p'])}, "
            f"ηp² = {row['effect_size']:.3f}{n}")

