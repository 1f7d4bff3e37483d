"""Tests of the scale-free task separator (curiosity_replay.algos.shift_detector) on synthetic streams
whose answer is known: a step change, stationary noise, a slow drift, a task that recurs; its threshold
formula, scale invariance, an independent numpy re-implementation, input checks and the state round trip."""

from __future__ import annotations

import copy
import math
from statistics import NormalDist
from typing import Any

import numpy as np
import pytest

from curiosity_replay.algos.buffers import make_buffer
from curiosity_replay.algos.shift_detector import (
    BLOCK,
    CLIP,
    DEFAULT_ARL,
    HALF_LIFE,
    RUN,
    TRACE_KEYS,
    WARMUP,
    LogShiftDetector,
    detect_log_shift,
    threshold,
)
from curiosity_replay.experiments.config import RunConfig, load_config
from curiosity_replay.experiments.config_fields import ConfigError
from helpers import push_stream

#: The longest delay of a change that lifts every following block above the threshold: the change
#: can fall on the first value of a block, which then needs RUN full blocks after the one it starts in.
MAX_DELAY = (RUN + 1) * BLOCK - 1


def curiosity(rng: np.random.Generator, scales: list[tuple[int, float]], dof: int = 1) -> np.ndarray:
    """A squared-error stream: segments of (length, error scale s), values s²·χ²_dof / dof."""
    return np.concatenate([s * s * rng.chisquare(dof, n) / dof for n, s in scales])


def reference(signal: np.ndarray, arl: float) -> list[int]:
    """An independent numpy version of the rule (block medians by reshape, no streaming state)."""
    c = -NormalDist().inv_cdf((1 + math.sqrt(1 + 4 * arl / BLOCK)) / (2 * arl / BLOCK))
    a = 1 - 0.5 ** (1 / HALF_LIFE)
    y = np.log(np.maximum(np.asarray(signal, float), np.finfo(float).tiny))
    nb = len(y) // BLOCK
    blocks = y[: nb * BLOCK].reshape(nb, BLOCK)
    medians = np.median(blocks, axis=1)
    out: list[int] = []
    mu = sd = math.nan
    warm = run = 0
    for j, med in enumerate(medians):
        if math.isnan(sd):
            mad = np.median(np.abs(blocks[j] - med))
            sd = max(math.sqrt(math.pi / 2) * 1.482602218505602 * mad / math.sqrt(BLOCK), 1e-6)
        if warm < WARMUP:
            warm += 1
            mu = med if warm == 1 else mu + (med - mu) / warm
            continue
        z = (med - mu) / sd
        if z > c:
            run += 1
            if run == RUN:
                out.append((j + 1) * BLOCK - 1)
                run = warm = 0
            continue
        run = 0
        r = float(np.clip(z, -CLIP, CLIP)) * sd
        mu += a * r
        sd = max((1 - a) * sd + a * math.sqrt(math.pi / 2) * abs(r), 1e-6)
    return out


# ---------------------------------------------------------------------------------------------------
# the threshold


def test_threshold_solves_the_run_of_two_waiting_time() -> None:
    for arl in (1e4, 1e6, DEFAULT_ARL, 1e15):
        p = 1 - NormalDist().cdf(threshold(arl))
        assert BLOCK * (1 + p) / p**2 == pytest.approx(arl, rel=1e-6)
    assert threshold(1e6) < threshold(1e8) < threshold(1e10)
    assert LogShiftDetector(1e8).threshold == threshold(1e8)


def test_the_waiting_time_formula_by_simulation() -> None:
    """(1 + p)/p² blocks until two consecutive exceedances, for independent blocks (Feller §XIII.7)."""
    rng = np.random.default_rng(3)
    p = 0.2
    waits = []
    for _ in range(4000):
        run = n = 0
        while run < 2:
            n += 1
            run = run + 1 if rng.random() < p else 0
        waits.append(n)
    assert np.mean(waits) == pytest.approx((1 + p) / p**2, rel=0.05)


@pytest.mark.parametrize("arl", [0, 150, -1.0, math.inf, math.nan, "1e10", True])
def test_bad_arl_is_refused(arl: object) -> None:
    with pytest.raises(ValueError, match="arl"):
        LogShiftDetector(arl)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------------
# synthetic streams whose answer is known


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("dof", [1, 3])
def test_a_step_change_is_found_once_within_the_bounded_delay(seed: int, dof: int) -> None:
    rng = np.random.default_rng(seed)
    change = 6_010  # not on a block boundary
    x = curiosity(rng, [(change, 1e-2), (8_000, 1.0)], dof)  # the error scale grows 100-fold
    found = detect_log_shift(x)
    assert len(found) == 1
    assert change <= found[0] <= change + MAX_DELAY
    assert (found[0] + 1) % BLOCK == 0  # reported on the last value of a block


