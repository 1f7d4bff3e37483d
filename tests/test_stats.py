"""The one bootstrap of the project (SPEC §5.2, §7 item 4): IQM, the percentile bootstrap of the mean over
seeds (the report's intervals) and its column form (the figures' bands), the stratified bootstrap and the
probability of improvement. Exact numbers and exact equalities, so every test can fail."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from curiosity_replay.analysis import stats
from curiosity_replay.analysis.stats import (
    LEVEL,
    N_RESAMPLES,
    bootstrap_mean_bands,
    bootstrap_mean_ci,
    iqm,
    probability_of_improvement,
    probability_of_improvement_ci,
    stratified_bootstrap_ci,
)

# --------------------------------------------------------------------------------------------------
# IQM, stratified bootstrap, probability of improvement (moved from test_metrics.py)
# --------------------------------------------------------------------------------------------------


def test_iqm_of_a_known_array():
    assert iqm(np.array([1.0, 2.0, 3.0, 4.0, 100.0, 5.0, 6.0, 7.0]).reshape(4, 2)) == 4.5  # mean of 3..6
    assert iqm(np.arange(8)) == 3.5



@pytest.mark.parametrize("x", [[], np.empty((0, 3)), [1.0, 2.0, math.nan, 4.0], [1.0, math.inf]],
                         ids=["empty", "empty-2d", "nan", "inf"])
def test_iqm_refuses_an_empty_or_non_finite_sample(x):
    # It returned NaN (with a warning) for all four, which then went on into a table or a verdict.
    with pytest.raises(ValueError, match="at least one score|NaN or inf"):
        iqm(x)

def test_stratified_bootstrap_ci_point_determinism_and_speed():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(8, 3))
    t0 = time.perf_counter()
    point, low, high = stratified_bootstrap_ci(x, reps=2000, seed=0)
    assert time.perf_counter() - t0 < 1.0
    assert point == iqm(x)
    assert low < point < high
    assert stratified_bootstrap_ci(x, reps=2000, seed=0) == (point, low, high)
    assert stratified_bootstrap_ci(x, reps=2000, seed=1) != (point, low, high)
    # The vectorised IQM path draws the same replicates as the generic per-replicate path.
    generic = stratified_bootstrap_ci(x, statistic=lambda a: iqm(a), reps=300, seed=5)
    fast = stratified_bootstrap_ci(x, reps=300, seed=5)
    assert generic == pytest.approx(fast, abs=1e-12)


def test_stratified_bootstrap_is_degenerate_for_constant_and_resamples_within_columns():
    assert stratified_bootstrap_ci(np.full((8, 3), 2.5), reps=500) == (2.5, 2.5, 2.5)
    # Each column constant: resampling within columns never changes the mean (pooling would).
    cols = np.tile([0.0, 10.0], (4, 1))
    assert stratified_bootstrap_ci(cols, statistic=np.mean, reps=500) == (5.0, 5.0, 5.0)
    # Columns resampled independently: col0 mean − col1 mean varies (a joint row resample would give 0).
    rows = np.array([[0.0, 0.0], [1.0, 1.0]])
    _, low, high = stratified_bootstrap_ci(rows, statistic=lambda a: float(a[:, 0].mean() - a[:, 1].mean()),
                                           reps=500)
    assert low < 0.0 < high


def test_probability_of_improvement_hand_values():
    x = np.array([[1.0, 0.0], [3.0, 0.0]])
    y = np.array([[2.0, 5.0], [3.0, 5.0], [0.0, 5.0]])
    # Task 1: x=1 beats 0 (1); x=3 beats 2 and 0, ties 3 (2.5) -> 3.5/6. Task 2: 0. Mean over tasks.
    assert probability_of_improvement(x, y) == pytest.approx(3.5 / 6 / 2)
    z = np.random.default_rng(0).normal(size=(8, 3))
    assert probability_of_improvement(z + 100.0, z) == 1.0
    assert probability_of_improvement(z, z + 100.0) == 0.0
    assert probability_of_improvement(z, z) == 0.5
    with pytest.raises(ValueError, match="same number of tasks"):
        probability_of_improvement(z, z[:, :2])


def test_probability_of_improvement_ci():
    z = np.random.default_rng(0).normal(size=(8, 3))
    assert probability_of_improvement_ci(z + 100.0, z[:5], reps=200) == (1.0, 1.0, 1.0)
    w = np.random.default_rng(1).normal(size=(6, 3))
    point, low, high = probability_of_improvement_ci(z, w, reps=2000, seed=3)
    assert point == probability_of_improvement(z, w)
    assert low <= point <= high and low < high
    assert probability_of_improvement_ci(z, w, reps=2000, seed=3) == (point, low, high)


# --------------------------------------------------------------------------------------------------
# The mean over seeds: the report's interval and the figures' band
# --------------------------------------------------------------------------------------------------


def test_bootstrap_mean_ci():
    assert bootstrap_mean_ci([4.0]) == (4.0, 4.0, 4.0)
    assert bootstrap_mean_ci([3.0, 3.0, 3.0]) == (3.0, 3.0, 3.0)
    mean, low, high = bootstrap_mean_ci([0.0, 1.0, 2.0, 5.0], reps=2000, seed=0)
    assert mean == 2.0 and 0.0 <= low < mean < high <= 5.0
    assert bootstrap_mean_ci([0.0, 1.0, 2.0, 5.0], reps=2000, seed=0) == (mean, low, high)
    with pytest.raises(ValueError, match="NaN"):
        bootstrap_mean_ci([1.0, math.nan])
    with pytest.raises(ValueError, match="non-empty"):
        bootstrap_mean_ci([])
    with pytest.raises(ValueError, match="level"):
        bootstrap_mean_ci([1.0, 2.0], level=1.5)
    with pytest.raises(ValueError, match="reps"):
        bootstrap_mean_ci([1.0, 2.0], reps=0)


def test_bootstrap_mean_ci_is_the_plain_percentile_bootstrap_with_the_shared_defaults():
    """The resampling rule written out: default_rng(seed) draws (reps, n) indices, percentiles 2.5 / 97.5."""
    v = np.array([1.0, 4.0, 2.0, 8.0, 5.0, 3.0, 7.0, 6.0, 0.5])
    idx = np.random.default_rng(3).integers(0, len(v), size=(N_RESAMPLES, len(v)))
    want = np.percentile(v[idx].mean(axis=1), [2.5, 97.5])
    m, lo, hi = bootstrap_mean_ci(v, seed=3)
    assert m == v.mean()
    assert (lo, hi) == pytest.approx(tuple(want), abs=1e-12)
    assert bootstrap_mean_ci(v, seed=3) == bootstrap_mean_ci(v, reps=N_RESAMPLES, seed=3, level=LEVEL)
    assert bootstrap_mean_ci(v, seed=4) != (m, lo, hi)
    wide = bootstrap_mean_ci(v, seed=3, level=0.99)
    assert wide[1] <= lo and wide[2] >= hi


@pytest.mark.parametrize("n_seeds", [2, 3, 8, 9, 17])
def test_every_band_point_is_exactly_the_interval_of_its_seeds(n_seeds):
    """One computation: column j of the bands is bootstrap_mean_ci of the seeds with a value at j, bit for bit
    (8 or more seeds is where a differently ordered sum would differ in the last bits)."""
    rng = np.random.default_rng(n_seeds)
    values = rng.normal(-300.0, 80.0, size=(n_seeds, 40))
    values[0, 5] = np.nan  # a seed without this evaluation (a shorter run)
    values[1:, 9] = np.nan  # a single seed: degenerate band
    values[:, 11] = np.nan  # no seed: NaN
    mean, low, high = bootstrap_mean_bands(values, seed=7)
    for j in range(values.shape[1]):
        present = values[np.isfinite(values[:, j]), j]
        if present.size == 0:
            assert np.isnan([mean[j], low[j], high[j]]).all()
            continue
        assert (mean[j], low[j], high[j]) == bootstrap_mean_ci(present, seed=7), j
    assert (mean[9], low[9], high[9]) == (values[0, 9],) * 3
    assert np.all(low[np.arange(40) != 11] <= high[np.arange(40) != 11])


def test_bands_are_chunked_without_changing_a_number(monkeypatch):
    values = np.random.default_rng(0).normal(size=(5, 12))
    whole = bootstrap_mean_bands(values, reps=400)
    monkeypatch.setattr(stats, "_BAND_CHUNK_ELEMENTS", 400 * 5 * 3)  # three columns per chunk
    chunked = bootstrap_mean_bands(values, reps=400)
    for a, b in zip(whole, chunked):
        np.testing.assert_array_equal(a, b)


def test_bands_check_their_input():
    with pytest.raises(ValueError, match=r"shape \(seeds, points\)"):
        bootstrap_mean_bands(np.zeros(3))
    with pytest.raises(ValueError, match="level"):
        bootstrap_mean_bands(np.zeros((2, 3)), level=0.0)
    mean, low, high = bootstrap_mean_bands(np.zeros((0, 4)))
    assert mean.shape == (4,) and np.isnan(mean).all() and np.isnan(low).all() and np.isnan(high).all()
    mean, low, high = bootstrap_mean_bands(np.full((4, 2), 2.5))
    np.testing.assert_array_equal(np.stack([mean, low, high]), 2.5)


@pytest.mark.parametrize("seed", [True, 1.5, -1, "0", None])
@pytest.mark.parametrize("call", [
    lambda seed: bootstrap_mean_bands(np.ones((3, 2)), seed=seed),
    lambda seed: bootstrap_mean_ci(np.ones(3), seed=seed),
    lambda seed: stratified_bootstrap_ci(np.ones((3, 2)), seed=seed),
    lambda seed: probability_of_improvement_ci(np.ones((3, 2)), np.ones((2, 2)), seed=seed),
], ids=["bands", "mean_ci", "stratified", "poi_ci"])
def test_every_bootstrap_refuses_a_seed_that_is_not_a_whole_number(call, seed):
    # default_rng took True as seed 1, and None as fresh entropy (an interval that changes from run to run).
    with pytest.raises(ValueError, match="seed must be an integer"):
        call(seed)
