"""Tests of the SNR task-change detector (SPEC §2 d, §3.7, §6 "Detector unit test")."""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import pytest

from curiosity_replay.algos.detector import (
    DELTA,
    TRACE_KEYS,
    SNRDetector,
    detect,
    detect_trace,
    rolling_stats,
)

# ---------------------------------------------------------------------------------------------------
# helpers


def spec_stream() -> np.ndarray:
    """SPEC §6 deterministic stream: 1.0, alternating 0/2 on [100, 130) and [200, 230), 300 values."""
    s = np.ones(300)
    for a, b in ((100, 130), (200, 230)):
        seg = np.arange(a, b)
        s[a:b] = np.where(seg % 2 == 0, 0.0, 2.0)
    return s


def run_stream(
    signal: np.ndarray, n: int, k: int, m: float, record: bool = True
) -> tuple[SNRDetector, list[bool]]:
    det = SNRDetector(n, k, m, record_trace=record)
    fired = [det.update(v) for v in signal.tolist()]
    return det, fired


def naive_reference(signal: np.ndarray, n: int, k: int, m: float) -> tuple[list[int], list[int]]:
    """Third, deliberately naive implementation: per-window numpy stats and a plain loop (SPEC §3.7)."""
    K = 0
    cands: list[int] = []
    bounds: list[int] = []
    for t in range(n, len(signal)):
        w = signal[t - n + 1 : t + 1]
        mu = float(np.mean(w))
        snr = mu / (float(np.std(w)) + 1e-10)
        if snr < m * mu:
            cands.append(t)
            if K > k:
                bounds.append(t)
            K = 0
        else:
            K += 1
    return cands, bounds


def regime_signal(
    seed: int, length: int, seg_range: tuple[int, int], scale_range: tuple[float, float]
) -> np.ndarray:
    """Curiosity-like signal (non-negative, exponential noise) whose scale changes piecewise."""
    rng = np.random.default_rng(seed)
    parts = []
    total = 0
    while total < length:
        seg = int(rng.integers(*seg_range))
        scale = float(rng.uniform(*scale_range))
        kind = int(rng.integers(3))
        if kind == 0:
            part = rng.exponential(scale, seg)
        elif kind == 1:
            part = scale * rng.chisquare(2.0, seg) / 2.0
        else:
            part = np.abs(scale + 0.3 * scale * rng.standard_normal(seg))
        parts.append(part)
        total += seg
    return np.concatenate(parts)[:length]