def test_no_detection_on_stationary_noise_at_the_default_rate() -> None:
    rng = np.random.default_rng(11)
    for dof in (1, 6):
        assert detect_log_shift(curiosity(rng, [(200_000, 0.05)], dof)).size == 0


def test_false_alarms_of_stationary_noise_follow_the_nominal_rate() -> None:
    """At a low ARL the false alarms on i.i.d. squared errors are within a factor 4 of length / arl (the
    baseline is estimated, so the rate is only nominal)."""
    rng = np.random.default_rng(5)
    arl, length = 1e5, 500_000
    n = detect_log_shift(curiosity(rng, [(length, 1.0)]), arl).size
    assert length / arl / 4 <= n <= length / arl * 4


def test_a_slow_drift_is_no_boundary() -> None:
    """Curiosity that falls (a task being learnt) or rises tenfold over 20 000 values fires nothing."""
    rng = np.random.default_rng(2)
    t = np.arange(60_000)
    level = np.concatenate([np.geomspace(1.0, 1e-3, 20_000), np.geomspace(1e-3, 1e-2, 20_000),
                            np.full(20_000, 1e-2)])
    x = level * rng.chisquare(1, t.size)
    assert detect_log_shift(x).size == 0


def test_a_task_that_recurs_fires_on_each_arrival_and_not_on_the_returns() -> None:
    """Task A, B, A, B: each switch to the unfamiliar level is a boundary; a fall back to the learnt
    level is none (the separator is one-sided: a new task raises curiosity)."""
    rng = np.random.default_rng(8)
    x = curiosity(rng, [(5_000, 1e-2), (4_000, 1.0), (4_000, 1e-2), (4_000, 1.0)])
    found = detect_log_shift(x)
    assert len(found) == 2
    assert 5_000 <= found[0] <= 5_000 + MAX_DELAY
    assert 13_000 <= found[1] <= 13_000 + MAX_DELAY


def test_decisions_do_not_depend_on_the_curiosity_scale() -> None:
    """Multiplying the stream by a constant moves ln c by a constant: the same boundaries (the SNR rule's
    σ > 1/m is a threshold in curiosity units and does not have this property)."""
    rng = np.random.default_rng(4)
    x = curiosity(rng, [(7_000, 3e-3), (6_000, 0.5), (9_000, 0.02), (5_000, 2.0)])
    base = detect_log_shift(x)
    assert base.size >= 2
    for factor in (2.0**-20, 1e-3, 1e4):
        assert np.array_equal(detect_log_shift(x * factor), base)


def test_zero_values_are_accepted() -> None:
    x = np.zeros(5_000)
    x[2_000:] = 1.0
    assert list(detect_log_shift(x)) == [2_000 + RUN * BLOCK - 1]


@pytest.mark.parametrize("seed", range(3))
def test_agrees_with_an_independent_numpy_version(seed: int) -> None:
    rng = np.random.default_rng(seed)
    x = curiosity(rng, [(3_000, 1.0), (4_000, 1e-2), (2_500, 1.0), (6_000, 3e-3), (3_333, 0.3)])
    for arl in (400.0, 1e4, DEFAULT_ARL):  # 400: many false alarms, so every branch is compared
        assert list(detect_log_shift(x, arl)) == reference(x, arl)
    assert len(reference(x, 400.0)) > 20


# ---------------------------------------------------------------------------------------------------
# the streaming object


def test_bad_values_are_refused_and_leave_the_state_unchanged() -> None:
    det = LogShiftDetector(record_trace=True)
    for v in (0.1, 0.2, 0.3):
        det.update(v)
    before = det.state_dict()
    for bad in (-1e-9, math.nan, math.inf, -math.inf):
        with pytest.raises(ValueError, match="curiosity >= 0"):
            det.update(bad)
    after = det.state_dict()
    assert after["t"] == before["t"] == 3 and np.array_equal(after["block"], before["block"])


@pytest.mark.parametrize("bad", ["0.3", np.str_("0.3"), True, np.bool_(True), np.array(True)])
def test_a_string_or_bool_value_is_refused_and_leaves_the_state_unchanged(bad: Any) -> None:
    det = LogShiftDetector()
    det.update(0.1)
    with pytest.raises(ValueError, match=r"value must be a real number .*; got"):
        det.update(bad)
    assert det.n_seen == 1


