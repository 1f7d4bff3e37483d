"""The estimators every number and every band of the project rests on (SPEC §5.2, §7 item 4).

One home for the bootstrap: the report's intervals (``curiosity_paper.report``), the figures' bands
(``curiosity_paper.plots``) and the metrics tables all call these functions, with the defaults below.

* :func:`iqm`: the interquartile mean (SPEC §7 item 4).
* :func:`bootstrap_mean_ci`: the mean of a sample over seeds with its percentile-bootstrap interval
  (SPEC §5.2's 95 % bands over seeds; the report's intervals).
* :func:`bootstrap_mean_bands`: the same interval for every column of a (seeds, points) matrix at once,
  the bands of the curves. Column j gets exactly ``bootstrap_mean_ci`` of its finite values, with the
  same seed: one resampling rule, one random-number convention, one computation, vectorised over the
  columns (those with the same seeds present share one draw of indices).
* :func:`stratified_bootstrap_ci`: a statistic of a (seeds, tasks) score matrix, seeds resampled within
  each task column (rliable's stratified bootstrap, SPEC §7 item 4).
* :func:`probability_of_improvement` and :func:`probability_of_improvement_ci`: P(X > Y) of two score
  matrices, each resampled on its own within each task column (SPEC §7 item 4).

Resampling rule (every function): replicate r draws seed indices with replacement from
``numpy.random.default_rng(seed).integers(0, n, ...)``; the interval is the percentile interval, the
(1 − level)/2 and (1 + level)/2 quantiles of the replicates (``numpy.percentile``, linear interpolation).
A fixed seed gives identical results. The rliable package is not used (SPEC §7 item 4: it cannot be
imported next to pandas 3).

numpy and scipy only; no pandas, no I/O.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.stats import trim_mean

from curiosity_replay.validation import check_int, check_real, check_seed

__all__ = [
    "LEVEL",
    "N_RESAMPLES",
    "bootstrap_mean_bands",
    "bootstrap_mean_ci",
    "iqm",
    "probability_of_improvement",
    "probability_of_improvement_ci",
    "stratified_bootstrap_ci",
]

#: Default number of bootstrap replicates of every interval and band of the project (the report's
#: intervals and IQM table, the figures' bands). SPEC §7 item 4 asks for 50 000 in reported tables and
#: 2 000 for quick looks; the project uses 5 000 everywhere (``paper/REPRODUCTION.md`` says so), which
#: keeps a whole report and every figure's bands within seconds on two cores. One count for every use,
#: so a figure's band and the interval the report prints for the same seeds are the same numbers.
N_RESAMPLES = 5000
#: Default confidence level of every interval and band (the 95 % of SPEC §5.2 and §7 item 4).
LEVEL = 0.95

#: Largest number of booleans compared at once in the vectorised probability-of-improvement bootstrap;
#: more replicates are computed in chunks, drawn one after another from the same generator.
_PI_CHUNK_ELEMENTS = 1 << 22
#: Largest number of resampled values (float64, 32 MiB) the band bootstrap holds at once.
_BAND_CHUNK_ELEMENTS = 1 << 22


# --------------------------------------------------------------------------------------------------
# Checks and the percentile interval
# --------------------------------------------------------------------------------------------------


def _check_level(level: float) -> float:
    return check_real("level", level, 0.0, 1.0, low_open=True, high_open=True, hint="e.g. 0.95")


def _check_reps(reps: int) -> int:
    return check_int("reps", reps, 1, hint=f"e.g. {N_RESAMPLES}")


def _check_seed(seed: int) -> int:
    """The generator seed: a whole number (``True`` or 1.5 would seed ``default_rng`` as 1 or fail late)."""
    return check_seed("seed", seed)


def _percentiles(level: float) -> list[float]:
    """The two percentiles (in %) of the percentile interval at ``level``: 2.5 and 97.5 for 0.95."""
    alpha = 100.0 * (1.0 - level) / 2.0
    return [alpha, 100.0 - alpha]


def _percentile_interval(dist: np.ndarray, level: float) -> tuple[float, float]:
    """Percentile interval of a 1-D bootstrap distribution (shape (reps,))."""
    low, high = np.percentile(dist, _percentiles(level))
    return float(low), float(high)


def _score_matrix(x: Any, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ValueError(f"{name} must have shape (seeds, tasks) with at least one of each; got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf; drop or impute those scores first")
    return arr


def _stratified_resample(x: np.ndarray, reps: int, rng: np.random.Generator) -> np.ndarray:
    """(reps, n, k) replicates of x (n, k): seed indices drawn with replacement independently per task column."""
    n, k = x.shape
    idx = rng.integers(0, n, size=(reps, n, k))
    return x[idx, np.arange(k)]


# --------------------------------------------------------------------------------------------------
# The mean over seeds: intervals (report) and bands (figures), SPEC §5.2
# --------------------------------------------------------------------------------------------------


def _draws(k: int, reps: int, seed: int) -> np.ndarray:
    """The resampled indices of a sample of size k: shape (reps, k), from a fresh ``default_rng(seed)``."""
    return np.random.default_rng(seed).integers(0, k, size=(reps, k))


def _mean_intervals(samples: np.ndarray, reps: int, seed: int, level: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and percentile interval of the replicate means of each row of a NaN-free (c, k) matrix.

    Every row is one sample of size k and uses the same draw :func:`_draws` (k, reps, seed). The one
    computation behind :func:`bootstrap_mean_ci` (c = 1) and :func:`bootstrap_mean_bands` (c = points):
    each replicate mean is a reduction over a contiguous row of k values, so a row gets the same
    floating-point numbers whether it is bootstrapped alone or beside others. Rows are processed in
    chunks of at most :data:`_BAND_CHUNK_ELEMENTS` resampled values.
    """
    c, k = samples.shape
    mean = samples.mean(axis=1)
    if k == 1:
        return mean, mean.copy(), mean.copy()
    idx = _draws(k, reps, seed)
    low, high = np.empty(c), np.empty(c)
    step = max(1, _BAND_CHUNK_ELEMENTS // (reps * k))
    for lo in range(0, c, step):
        chunk = samples[lo:lo + step]
        dist = chunk[:, idx].reshape(-1, k).mean(axis=1).reshape(len(chunk), reps)
        low[lo:lo + step], high[lo:lo + step] = np.percentile(dist, _percentiles(level), axis=1)
    return mean, low, high


def bootstrap_mean_bands(values: Any, reps: int = N_RESAMPLES, seed: int = 0, level: float = LEVEL
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over seeds and its percentile-bootstrap band at every point of a curve (SPEC §5.2).

    Args:
        values: shape (seeds, points), e.g. the per-evaluation mean return of each seed at each
            evaluation step; NaN or inf marks a seed without a value at that point.
        reps: replicates (default :data:`N_RESAMPLES`). seed: generator seed. level: band level.

    Returns:
        (mean, low, high), each of shape (points,). Column j is exactly
        ``bootstrap_mean_ci(values[finite, j], reps, seed, level)`` (finite = its seeds with a value):
        (v, v, v) where one seed has a value and NaN where none has.

    Raises:
        ValueError: ``values`` is not 2-D, or ``reps`` / ``level`` is out of range.
    """
    reps, seed, level = _check_reps(reps), _check_seed(seed), _check_level(level)
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 2:
        raise ValueError(f"values must have shape (seeds, points); got shape {arr.shape}")
    n, m = arr.shape
    mean, low, high = (np.full(m, np.nan) for _ in range(3))
    if n == 0 or m == 0:
        return mean, low, high
    finite = np.isfinite(arr)
    # Columns with the same seeds present are samples of one size: bootstrapped together, one draw.
    patterns, group = np.unique(finite.T, axis=0, return_inverse=True)
    for g, rows in enumerate(patterns):
        cols = np.flatnonzero(group.ravel() == g)
        if rows.any():
            samples = np.ascontiguousarray(arr[rows][:, cols].T)  # (columns, seeds present)
            mean[cols], low[cols], high[cols] = _mean_intervals(samples, reps, seed, level)
    return mean, low, high


def bootstrap_mean_ci(values: Any, reps: int = N_RESAMPLES, seed: int = 0,
                      level: float = LEVEL) -> tuple[float, float, float]:
    """Mean of a 1-D sample (over seeds) with its percentile-bootstrap interval (SPEC §5.2; the report).

    Replicate r is the mean of ``values[idx[r]]`` with ``idx = default_rng(seed).integers(0, n, size=(reps, n))``;
    the interval is the percentile interval of the replicates at ``level``. A column of
    :func:`bootstrap_mean_bands` with the same seed gives the same three numbers.

    Args:
        values: shape (seeds,); must be non-empty and NaN-free.
        reps: replicates (default :data:`N_RESAMPLES`). seed: generator seed. level: CI level.

    Returns:
        (mean, low, high); (v, v, v) for a single value.

    Raises:
        ValueError: on an empty, non-1-D or NaN-containing sample.
    """
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"values must be a non-empty 1-D sample; got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("values contain NaN or inf; drop the missing seeds first")
    reps, seed, level = _check_reps(reps), _check_seed(seed), _check_level(level)
    mean, low, high = _mean_intervals(arr[None, :], reps, seed, level)
    return float(mean[0]), float(low[0]), float(high[0])


# --------------------------------------------------------------------------------------------------
# IQM, stratified bootstrap, probability of improvement (SPEC §7 item 4)
# --------------------------------------------------------------------------------------------------


def iqm(x: Any) -> float:
    """Interquartile mean: ``scipy.stats.trim_mean(x.ravel(), 0.25)`` (SPEC §7 item 4).

    Args:
        x: scores of any shape, typically (seeds, tasks); non-empty and NaN-free.

    Raises:
        ValueError: ``x`` is empty or contains NaN or inf.
    """
    arr = np.asarray(x, dtype=np.float64).ravel()
    if arr.size == 0:
        raise ValueError("x must hold at least one score; got an empty array")
    if not np.all(np.isfinite(arr)):
        raise ValueError("x contains NaN or inf; drop or impute those scores first")
    return float(trim_mean(arr, 0.25))


def _iqm_batched(xb: np.ndarray) -> np.ndarray:
    return np.asarray(trim_mean(xb.reshape(xb.shape[0], -1), 0.25, axis=1), dtype=np.float64)


def _mean_batched(xb: np.ndarray) -> np.ndarray:
    return np.asarray(xb.reshape(xb.shape[0], -1).mean(axis=1), dtype=np.float64)


#: Statistics with a vectorised form over a (reps, seeds, tasks) stack of replicates.
_BATCHED: dict[Callable[..., Any], Callable[[np.ndarray], np.ndarray]] = {iqm: _iqm_batched, np.mean: _mean_batched}


def stratified_bootstrap_ci(X: Any, statistic: Callable[[np.ndarray], float] = iqm, reps: int = N_RESAMPLES,
                            seed: int = 0, level: float = LEVEL) -> tuple[float, float, float]:
    """Point estimate and percentile CI of ``statistic`` by stratified bootstrap (SPEC §7 item 4, rliable-style).

    Each replicate resamples the seed (row) indices with replacement independently within each task
    column, then recomputes ``statistic`` on the (seeds, tasks) replicate. The interval is the
    (1−level)/2 and (1+level)/2 percentiles of the replicates (2.5 / 97.5 for level 0.95).

    Args:
        X: scores, shape (seeds, tasks); a 1-D array is one task. NaN-free.
        statistic: function of a (seeds, tasks) array returning a float; :func:`iqm` and ``np.mean`` are
            vectorised over replicates, any other is called once per replicate.
        reps: number of bootstrap replicates (default :data:`N_RESAMPLES`).
        seed: seed of the ``numpy.random.Generator`` (fixed seed → identical result).
        level: confidence level.

    Returns:
        (point, low, high) with point = statistic(X).
    """
    x = _score_matrix(X, "X")
    reps, seed, level = _check_reps(reps), _check_seed(seed), _check_level(level)
    rng = np.random.default_rng(seed)
    xb = _stratified_resample(x, reps, rng)
    batched = _BATCHED.get(statistic)
    if batched is not None:
        dist = batched(xb)
    else:
        dist = np.fromiter((float(statistic(b)) for b in xb), dtype=np.float64, count=reps)
    low, high = _percentile_interval(dist, level)
    return float(statistic(x)), low, high


def _pi_batched(xb: np.ndarray, yb: np.ndarray) -> np.ndarray:
    """P(X > Y) for stacks xb (r, n, k) and yb (r, m, k): shape (r,)."""
    gt = (xb[:, :, None, :] > yb[:, None, :, :]).mean(axis=(1, 2))
    eq = (xb[:, :, None, :] == yb[:, None, :, :]).mean(axis=(1, 2))
    return np.asarray((gt + 0.5 * eq).mean(axis=1), dtype=np.float64)


def _check_pair(X: Any, Y: Any) -> tuple[np.ndarray, np.ndarray]:
    x, y = _score_matrix(X, "X"), _score_matrix(Y, "Y")
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"X and Y must have the same number of tasks (columns); got {x.shape} and {y.shape}")
    return x, y


def probability_of_improvement(X: Any, Y: Any) -> float:
    """P(X > Y) = mean over tasks of (1/(n·m))·Σ_a Σ_b [1(x_a > y_b) + ½·1(x_a = y_b)] (SPEC §7 item 4).

    Args:
        X: scores of algorithm X, shape (n seeds, tasks).
        Y: scores of algorithm Y, shape (m seeds, tasks); m may differ from n, the tasks must match.

    Returns:
        A probability in [0, 1]; 0.5 when X and Y are identical.
    """
    x, y = _check_pair(X, Y)
    return float(_pi_batched(x[None], y[None])[0])


def probability_of_improvement_ci(X: Any, Y: Any, reps: int = N_RESAMPLES, seed: int = 0,
                                  level: float = LEVEL) -> tuple[float, float, float]:
    """P(X > Y) with a stratified bootstrap percentile CI (SPEC §7 item 4).

    Each replicate resamples X's seeds within each task column and, independently, Y's seeds within each
    task column (rliable's scheme: the two samples are not paired), and recomputes
    :func:`probability_of_improvement`. Replicates are computed in vectorised chunks; the result depends
    only on (X, Y, reps, seed, level).

    Args:
        X: shape (n, tasks). Y: shape (m, tasks). reps: replicates (default :data:`N_RESAMPLES`).
        seed: generator seed. level: CI level.

    Returns:
        (point, low, high).
    """
    x, y = _check_pair(X, Y)
    reps, seed, level = _check_reps(reps), _check_seed(seed), _check_level(level)
    rng = np.random.default_rng(seed)
    chunk = max(1, _PI_CHUNK_ELEMENTS // (x.shape[0] * y.shape[0] * x.shape[1]))
    parts = []
    for lo in range(0, reps, chunk):
        r = min(chunk, reps - lo)
        parts.append(_pi_batched(_stratified_resample(x, r, rng), _stratified_resample(y, r, rng)))
    low, high = _percentile_interval(np.concatenate(parts), level)
    return probability_of_improvement(x, y), low, high
