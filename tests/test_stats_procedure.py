"""The procedure's columns of tests.csv: flagged post-hoc tests, direction, p method, CIs."""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats as sps

from nirsflow.stats import MODALITIES, run_tests
from nirsflow.stats._run_tests import BOOTSTRAP_N

DELAYS = (0.0, 0.5)


def _measures(effect: float, seed: int = 3, n: int = 24) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    off = rng.normal(0.0, 2.0, n)
    for i in range(n):
        for m in MODALITIES:
            for d in DELAYS:
                v = off[i] + rng.normal() + (effect if (m == "exocentric" and d == 0.5) else 0.0)
                rows.append((f"p{i:02d}", m, d, "completion_time_s", "", v))
    return pd.DataFrame(rows, columns=["participant", "modality", "delay", "measure", "roi",
                                       "value"])


def test_posthoc_after_non_significant_omnibus_is_flagged():
    t = run_tests(_measures(effect=3.0))
    fr = t[t.test == "friedman"].set_index("delay")
    assert fr.loc[0.5, "p"] < 0.05 <= fr.loc[0.0, "p"]
    pairs = t[t.test == "wilcoxon"]
    assert not pairs[pairs.delay == 0.5].after_ns_omnibus.any()
    assert pairs[pairs.delay == 0.0].after_ns_omnibus.all()
    assert not t[t.test != "wilcoxon"].after_ns_omnibus.any()


def test_direction_p_method_and_intervals():
    m = _measures(effect=0.8)
    t = run_tests(m)
    row = t[(t.test == "wilcoxon") & (t.delay == 0.5) & (t.a == "egocentric")
            & (t.b == "exocentric")].iloc[0]
    w = m[m.delay == 0.5].pivot(index="participant", columns="modality", values="value")
    d = (w["egocentric"] - w["exocentric"]).to_numpy()
    w_plus = sps.wilcoxon(d, alternative="greater").statistic
    assert row.rank_diff == w_plus - (d.size * (d.size + 1) / 2 - w_plus) < 0
    assert row.p_method == "asymptotic"
    assert row.ci_low < row.effect_size < row.ci_high <= 1.1
    fr = t[(t.test == "friedman") & (t.delay == 0.5)].iloc[0]
    assert fr.ci_low < fr.effect_size < fr.ci_high
    # Shapiro rows test the paired differences of each pair
    sw = t[(t.test == "shapiro") & (t.delay == 0.5)]
    assert list(zip(sw.a, sw.b)) == [("egocentric", "haptic"), ("egocentric", "exocentric"),
                                     ("haptic", "exocentric")]
    assert sw.iloc[1].p == sps.shapiro(d).pvalue
    # seeded: same input, same bytes
    assert run_tests(m).equals(t)
    assert BOOTSTRAP_N >= 1000