def test_trace_columns_and_timing() -> None:
    rng = np.random.default_rng(0)
    x = curiosity(rng, [(2_000, 1e-2), (500, 1.0)])
    det = LogShiftDetector(record_trace=True)
    fired = [det.update(v) for v in x.tolist()]
    tr = det.trace()
    assert set(tr) == set(TRACE_KEYS) and all(col.shape == (x.size,) for col in tr.values())
    assert np.array_equal(tr["index"], np.arange(x.size)) and np.array_equal(tr["value"], x)
    assert np.array_equal(np.flatnonzero(tr["boundary"]), np.flatnonzero(fired))
    assert np.array_equal(np.flatnonzero(fired), det.boundaries)
    ends = (np.arange(x.size) + 1) % BLOCK == 0
    assert np.isnan(tr["block_median"][~ends]).all() and np.isfinite(tr["block_median"][ends]).all()
    assert np.isnan(tr["z"][: WARMUP * BLOCK]).all()  # nothing is tested while the baseline starts
    assert np.isfinite(tr["z"][(WARMUP + 1) * BLOCK - 1])
    with pytest.raises(RuntimeError, match="record_trace=True"):
        LogShiftDetector().trace()


@pytest.mark.parametrize("split", [0, 1, BLOCK - 1, BLOCK, 3 * BLOCK + 7, 2_012, 2_080, 4_999])
@pytest.mark.parametrize("record", [False, True])
def test_state_round_trip_continues_bit_identically(split: int, record: bool) -> None:
    rng = np.random.default_rng(1)
    x = curiosity(rng, [(2_000, 1e-2), (1_500, 1.0), (1_500, 1e-3)])
    whole = LogShiftDetector(1e8, record_trace=record)
    for v in x.tolist():
        whole.update(v)
    first = LogShiftDetector(1e8, record_trace=record)
    for v in x[:split].tolist():
        first.update(v)
    state = copy.deepcopy(first.state_dict())
    second = LogShiftDetector(1e8, record_trace=record)
    second.load_state_dict(state)
    for v in x[split:].tolist():
        second.update(v)
    assert second.boundaries == whole.boundaries and len(whole.boundaries) >= 1
    end_a, end_b = whole.state_dict(), second.state_dict()
    for key in ("t", "warm", "run", "boundaries", "block"):
        assert np.array_equal(end_a[key], end_b[key]), key
    for key in ("mu", "sd", "last_z"):
        assert end_a[key] == end_b[key] or (math.isnan(end_a[key]) and math.isnan(end_b[key])), key
    if record:
        for key in TRACE_KEYS:
            np.testing.assert_array_equal(whole.trace()[key], second.trace()[key])


def test_a_bad_state_is_refused_and_leaves_the_detector_unchanged() -> None:
    rng = np.random.default_rng(0)
    src = LogShiftDetector(record_trace=True)
    for v in curiosity(rng, [(1_010, 0.1)]).tolist():
        src.update(v)
    good = src.state_dict()
    target = LogShiftDetector(record_trace=True)
    target.update(0.5)
    bad_states = {
        "arl": {**good, "arl": 1e9},
        "record_trace": {**good, "record_trace": False},
        "block length": {**good, "block": np.zeros(3)},
        "warm": {**good, "warm": WARMUP + 1},
        "run": {**good, "run": RUN},
        "sd": {**good, "sd": math.nan},
        "boundaries": {**good, "boundaries": np.array([5_000])},
        "trace": {**good, "trace": {k: v[:-1] for k, v in good["trace"].items()}},
        "missing": {k: v for k, v in good.items() if k != "mu"},
    }
    for name, state in bad_states.items():
        with pytest.raises(ValueError):
            target.load_state_dict(state)
        assert target.n_seen == 1, name
    with pytest.raises(ValueError, match="must be a dict"):
        target.load_state_dict([])  # type: ignore[arg-type]
    target.load_state_dict(good)
    assert target.n_seen == 1_010
    assert "LogShiftDetector(arl=1e+10" in repr(target)


def test_a_non_bool_record_trace_is_refused_and_leaves_the_detector_unchanged() -> None:
    # "no" is truthy: a check by bool() alone would take it for record_trace=True.
    rng = np.random.default_rng(0)
    src = LogShiftDetector(record_trace=True)
    for v in curiosity(rng, [(60, 0.1)]).tolist():
        src.update(v)
    target = LogShiftDetector(record_trace=True)
    target.update(0.5)
    before = target.state_dict()
    for flag in ("no", 1, None):
        with pytest.raises(ValueError, match="record_trace"):
            target.load_state_dict({**src.state_dict(), "record_trace": flag})
        after = target.state_dict()
        assert target.n_seen == 1 and after.keys() == before.keys(), flag
        for key, value in before.items():
            if key == "trace":
                for col in TRACE_KEYS:
                    np.testing.assert_array_equal(after[key][col], value[col])
            else:
                np.testing.assert_array_equal(after[key], value, err_msg=key)
    target.load_state_dict({**src.state_dict(), "record_trace": np.bool_(True)})  # a numpy bool is a bool
    assert target.n_seen == 60


