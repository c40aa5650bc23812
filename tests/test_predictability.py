"""The plan's own unpredictability score: its yardstick, its sample, and that watching the
planner does not change the plan."""

import json

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from chaosmission.cli.main import main
from chaosmission.cli.show import predictability_text
from chaosmission.field.projection import LocalField
from chaosmission.planning.decomposition import Rect, decompose
from chaosmission.planning.grid import rasterize
from chaosmission.planning.pipeline import PlanSettings, plan_field
from chaosmission.planning.predictability import (
    REPORT_SAMPLE,
    Record,
    pooled_score,
    weighted_median,
)
from tests.conftest import PAPER_FRAME

SQUARE = LocalField(PAPER_FRAME, shapely.box(0, 0, 100, 100), (), None)
OPEN = dict(fence_margin_m=0.0, nofly_margin_m=0.0, swath_m=5.0)


def _square_record(sample=None) -> Record:
    grid = rasterize(SQUARE, 1.0, 0.0, 0.0, 0.0)
    return Record(decompose(grid, min_side_m=5.0), sample=sample)


def test_a_perfect_guess_scores_0_and_the_blind_guess_scores_1():
    rng = np.random.default_rng(1)
    points = rng.uniform(0, 100, (200, 2))
    seconds = rng.uniform(1, 10, 200)
    perfect, blind = _square_record(), _square_record()
    whole = Rect(0, 0, 100, 100)
    for p in points:
        perfect.add(p, p, "coverage")
        blind.add(whole.centre, p, "coverage")
    assert pooled_score([perfect], [seconds]).all == 0.0
    score = pooled_score([blind], [seconds])
    assert score.all == pytest.approx(1.0) and score.timed == pytest.approx(1.0)
    assert score.shares["coverage"] == 1.0 and np.isnan(score.phases["lap"])


def test_the_sample_is_spread_evenly_and_bounded():
    """Of 100 waypoints, between 4 and 8 are guessed, every 16th from the first, and only
    those guesses are made."""
    record = _square_record(sample=4)
    made = []
    for k in range(100):
        record.add(lambda k=k: made.append(k) or (50.0, 50.0), (10.0, 10.0 + k % 80),
                   "coverage")
    kept = np.flatnonzero(np.isfinite(record.observer))
    assert 4 <= len(kept) <= 8 and record.every == 16
    assert (kept % record.every == 0).all() and kept[0] == 0 and made == kept.tolist()


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(0, 1e3), min_size=1, max_size=51).filter(lambda v: len(v) % 2))
def test_with_equal_weights_the_weighted_median_is_the_median(values):
    values = np.array(values)
    assert weighted_median(values, np.ones(len(values))) == np.median(values)


def test_watching_the_planner_does_not_change_the_plan():
    watched = plan_field(SQUARE, PlanSettings(seed=3, **OPEN))
    plain = plan_field(SQUARE, PlanSettings(seed=3, score_predictability=False, **OPEN))
    np.testing.assert_array_equal(watched.path.uv, plain.path.uv)
    assert plain.predictability is None
    score = watched.predictability
    assert REPORT_SAMPLE <= score.guessed <= 2 * REPORT_SAMPLE + 1
    assert score.waypoints == len(watched.path.uv) - 1


def test_the_default_plan_of_the_square_keeps_the_observer_guessing():
    """The issue's goal on the square is 0.85 over 12 seeds (bench/predictability.py); one
    plan's sampled score is noisier, but a plan an observer could follow would score near
    0 (the paper's method scores 0.11)."""
    scores = [plan_field(SQUARE, PlanSettings(seed=s, **OPEN)).predictability.all
              for s in range(3)]
    assert np.median(scores) > 0.6


def test_report_and_show_carry_the_score(tmp_path, capsys):
    field = tmp_path / "square.geojson"
    ring = [[8.55, 47.4], [8.5513, 47.4], [8.5513, 47.4009], [8.55, 47.4009], [8.55, 47.4]]
    field.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"role": "geofence"},
         "geometry": {"type": "Polygon", "coordinates": [ring]}}]}))
    out = tmp_path / "plan"
    assert main(["plan", str(field), "--out", str(out), "--seed", "4"]) == 0
    block = json.loads((out / "report.json").read_text())["predictability"]
    assert block["all"] > 0.0 and block["timed"] > 0.0
    # The default pass: one loop of guided coverage, then the completion to its goal.
    assert block["phases"]["coverage"]["waypoint_share"] > 0.2
    assert block["phases"]["completion"]["waypoint_share"] > 0.2
    capsys.readouterr()
    assert main(["show", str(out)]) == 0
    assert "unpredictability: " in capsys.readouterr().out
    skipped = tmp_path / "plain"
    assert main(["plan", str(field), "--out", str(skipped), "--seed", "4",
                 "--no-predictability"]) == 0
    assert json.loads((skipped / "report.json").read_text())["predictability"] is None


def test_a_phase_whose_blind_guess_is_exact_scores_nan_not_infinity():
    """In a sub-region too narrow for a waypoint to be anywhere but its centre both errors
    are 0: the score says "nothing to hide" (nan, None in report.json) instead of failing."""
    record = _square_record()
    for _ in range(5):
        record.add((49.0, 50.0), (50.0, 50.0), "coverage")
    score = pooled_score([record], [np.ones(5)])
    assert np.isnan(score.all) and np.isnan(score.timed)
    assert score.as_dict()["all"] is None


def test_a_field_of_corridors_says_so():
    """The issue's corridor one swath wide has nothing to hide in: the score says how much
    of the field is like that, and show tells the operator."""
    ring = LocalField(PAPER_FRAME, shapely.box(0, 0, 100, 100),
                      (shapely.box(15, 15, 85, 85),), None)
    p = plan_field(ring, PlanSettings(seed=1, fence_margin_m=0.0, nofly_margin_m=0.0,
                                      swath_m=10.0))
    assert p.predictability.corridor_share == 1.0
    square = plan_field(SQUARE, PlanSettings(seed=1, **OPEN))
    assert square.predictability.corridor_share == 0.0
    text = predictability_text(p.predictability.as_dict())
    assert "100% of the free area lies in corridors" in text
    assert "corridors under" not in predictability_text(square.predictability.as_dict())


def test_show_says_why_laps_can_be_foreseen():
    """A lap's corners are known once it starts (its phase scores 0): the operator is told
    so, and what flies none, wherever a plan laps."""
    lapped = plan_field(SQUARE, PlanSettings(seed=1, **OPEN))
    unlapped = plan_field(SQUARE, PlanSettings(seed=1, perimeter=False, **OPEN))
    assert lapped.predictability.shares["lap"] > 0 == unlapped.predictability.shares["lap"]
    assert "--stealth high flies none" in predictability_text(lapped.predictability.as_dict())
    assert "laps" not in predictability_text(unlapped.predictability.as_dict())