def assert_traces_identical(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> None:
    assert set(a) == set(b) == set(TRACE_KEYS)
    for key in TRACE_KEYS:
        assert a[key].dtype == b[key].dtype, key
        assert a[key].shape == b[key].shape, key
        if a[key].dtype.kind == "f":
            assert np.array_equal(a[key], b[key], equal_nan=True), key
        else:
            assert np.array_equal(a[key], b[key]), key


# ---------------------------------------------------------------------------------------------------
# SPEC §6 deterministic stream


def test_spec_stream_streaming() -> None:
    s = spec_stream()
    det, fired = run_stream(s, 10, 20, 1.5)
    assert det.boundaries == [104, 204]
    assert [i for i, f in enumerate(fired) if f] == [104, 204]
    tr = det.trace()
    cand = np.flatnonzero(tr["candidate"])
    assert cand.size == 62
    assert cand[0] == 104 and cand[-1] == 234
    assert np.flatnonzero(tr["boundary"]).tolist() == [104, 204]
    # The boundary fires on a candidate preceded by > k quiet values: K before 104 is 104 - 10 = 94.
    assert tr["quiet_count"][103] == 94 and tr["quiet_count"][104] == 0
    assert det.n_seen == 300


def test_spec_stream_offline() -> None:
    s = spec_stream()
    assert detect(s, 10, 20, 1.5).tolist() == [104, 204]
    assert detect(s, 10, 20, 1.5).dtype == np.int64
    tr = detect_trace(s, 10, 20, 1.5)
    cand = np.flatnonzero(tr["candidate"])
    assert cand.size == 62 and cand[0] == 104 and cand[-1] == 234
    assert np.flatnonzero(tr["boundary"]).tolist() == [104, 204]
    naive_c, naive_b = naive_reference(s, 10, 20, 1.5)
    assert naive_c == cand.tolist() and naive_b == [104, 204]


def test_spec_stream_no_value_near_threshold() -> None:
    """SPEC §6: window variances are multiples of 0.01, far from σ² = 4/9."""
    s = spec_stream()
    _, std = rolling_stats(s, 10)
    var = std[10:] ** 2
    assert np.allclose(var * 100, np.round(var * 100), atol=1e-9)
    assert np.min(np.abs(var - 4 / 9)) > 1e-3


def test_spec_stream_traces_agree() -> None:
    s = spec_stream()
    det, _ = run_stream(s, 10, 20, 1.5)
    a = det.trace()
    b = detect_trace(s, 10, 20, 1.5)
    for key in ("index", "value", "candidate", "quiet_count", "boundary"):
        assert np.array_equal(a[key], b[key]), key
    for key in ("mean", "std", "snr"):
        assert np.all(np.isnan(a[key][:10])) and np.all(np.isnan(b[key][:10]))
        np.testing.assert_allclose(a[key][10:], b[key][10:], rtol=1e-9, atol=1e-12)


# ---------------------------------------------------------------------------------------------------
# Window statistics


def test_filling_phase() -> None:
    det = SNRDetector(5, 0, 1e12, record_trace=True)  # with m = 1e12 every positive window is a candidate
    for i in range(5):
        assert det.update(1.0 + i) is False
        assert det.n_seen == i + 1
        assert math.isnan(det.mean) and math.isnan(det.std) and math.isnan(det.snr)
        assert det.candidate is False and det.quiet_count == 0
    det.update(10.0)  # first test on the (n+1)-th value, window = values 1..5
    assert det.mean == pytest.approx(np.mean([2, 3, 4, 5, 10]), rel=1e-12)
    assert det.std == pytest.approx(np.std([2, 3, 4, 5, 10]), rel=1e-12)
    assert det.candidate is True
    assert det.boundaries == []  # K = 0 before the first tested value: 0 > 0 is false
    tr = det.trace()
    assert tr["candidate"].tolist() == [False] * 5 + [True]


@pytest.mark.parametrize("n", [1, 2, 7, 64, 600])
def test_window_stats_match_numpy(n: int) -> None:
    rng = np.random.default_rng(100 + n)
    x = np.concatenate(
        [rng.exponential(0.5, 3000), 5.0 + rng.standard_normal(3000), rng.exponential(3.0, 3000)]
    )
    _, ref_std = rolling_stats(x, n)
    ref_var = ref_std**2
    det = SNRDetector(n, 10, 1.5)
    checks = strict = 0
    for t, v in enumerate(x.tolist()):
        det.update(v)
        if t >= n and (t % 37 == 0 or t % n == n - 1 or t % n == 0):
            w = x[t - n + 1 : t + 1]
            mu, sd = float(np.mean(w)), float(np.std(w))
            assert det.mean == pytest.approx(mu, rel=1e-9, abs=1e-300)
            # The sliding M2 carries the rounding of the values that passed through the window in the
            # last <= n updates, so its absolute error scales with the largest recent window variance.
            recent = float(np.nanmax(ref_var[max(n, t - n) : t + 1]))
            assert abs(det.std**2 - sd**2) <= 1e-9 * sd**2 + 1e-12 * recent
            if sd**2 >= 1e-3 * recent:  # the usual case: SPEC §3.7's relative 1e-9 on the std itself
                assert det.std == pytest.approx(sd, rel=1e-9, abs=1e-300)
                assert det.snr == pytest.approx(mu / (sd + DELTA), rel=1e-8)
                strict += 1
            checks += 1
    assert checks > 200
    assert strict >= 0.9 * checks


def test_long_stream_numerical_stability() -> None:
    """2 million values around 1e6 (noise std 1 then 3): sliding stats stay within 1e-9 of numpy."""
    n = 500
    rng = np.random.default_rng(7)
    L = 2_000_000
    x = 1e6 + rng.standard_normal(L)
    x[L // 2 :] = 1e6 + 3.0 * rng.standard_normal(L - L // 2)
    det = SNRDetector(n, 1000, 1.5)
    update = det.update
    # Checkpoints at every phase of the recompute cycle, spread over the whole stream.
    checkpoints = sorted(set(rng.integers(n, L, 300).tolist()) | {n, n + n - 1, L - 1, L // 2 + n // 2})
    values = x.tolist()
    start = 0
    worst_mean = worst_std = 0.0
    for cp in checkpoints:
        for v in values[start : cp + 1]:
            update(v)
        start = cp + 1
        w = x[cp - n + 1 : cp + 1]
        mu, sd = float(np.mean(w)), float(np.std(w))
        worst_mean = max(worst_mean, abs(det.mean - mu) / abs(mu))
        worst_std = max(worst_std, abs(det.std - sd) / sd)
    assert det.n_seen == L
    assert worst_mean < 1e-9
    assert worst_std < 1e-9
    # σ ≈ 3 > 1/m = 0.667 and μ > 0, so the last value is a candidate (the mean cancels in the test)
    assert det.candidate is True


def test_rolling_stats_definition_and_chunking() -> None:
    rng = np.random.default_rng(3)
    x = rng.exponential(1.0, 1000)
    n = 13
    mean, std = rolling_stats(x, n)
    assert mean.shape == std.shape == (1000,)
    assert np.all(np.isnan(mean[:n])) and np.all(np.isnan(std[:n]))
    for t in (n, n + 1, 500, 999):
        assert mean[t] == np.mean(x[t - n + 1 : t + 1])
        assert std[t] == np.std(x[t - n + 1 : t + 1])
    m2, s2 = rolling_stats(x, n, chunk_elems=7)  # chunk of 1 row at a time
    assert np.array_equal(mean, m2, equal_nan=True) and np.array_equal(std, s2, equal_nan=True)
    m3, s3 = rolling_stats(x[:n], n)  # no tested value
    assert np.all(np.isnan(m3)) and np.all(np.isnan(s3))


# ---------------------------------------------------------------------------------------------------
# Streaming vs offline vs naive


@pytest.mark.parametrize(
    "seed, length, n, k, m, seg_range, scale_range, min_flips",
    [
        (0, 120_000, 600, 2000, 1.5, (5_000, 30_000), (0.1, 1.2), 4),  # Pendulum-like parameters
        (1, 120_000, 50, 100, 1.5, (200, 5_000), (0.3, 1.0), 500),  # std crosses 0.667 very often
        (2, 150_000, 200, 300, 2.5, (1_000, 10_000), (0.1, 0.8), 50),  # Hopper-like threshold 0.4
        (3, 100_000, 20, 0, 0.2, (500, 3_000), (1.0, 9.0), 500),  # Walker-like threshold 5, k = 0
        (4, 60_000, 1, 3, 1.5, (100, 1_000), (0.1, 2.0), 0),  # n = 1: σ = 0, never a candidate here
    ],
)
def test_streaming_matches_offline(
    seed: int,
    length: int,
    n: int,
    k: int,
    m: float,
    seg_range: tuple[int, int],
    scale_range: tuple[float, float],
    min_flips: int,
) -> None:
    x = regime_signal(seed, length, seg_range, scale_range)
    det, fired = run_stream(x, n, k, m)
    a = det.trace()
    b = detect_trace(x, n, k, m)
    assert np.array_equal(a["candidate"], b["candidate"])
    assert np.array_equal(a["quiet_count"], b["quiet_count"])
    assert np.array_equal(a["boundary"], b["boundary"])
    assert det.boundaries == detect(x, n, k, m).tolist() == np.flatnonzero(fired).tolist()
    np.testing.assert_allclose(a["mean"][n:], b["mean"][n:], rtol=1e-9)
    np.testing.assert_allclose(a["std"][n:], b["std"][n:], rtol=1e-9, atol=1e-12)
    flips = int(np.count_nonzero(np.diff(b["candidate"][n:].astype(np.int8))))
    if n > 1:
        # Not vacuous: the signal crosses the threshold and the detector fires.
        assert flips >= min_flips
        assert len(det.boundaries) >= 2
    else:
        assert not b["candidate"].any() and det.boundaries == []


def test_streaming_offline_naive_small_signals() -> None:
    for seed in range(20):
        rng = np.random.default_rng(1000 + seed)
        n = int(rng.integers(1, 30))
        k = int(rng.integers(0, 40))
        m = float(rng.choice([0.5, 1.5, 2.5, 1e12]))
        x = regime_signal(seed, int(rng.integers(50, 2000)), (20, 300), (0.05, 2.0))
        naive_c, naive_b = naive_reference(x, n, k, m)
        det, _ = run_stream(x, n, k, m)
        assert np.flatnonzero(det.trace()["candidate"]).tolist() == naive_c
        assert det.boundaries == naive_b
        assert detect(x, n, k, m).tolist() == naive_b
        assert np.flatnonzero(detect_trace(x, n, k, m)["candidate"]).tolist() == naive_c


# ---------------------------------------------------------------------------------------------------
# The boundary rule (K > k, strict; fire once; K resets on every candidate)


def quiet_then_candidate(n: int, quiet: int) -> np.ndarray:
    """n filling values, `quiet` tested non-candidates (constant window), then one candidate (a jump)."""
    return np.concatenate([np.ones(n + quiet), [5.0]])


@pytest.mark.parametrize("k", [0, 1, 5, 37])
def test_fires_after_k_plus_one_quiet_not_after_k(k: int) -> None:
    n, m = 4, 1.5
    # window [1, 1, 1, 5]: μ = 2, σ = √3 > 1/m, a candidate; constant windows have σ = 0, not candidates
    hit = quiet_then_candidate(n, k + 1)
    det, fired = run_stream(hit, n, k, m)
    assert det.candidate is True
    assert det.trace()["quiet_count"][-2] == k + 1
    assert det.boundaries == [n + k + 1] and fired[-1] is True
    assert detect(hit, n, k, m).tolist() == [n + k + 1]

    miss = quiet_then_candidate(n, k)
    det, fired = run_stream(miss, n, k, m)
    assert det.candidate is True
    assert det.boundaries == [] and not any(fired)
    assert detect(miss, n, k, m).tolist() == []
    assert det.quiet_count == 0  # K reset by the candidate even though nothing fired


def test_fire_once_and_reset_on_every_candidate() -> None:
    n, k, m = 4, 3, 1.5
    # 6 quiet values, a run of candidates (only the first fires), 3 quiet (= k, no fire), a candidate,
    # then 4 quiet (> k) and a candidate (fires).
    x = np.concatenate(
        [
            np.ones(n + 6),
            [5.0, 5.0, 5.0],  # candidates: σ of [1,1,1,5], [1,1,5,5], [1,5,5,5] all > 0.667
            np.full(4, 5.0),  # window back to constant 5: the first of these still holds a 1
            np.full(3, 5.0),
        ]
    )
    det, _ = run_stream(x, n, k, m)
    tr = det.trace()
    c = np.flatnonzero(tr["candidate"]).tolist()
    assert c == [10, 11, 12]
    assert det.boundaries == [10]
    # K counts tested non-candidates since the last candidate
    assert tr["quiet_count"][13:].tolist() == list(range(1, len(x) - 13 + 1))

    # exact k quiet after a candidate: no fire; k + 1: fire
    # 5 quiet values (> k), a candidate at 9 (fires), candidates at 10, 11 while the 1s leave the window,
    # exactly k = 3 quiet constant windows (12, 13, 14), then a candidate at 15 (a drop to 1): no fire.
    y = np.concatenate([np.ones(n + 5), [5.0], np.full(n + 1, 5.0), [1.0]])
    det, _ = run_stream(y, n, k, m)
    tr = det.trace()
    cands = np.flatnonzero(tr["candidate"]).tolist()
    assert cands[0] == 9 and det.boundaries[0] == 9
    last = cands[-1]
    assert last == len(y) - 1
    quiet_before = tr["quiet_count"][last - 1]
    assert quiet_before == 3 == k  # exactly k quiet values: no boundary
    assert det.boundaries == [9]
    assert detect(y, n, k, m).tolist() == [9]


def test_rule_property_on_random_signal() -> None:
    """On a noisy signal: boundary ⇔ candidate ∧ (tested non-candidates immediately before) > k."""
    x = regime_signal(11, 80_000, (200, 4_000), (0.2, 1.2))
    n, k, m = 40, 150, 1.5
    det, _ = run_stream(x, n, k, m)
    tr = det.trace()
    cand = tr["candidate"]
    run = 0
    expected = []
    for t in range(n, len(x)):
        if cand[t]:
            if run > k:
                expected.append(t)
            run = 0
        else:
            run += 1
    assert det.boundaries == expected
    assert len(expected) >= 3
    # every candidate preceded by <= k quiet values is not a boundary
    for c in np.flatnonzero(cand).tolist():
        before = int(tr["quiet_count"][c - 1]) if c - 1 >= n else 0
        assert tr["boundary"][c] == (before > k)


# ---------------------------------------------------------------------------------------------------
# μ = 0


def test_zero_window_is_never_a_candidate() -> None:
    # m = 1e12: 1/m = 1e-12 < δ, so every window with μ > 0 (even a constant one) is a candidate ...
    n, k, m = 8, 0, 1e12
    det, _ = run_stream(np.ones(20), n, k, m)
    assert det.candidate is True
    # ... but an all-zero window (μ = 0) is not: snr = 0 and 0 < m·0 is false.
    det, fired = run_stream(np.zeros(50), n, k, m)
    tr = det.trace()
    assert not tr["candidate"].any() and not any(fired)
    assert det.mean == 0.0 and det.std == 0.0 and det.snr == 0.0
    assert not detect_trace(np.zeros(50), n, k, m)["candidate"].any()


def test_zero_window_after_nonzero_values() -> None:
    """Sliding-mean drift must not turn an all-zero window into a candidate (μ must come out as 0)."""
    rng = np.random.default_rng(5)
    n, k, m = 50, 0, 1e12
    for _ in range(10):
        head = rng.exponential(rng.uniform(0.1, 10.0), int(rng.integers(n, 20 * n)))
        x = np.concatenate([head, np.zeros(3 * n)])
        det, _ = run_stream(x, n, k, m)
        a = det.trace()
        b = detect_trace(x, n, k, m)
        tail = slice(len(head) + n - 1, None)  # windows made only of zeros
        assert not a["candidate"][tail].any()
        assert np.all(a["mean"][tail] == 0.0) and np.all(a["std"][tail] == 0.0)
        assert np.array_equal(a["candidate"], b["candidate"])


def test_tiny_positive_window_after_large_values() -> None:
    """μ > 0 tiny, after large values: a sliding mean that drifted below 0 would flip the literal test.

    With exact statistics, snr < m·μ ⇔ σ + δ > 1/m, false for a window of 1e-20s; a drifted μ < 0 would
    instead make it σ + δ < 1/m, true. The streaming detector must agree with the offline one.
    """
    rng = np.random.default_rng(8)
    n, k, m = 50, 0, 1.5
    drifted = 0
    for _ in range(20):
        head = rng.exponential(rng.uniform(0.1, 10.0), int(rng.integers(n, 20 * n)))
        x = np.concatenate([head, np.full(3 * n, 1e-20)])
        det, _ = run_stream(x, n, k, m)
        a = det.trace()
        b = detect_trace(x, n, k, m)
        tail = slice(len(head) + n - 1, None)
        assert not b["candidate"][tail].any()
        assert not a["candidate"][tail].any()
        assert np.all(a["mean"][tail] >= 0.0)
        assert np.array_equal(a["candidate"], b["candidate"])
        # how often naive sliding arithmetic alone would have gone negative (keeps the test meaningful)
        mu = float(np.mean(head[-n:]))
        for old, new in zip(
            x[len(head) - n : len(head) + 2 * n].tolist(), x[len(head) : len(head) + 3 * n].tolist()
        ):
            mu = mu + (new - old) / n
            if mu < 0.0:
                drifted += 1
                break
    assert drifted >= 3


# ---------------------------------------------------------------------------------------------------
# Checkpointing


@pytest.mark.parametrize("cut", [0, 3, 9, 10, 57, 600, 601, 1234, 29_999])
def test_state_dict_round_trip(cut: int) -> None:
    x = regime_signal(21, 30_000, (300, 3_000), (0.2, 1.2))
    n, k, m = 10 if cut < 20 else 600, 50, 1.5
    ref = SNRDetector(n, k, m, record_trace=True)
    for v in x[:cut].tolist():
        ref.update(v)
    state = copy.deepcopy(ref.state_dict())
    restored = SNRDetector(n, k, m, record_trace=True)
    restored.load_state_dict(state)
    assert restored.n_seen == ref.n_seen == cut
    out_ref = []
    out_res = []
    for v in x[cut:].tolist():
        out_ref.append(ref.update(v))
        out_res.append(restored.update(v))
        assert restored.mean == ref.mean or (math.isnan(restored.mean) and math.isnan(ref.mean))
        assert restored.std == ref.std or (math.isnan(restored.std) and math.isnan(ref.std))
        assert restored.quiet_count == ref.quiet_count and restored.candidate == ref.candidate
    assert out_res == out_ref
    assert restored.boundaries == ref.boundaries
    assert_traces_identical(restored.trace(), ref.trace())
    # and both equal an uninterrupted run
    fresh, _ = run_stream(x, n, k, m)
    assert_traces_identical(fresh.trace(), ref.trace())


def test_state_dict_is_a_copy_and_round_trips_without_trace() -> None:
    x = regime_signal(22, 5_000, (300, 1_000), (0.2, 1.2))
    det = SNRDetector(30, 5, 1.5)
    for v in x[:2000].tolist():
        det.update(v)
    state = det.state_dict()
    assert "trace" not in state
    snapshot = copy.deepcopy(state)
    for v in x[2000:3000].tolist():
        det.update(v)
    for key, val in snapshot.items():  # state_dict did not alias the live state
        if isinstance(val, np.ndarray):
            assert np.array_equal(state[key], val)
        else:
            assert state[key] == val or (isinstance(val, float) and math.isnan(val))
    a = SNRDetector(30, 5, 1.5)
    a.load_state_dict(snapshot)
    b = SNRDetector(30, 5, 1.5)
    for v in x[:2000].tolist():
        b.update(v)
    assert [a.update(v) for v in x[2000:].tolist()] == [b.update(v) for v in x[2000:].tolist()]
    assert a.boundaries == b.boundaries and a.mean == b.mean and a.std == b.std


def test_load_state_dict_rejects_mismatches() -> None:
    src = SNRDetector(10, 5, 1.5, record_trace=True)
    for v in np.linspace(0.0, 3.0, 40).tolist():
        src.update(v)
    state = src.state_dict()
    for other in (
        SNRDetector(11, 5, 1.5, record_trace=True),
        SNRDetector(10, 6, 1.5, record_trace=True),
        SNRDetector(10, 5, 2.5, record_trace=True),
        SNRDetector(10, 5, 1.5),
    ):
        with pytest.raises(ValueError):
            other.load_state_dict(state)
    bad = copy.deepcopy(state)
    bad["window"] = np.zeros(9)
    target = SNRDetector(10, 5, 1.5, record_trace=True)
    with pytest.raises(ValueError, match="window"):
        target.load_state_dict(bad)
    bad = copy.deepcopy(state)
    bad["trace"]["mean"] = bad["trace"]["mean"][:-1]
    with pytest.raises(ValueError, match="mean"):
        target.load_state_dict(bad)
    bad = copy.deepcopy(state)
    del bad["m2"]
    with pytest.raises(ValueError, match="m2"):
        target.load_state_dict(bad)
    assert target.n_seen == 0  # a rejected load leaves the detector untouched
    target.load_state_dict(state)
    assert target.n_seen == 40


# ---------------------------------------------------------------------------------------------------
# Validation


@pytest.mark.parametrize(
    "kwargs, name, rng_text",
    [
        ({"n": 0}, "n", ">= 1"),
        ({"n": -3}, "n", ">= 1"),
        ({"n": 2.5}, "n", ">= 1"),
        ({"n": True}, "n", ">= 1"),
        ({"n": "10"}, "n", ">= 1"),
        ({"k": -1}, "k", ">= 0"),
        ({"k": 1.0}, "k", ">= 0"),
        ({"m": 0.0}, "m", "> 0"),
        ({"m": -1.5}, "m", "> 0"),
        ({"m": math.nan}, "m", "> 0"),
        ({"m": math.inf}, "m", "> 0"),
        ({"m": "1.5"}, "m", "> 0"),
    ],
)
def test_bad_parameters(kwargs: dict[str, object], name: str, rng_text: str) -> None:
    params: dict[str, object] = {"n": 10, "k": 20, "m": 1.5}
    params.update(kwargs)
    with pytest.raises(ValueError, match=rf"^{name} \(") as exc:
        SNRDetector(params["n"], params["k"], params["m"])  # type: ignore[arg-type]
    assert rng_text in str(exc.value)
    with pytest.raises(ValueError, match=rf"^{name} \("):
        detect(np.ones(50), params["n"], params["k"], params["m"])  # type: ignore[arg-type]


def test_accepts_numpy_scalars() -> None:
    det = SNRDetector(np.int64(3), np.int32(0), np.float32(1.5))  # type: ignore[arg-type]
    assert (det.n, det.k, det.m) == (3, 0, 1.5)
    assert det.update(np.float32(0.5)) is False  # type: ignore[arg-type]
    assert type(det.n) is int and type(det.m) is float


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, np.float64("nan")])
@pytest.mark.parametrize("n_before", [0, 4, 25])
def test_non_finite_value_rejected_state_unchanged(bad: float, n_before: int) -> None:
    det = SNRDetector(10, 2, 1.5, record_trace=True)
    x = regime_signal(9, 40, (5, 10), (0.5, 2.0))
    for v in x[:n_before].tolist():
        det.update(v)
    before = copy.deepcopy(det.state_dict())
    with pytest.raises(ValueError, match="value"):
        det.update(bad)
    after = det.state_dict()
    assert set(after) == set(before)
    for key, val in before.items():
        if key == "trace":
            assert_traces_identical(after[key], val)
        elif isinstance(val, np.ndarray):
            assert np.array_equal(after[key], val)
        elif isinstance(val, float) and math.isnan(val):
            assert math.isnan(after[key])
        else:
            assert after[key] == val, key
    # and the stream continues as if the bad value never came
    ref, _ = run_stream(x, 10, 2, 1.5)
    for v in x[n_before:].tolist():
        det.update(v)
    assert_traces_identical(det.trace(), ref.trace())


@pytest.mark.parametrize("bad", ["0.3", b"0.3", np.str_("0.3"), True, False, np.bool_(True), np.array(True)])
def test_a_string_or_bool_value_is_refused_and_leaves_the_state_unchanged(bad: Any) -> None:
    # float() takes "0.3" and True; either would enter the window as a value of the stream.
    det = SNRDetector(3, 2, 1.5)
    det.update(0.5)
    with pytest.raises(ValueError, match=r"value must be a real number .*; got"):
        det.update(bad)
    assert det.n_seen == 1
    assert det.update(np.float32(0.5)) is False and det.update(2) is False and det.n_seen == 3


def test_offline_rejects_non_finite_signal() -> None:
    x = np.ones(30)
    x[17] = np.nan
    with pytest.raises(ValueError, match="finite"):
        detect(x, 5, 1, 1.5)
    with pytest.raises(ValueError, match="1-D"):
        rolling_stats(np.ones((3, 4)), 2)


def test_trace_requires_record_flag() -> None:
    with pytest.raises(RuntimeError):
        SNRDetector(3, 1, 1.5).trace()
