"""Issue 14, point 6: facility generation is total — every seed gives a valid facility.

The plan of the default facility has two ``random`` turns; before the
backtracking search about a fifth of the seeds (9, 11, 21, ...) drew a
dead end and stopped with "sections ... overlap". The checks here are
geometric and independent of the planner: the walled free rectangles of
non-adjacent sections must be disjoint, consecutive sections must join end to
start, and each turn must be a quarter turn or straight, as the config says.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nirsflow.errors import UserError
from sim.world import build_facility
from sim.world.config import PRESETS, FacilityConfig, preset
from sim.world.layout import _HEADINGS, plan_sections

TURN = {"left": 1, "right": -1, "straight": 0}


def _rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), 0x57_0A_1D]))  # build_facility's


def assert_valid_plan(cfg: FacilityConfig, frames) -> None:
    assert len(frames) == len(cfg.sections)
    pad = cfg.wall_thickness + 0.05
    rects = [f.free_rect() for f in frames]
    for i in range(len(rects)):
        for j in range(i + 2, len(rects)):
            a, b = rects[i], rects[j]
            disjoint = np.any(a[1] + pad <= b[0] - pad) or np.any(b[1] + pad <= a[0] - pad)
            assert disjoint, f"sections {i} and {j} overlap"
    for i, (s, f) in enumerate(zip(cfg.sections, frames)):
        assert f.length == s.length
        if i + 1 < len(frames):
            nxt = frames[i + 1]
            np.testing.assert_allclose(nxt.start, f.start + s.length * _HEADINGS[f.heading])
            d = (nxt.heading - f.heading) % 4
            allowed = {1, 3} if s.turn == "random" else {TURN[s.turn] % 4}
            assert d in allowed


@pytest.mark.parametrize("name", PRESETS)
@settings(max_examples=300, deadline=None)
@given(seed=st.integers(min_value=0, max_value=2**32 - 1))
def test_every_seed_gives_a_valid_plan(name, seed):
    cfg = preset(name)
    frames = plan_sections(cfg, _rng(seed))
    assert_valid_plan(cfg, frames)
    again = plan_sections(cfg, _rng(seed))
    assert [f.heading for f in again] == [f.heading for f in frames]  # same seed, same plan


def test_a_seed_that_used_to_fail_builds_a_facility():
    fac = build_facility(preset("default"), 9)  # greedy draw hit a dead end for seed 9
    assert_valid_plan(fac.config, plan_sections(fac.config, _rng(9)))
    assert fac.route.length > 90


def test_an_impossible_config_is_one_user_error():
    base = preset("small").model_dump()
    secs = [dict(base["sections"][0], turn="left", length=6.0, width=2.0, obstacles=())
            for _ in range(5)]  # four left turns close the square onto itself
    cfg = FacilityConfig.model_validate({**base, "sections": secs})
    with pytest.raises(UserError, match="overlap for every choice"):
        plan_sections(cfg, _rng(1))
