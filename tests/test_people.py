"""People vary: the practice curve, fatigue, lapses, carry-over and per-person slopes.

Checked against the formulas they implement (Heathcote, Brown & Mewhort 2000 for
practice) and against the population parameters they are drawn from; removing
a mechanism must remove its effect and nothing else.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.operator.config import PopulationConfig
from sim.operator.traits import OperatorTraits, PersonTraits


def people(n=400, **cfg):
    pop = PopulationConfig(**cfg)
    return [PersonTraits.draw(np.random.default_rng(np.random.SeedSequence([7, i])), pop)
            for i in range(n)]


def trial_rng(i, run):
    return np.random.default_rng(np.random.SeedSequence([7, i, run, 0x54524149]))


def test_base_traits_are_the_unchanged_draw():
    rng_a = np.random.default_rng(np.random.SeedSequence([2026, 3]))
    rng_b = np.random.default_rng(np.random.SeedSequence([2026, 3]))
    assert PersonTraits.draw(rng_a).base == OperatorTraits.draw(rng_b)


def test_practice_follows_the_exponential_law():
    p = people(1)[0]
    b, a = p.config.practice_gain, p.practice_rate
    for n in (1, 2, 6, 12):
        assert p.practice_factor(n) == pytest.approx(1 + b * math.exp(-a * (n - 1)), rel=1e-12)
    # the log of (factor − 1) is linear in N with slope −α (exponential, not power, law)
    n = np.arange(1, 13)
    y = np.log([p.practice_factor(k) - 1.0 for k in n])
    assert np.polyfit(n, y, 1)[0] == pytest.approx(-a, rel=1e-9)


def test_population_gets_faster_over_the_session_and_not_without_learning():
    def mean_rt(ps, run):
        return np.mean([p.at_trial(run, trial_rng(i, run)).reaction_time_s / p.base.reaction_time_s
                        for i, p in enumerate(ps)])
    ps = people(fatigue_per_trial=0.0, fatigue_sd=0.0)
    first, last = mean_rt(ps, 1), mean_rt(ps, 12)
    # practice 1 + B, and lapses (5 % of trials, RT × 1.5) add 0.05 · 0.5 of it
    assert first == pytest.approx((1.0 + 0.15) * (1 + 0.05 * 0.5), abs=0.02)
    assert last < first - 0.1
    flat = people(practice_gain=0.0, fatigue_per_trial=0.0, fatigue_sd=0.0)
    assert mean_rt(flat, 12) == pytest.approx(mean_rt(flat, 1), abs=0.02)


def test_fatigue_lowers_skill_late_in_the_session():
    ps = people(practice_gain=0.0, lapse_rate=0.0, fatigue_per_trial=0.02, fatigue_sd=0.0)
    s1 = np.mean([p.at_trial(1, trial_rng(i, 1)).skill / p.base.skill for i, p in enumerate(ps)])
    s12 = np.mean([p.at_trial(12, trial_rng(i, 12)).skill / p.base.skill
                   for i, p in enumerate(ps)])
    assert s12 / s1 == pytest.approx(1 - 0.02 * 11, abs=0.01)


def test_lapses_at_their_rate_and_slow_the_reaction():
    ps = people(n=200, lapse_rate=0.1)
    trials = [p.at_trial(r, trial_rng(i, r)) for i, p in enumerate(ps) for r in range(1, 13)]
    share = np.mean([t.lapse for t in trials])
    # binomial: 2400 trials, p = 0.1, SD 0.006
    assert share == pytest.approx(0.1, abs=0.02)
    lapse_rt = np.mean([t.reaction_time_s for t in trials if t.lapse])
    other_rt = np.mean([t.reaction_time_s for t in trials if not t.lapse])
    assert lapse_rt / other_rt == pytest.approx(1.5, rel=0.15)


def test_carry_over_from_the_previous_delay():
    p = people(1)[0]
    after_fast = p.at_trial(5, trial_rng(0, 5), previous_delay_s=0.0)
    after_slow = p.at_trial(5, trial_rng(0, 5), previous_delay_s=1.0)
    assert after_slow.caution / after_fast.caution == pytest.approx(1.0 + 0.1, rel=1e-12)
    assert after_slow.skill == after_fast.skill  # nothing else changes
    none = PersonTraits.draw(np.random.default_rng(0), PopulationConfig(carry_over=0.0))
    assert none.at_trial(5, trial_rng(0, 5), previous_delay_s=1.0).caution == none.base.caution


def test_random_slopes_have_their_spread_and_are_person_level():
    ps = people(n=1000)
    for name, sd in (("prediction_gain", 0.3), ("tactile_gain", 0.3), ("rotation_skill", 0.3)):
        x = np.array([getattr(p, name) for p in ps])
        assert x.mean() == pytest.approx(1.0, abs=0.04), name
        assert np.log(x).std() == pytest.approx(sd, rel=0.1), name
    p = ps[0]
    assert {p.at_trial(r, trial_rng(0, r)).tactile_gain for r in range(1, 13)} == {p.tactile_gain}
    assert all(q.risk_compensation >= 0 for q in ps)


def test_trial_to_trial_variation_of_skill():
    ps = people(n=300, practice_gain=0.0, fatigue_per_trial=0.0, fatigue_sd=0.0, trial_sd=0.1)
    logs = np.log([[p.at_trial(r, trial_rng(i, r)).skill / p.base.skill for r in range(1, 13)]
                   for i, p in enumerate(ps)])
    assert logs.std(axis=1).mean() == pytest.approx(0.1 * math.sqrt(11 / 12), rel=0.1)


def test_same_seed_same_traits():
    a = people(3)
    b = people(3)
    assert a == b
    assert a[0].at_trial(4, trial_rng(0, 4)) == b[0].at_trial(4, trial_rng(0, 4))