# ---------------------------------------------------------------------------------------------------
# the option of HRBTS and of the config


def _push(buf: Any, values: np.ndarray, start: int = 0) -> None:
    push_stream(buf, start, start + values.size, curiosity=lambda idx: values[idx - start])


@pytest.mark.parametrize("name", ["hrbts", "hcb_ts"])
def test_hrbts_with_the_log_shift_separator_opens_a_sub_reservoir_at_a_step(name: str) -> None:
    rng = np.random.default_rng(0)
    x = curiosity(rng, [(3_000, 1e-2), (3_000, 1.0)])
    buf: Any = make_buffer(name, 400, 3, 2, seed=0, detector_kind="logshift", record_trace=True)
    assert isinstance(buf.detector, LogShiftDetector) and buf.detector.arl == DEFAULT_ARL
    assert buf.config()["detector_kind"] == "logshift" and "n" not in buf.config()
    _push(buf, x[:4_000])
    # Offers start when the 20-slot front is full, so the offer index is the transition's step.
    (boundary,) = buf.boundaries
    assert 3_000 <= boundary[1] <= 3_000 + MAX_DELAY and boundary[2] == 2 and len(buf.long.subs) == 2
    trace = buf.detector_trace()
    assert set(TRACE_KEYS) <= set(trace) and np.flatnonzero(trace["boundary"]).tolist() == [boundary[0]]

    # A checkpoint mid-stream continues to the same state as the uninterrupted buffer.
    copy_ = make_buffer(name, 400, 3, 2, seed=0, detector_kind="logshift", record_trace=True)
    copy_.load_state_dict(copy.deepcopy(buf.state_dict()))
    _push(buf, x[4_000:], 4_000)
    _push(copy_, x[4_000:], 4_000)
    assert copy_.boundaries == buf.boundaries
    np.testing.assert_array_equal(copy_.sample(64).obs, buf.sample(64).obs)
    other = make_buffer(name, 400, 3, 2, seed=0, detector_kind="logshift", arl=1e8)
    with pytest.raises(ValueError):
        other.load_state_dict(buf.state_dict())  # another arl: another buffer


def test_the_buffer_option_is_checked() -> None:
    with pytest.raises(ValueError, match="log-shift"):
        make_buffer("hrbts", 400, 3, 2, seed=0, n=20, k=50, m=1.5, arl=1e9)
    with pytest.raises(ValueError, match="detector_kind"):
        make_buffer("hrbts", 400, 3, 2, seed=0, n=20, k=50, m=1.5, detector_kind="cusum")
    with pytest.raises(ValueError, match="needs the detector parameters"):
        make_buffer("hrbts", 400, 3, 2, seed=0)
    snr = make_buffer("hrbts", 400, 3, 2, seed=0, n=20, k=50, m=1.5, arl=DEFAULT_ARL)
    assert set(snr.config()) >= {"n", "k", "m"} and "detector_kind" not in snr.config()


def test_the_config_option_keeps_every_default_run_id() -> None:
    snr = load_config("pendulum", "prolonged", "quick")
    assert snr.detector.kind == "snr" and set(snr.to_dict()["detector"]) == {"n", "k", "m"}
    assert RunConfig.from_dict(snr.to_dict()) == snr
    new = load_config("pendulum", "prolonged", "quick", {"detector.kind": "logshift"})
    assert new.to_dict()["detector"] == {**snr.to_dict()["detector"], "kind": "logshift"}
    assert new.config_hash() != snr.config_hash() and RunConfig.from_dict(new.to_dict()) == new
    tuned = load_config("pendulum", "prolonged", "quick", {"detector": {"kind": "logshift", "arl": 1e9}})
    assert tuned.to_dict()["detector"]["arl"] == 1e9 and RunConfig.from_dict(tuned.to_dict()) == tuned
    assert tuned.detector.arl == 1e9 and load_config("pendulum", "prolonged", "paper").detector.arl == DEFAULT_ARL
    kwargs = new.buffer_kwargs()
    buf: Any = make_buffer("hrbts", kwargs.pop("capacity"), 3, 1, seed=0, **kwargs)
    assert isinstance(buf.detector, LogShiftDetector)
    with pytest.raises(ConfigError, match="detector.kind is 'snr'"):
        load_config("pendulum", "prolonged", "quick", {"detector.arl": 1e9})
    with pytest.raises(ConfigError, match="detector.kind"):
        load_config("pendulum", "prolonged", "quick", {"detector.kind": "cusum"})
    with pytest.raises(ConfigError, match="detector.arl"):
        load_config("pendulum", "prolonged", "quick", {"detector.kind": "logshift", "detector.arl": 100})
