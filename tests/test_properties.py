"""Property-based tests (Hypothesis) of the invariants the paper's algorithms rest on.

For random streams of transitions, task ids, curiosity values and boundaries:

* every buffer stays within its capacity, keeps only transitions it was offered (each once, bit for bit)
  and reports a composition that sums to 1; adding in batches stores exactly what adding one at a time does;
* HRB's reservoir holds each task in proportion to the time it was offered, within a sampling-error bound
  that is distribution-free (Serfling's inequality, below);
* HRBTS's sub-reservoirs never mix transitions from either side of a boundary and hold equal shares;
* the streaming SNR detector agrees with the offline one;
* a ``state_dict`` round trip continues with identical samples and identical state;
* a single ``add`` and a batch ``add`` accept and refuse exactly the same values.

Every test is derandomized (``derandomize=True``: the examples are a fixed function of the test, so a run
cannot flake) and runs the number of examples set by its ``max_examples``, stated beside each test; no
example database is written. The whole file takes well under a minute on one core.
"""

from __future__ import annotations

import copy
import math
import warnings
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

from curiosity_replay.algos.buffers import BUFFER_NAMES, make_buffer
from curiosity_replay.algos.detector import DELTA, SNRDetector, detect, rolling_stats

OBS_DIM, ACT_DIM = 2, 1


def fixed(max_examples: int) -> settings:
    """Derandomized settings with an explicit example count, no deadline (the machine may be loaded) and no
    example database."""
    return settings(max_examples=max_examples, derandomize=True, database=None, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large], print_blob=False)


# ----------------------------------------------------------------------------------------------- streams
@st.composite
def task_streams(draw: Any, min_len: int = 1, max_len: int = 400, max_segments: int = 5) -> dict[str, np.ndarray]:
    """A stream of transitions in segments, each with a task id (ids may repeat) and a curiosity level.

    Transition i has obs = (i, sin i) and step i, so a stored row names the offered transition it must equal.
    Curiosity is a level per segment plus noise of a per-segment spread, so the detector sees both quiet
    stretches and jumps.
    """
    n_seg = draw(st.integers(1, max_segments))
    lengths = draw(st.lists(st.integers(1, max_len), min_size=n_seg, max_size=n_seg))
    total = sum(lengths)
    assume(total >= min_len)
    if total > max_len:  # keep the stream at most max_len long, every segment at least one transition
        lengths = [max(1, length * max_len // total) for length in lengths]
        total = sum(lengths)
    tasks = draw(st.lists(st.integers(0, 4), min_size=n_seg, max_size=n_seg))
    levels = draw(st.lists(st.floats(0.0, 5.0), min_size=n_seg, max_size=n_seg))
    spreads = draw(st.lists(st.sampled_from([0.0, 0.05, 0.5, 3.0]), min_size=n_seg, max_size=n_seg))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    idx = np.arange(total, dtype=np.int64)
    task = np.repeat(np.asarray(tasks, np.int64), lengths)
    noise = np.abs(rng.standard_normal(total))
    curiosity = np.repeat(levels, lengths) + np.repeat(spreads, lengths) * noise
    obs = np.stack([idx.astype(np.float32), np.sin(idx).astype(np.float32)], axis=1)
    return {"obs": obs, "action": np.cos(idx).astype(np.float32)[:, None], "reward": (idx % 11 - 5).astype(np.float32),
            "next_obs": obs + 1, "terminated": idx % 13 == 0, "task": task, "step": idx, "curiosity": curiosity}


def chunks(draw: Any, length: int) -> list[int]:
    """Chunk sizes covering ``length``: 0 means one transition added alone (the hot path), else a batch."""
    out: list[int] = []
    left = length
    while left > 0:
        size = draw(st.sampled_from([0, 0, 1, 2, 7, 40]))
        out.append(size)
        left -= max(size, 1)
    return out


def add_stream(buf: Any, s: dict[str, np.ndarray], start: int, stop: int, sizes: list[int] | None = None) -> None:
    """Offer transitions ``start..stop-1`` of ``s``: one at a time, or in the chunks ``sizes``."""
    i = start
    for size in sizes if sizes is not None else [0] * (stop - start):
        if i >= stop:
            break
        if size == 0:
            buf.add(s["obs"][i], s["action"][i], float(s["reward"][i]), s["next_obs"][i], bool(s["terminated"][i]),
                    task=int(s["task"][i]), step=int(s["step"][i]), curiosity=float(s["curiosity"][i]))
            i += 1
        else:
            j = min(i + size, stop)
            buf.add(s["obs"][i:j], s["action"][i:j], s["reward"][i:j], s["next_obs"][i:j], s["terminated"][i:j],
                    task=s["task"][i:j], step=s["step"][i:j], curiosity=s["curiosity"][i:j])
            i = j
    while i < stop:  # sizes ran out: the rest one at a time
        add_stream(buf, s, i, i + 1)
        i += 1


BUFFER_PARAMS = st.fixed_dictionaries({
    "capacity": st.integers(20, 120),
    "seed": st.integers(0, 2**31 - 1),
    "n": st.integers(2, 20),
    "k": st.integers(0, 40),
    "m": st.sampled_from([0.5, 1.5, 2.5]),
})


def build(name: str, params: dict[str, Any], **extra: Any) -> Any:
    kw = {"n": params["n"], "k": params["k"], "m": params["m"]} if name in ("hrbts", "hcb_ts") else {}
    return make_buffer(name, params["capacity"], OBS_DIM, ACT_DIM, seed=params["seed"], **kw, **extra)


def assert_same(a: Any, b: Any, where: str = "state") -> None:
    """Equal nested state: dicts, lists and tuples entry by entry, arrays bit for bit (NaN equal to NaN)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for key in a:
            assert_same(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, (list, tuple)):
        assert isinstance(b, (list, tuple)) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape, where
        assert np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"), where
    elif isinstance(a, float) and math.isnan(a):
        assert isinstance(b, float) and math.isnan(b), where
    else:
        assert a == b, where


def stored_slots(buf: Any) -> np.ndarray:
    parts = buf.part_slots()
    return np.concatenate(list(parts.values())) if parts else np.zeros(0, np.int64)


# ------------------------------------------------------------------------------------ every buffer
@pytest.mark.parametrize("name", BUFFER_NAMES)
@fixed(max_examples=20)  # x 7 buffers = 140 streams of up to 400 transitions, each added twice
@given(params=BUFFER_PARAMS, s=task_streams(), data=st.data())
def test_every_buffer_keeps_capacity_provenance_and_composition(name, params, s, data):
    buf = build(name, params)
    sizes = chunks(data.draw, len(s["step"]))
    length, i = len(s["step"]), 0
    fills = name in ("fifo", "hrb", "hcb")  # these fill every slot of the budget and then stay full
    for size in sizes:  # within capacity after every add (a task-separated part may shrink: SPEC §3.8)
        j = min(i + max(size, 1), length)
        add_stream(buf, s, i, j, [size])
        assert len(buf) <= buf.capacity
        assert not fills or len(buf) == min(j, buf.capacity)
        i = j
    event("evicted" if length > buf.capacity else "never full")
    slots = stored_slots(buf)
    assert len(slots) == len(np.unique(slots)) == len(buf), "a slot in two parts, or parts that miss some"
    # Only offered transitions, each at most once, stored bit for bit.
    index = buf.storage.obs[slots, 0].astype(np.int64)
    assert len(np.unique(index)) == len(index) and ((index >= 0) & (index < length)).all()
    st_ = buf.storage
    for field in ("obs", "action", "reward", "next_obs"):
        assert np.array_equal(getattr(st_, field)[slots], s[field][index]), field
    assert np.array_equal(st_.terminated[slots] != 0, s["terminated"][index])
    assert np.array_equal(st_.task[slots], s["task"][index]) and np.array_equal(st_.step[slots], s["step"][index])
    assert np.array_equal(st_.curiosity[slots], s["curiosity"][index])
    if name == "fifo":
        assert sorted(index.tolist()) == list(range(max(0, length - buf.capacity), length))
    offered_tasks = set(s["task"].tolist())
    for exclude in (False, True):
        comp = buf.composition(exclude_fifo=exclude)
        assert set(comp) <= offered_tasks
        assert not comp or abs(sum(comp.values()) - 1.0) < 1e-12
        assert all(0.0 < share <= 1.0 for share in comp.values())
    assert sum(buf.composition_counts().values()) == len(buf)
    # Batches store exactly what single adds store: the same state, bit for bit.
    alone = build(name, params)
    add_stream(alone, s, 0, length)
    assert_same(alone.state_dict(), buf.state_dict())


# ------------------------------------------------------------------------------------------- HRB
#: ln(2 / 1e-9): Serfling's bound below gives a failure probability of at most 1e-9 per task and example.
LOG_2_OVER_P = math.log(2 / 1e-9)


@fixed(max_examples=12)  # streams of 1-3 N transitions, N up to 3 000
@given(capacity=st.integers(400, 3000), seed=st.integers(0, 2**31 - 1),
       shares=st.lists(st.integers(1, 20), min_size=2, max_size=4), tasks=st.permutations([0, 1, 2, 3]),
       factor=st.floats(1.05, 3.0))
def test_hrb_keeps_each_task_in_proportion_to_the_time_it_was_offered(capacity, seed, shares, tasks, factor):
    """The reservoir keeps the C_r largest of i.i.d. U(0, 1) keys, i.e. a uniform C_r-subset of the M
    transitions the front passed on, so a task's count is hypergeometric. Serfling's inequality for
    sampling without replacement bounds its share p̂ around the offered share p by
    P(|p̂ − p| ≥ ε) ≤ 2 exp(−2 C_r ε² / (1 − (C_r − 1)/M)); ε is chosen for 1e-9. A correct reservoir
    fails one comparison with probability below 1e-9, and the examples are fixed (derandomized), so the
    test cannot flake; a reservoir biased towards new or old data by more than ε fails it."""
    buf = make_buffer("hrb", capacity, OBS_DIM, ACT_DIM, seed=seed)
    length = int(capacity * factor)
    weights = np.asarray(shares, float) / sum(shares)
    bounds = np.round(np.cumsum(weights) * length).astype(np.int64)
    task = np.searchsorted(bounds, np.arange(length), side="right").clip(max=len(shares) - 1)
    task = np.asarray(tasks)[task]
    obs = np.zeros((length, OBS_DIM), np.float32)
    buf.add(obs, np.zeros((length, ACT_DIM), np.float32), np.zeros(length, np.float32), obs, np.zeros(length, bool),
            task=task, step=np.arange(length))
    offered = task[: length - buf.front_capacity]  # the front holds the last C_f; the rest was offered
    m, c_r = len(offered), buf.long_capacity
    assert m >= c_r and buf.long.size == c_r
    eps = math.sqrt(LOG_2_OVER_P * (1 - (c_r - 1) / m) / (2 * c_r))
    kept = buf.composition(exclude_fifo=True)
    for t in set(offered.tolist()):
        p = float(np.mean(offered == t))
        assert abs(kept.get(t, 0.0) - p) < eps + 1e-12, (t, kept.get(t, 0.0), p, eps)


# ----------------------------------------------------------------------------------------- HRBTS
@pytest.mark.parametrize("name", ["hrbts", "hcb_ts", "oracle", "oracle_steps"])
@fixed(max_examples=20)  # x 4 = 80 streams of up to 600 transitions
@given(params=BUFFER_PARAMS, s=task_streams(max_len=600), cuts=st.lists(st.integers(0, 600), max_size=6))
def test_task_separated_sub_reservoirs_never_mix_and_hold_equal_shares(name, params, s, cuts):
    """Sub-reservoir j holds only transitions offered from boundary j on and before boundary j + 1, and
    every sub-reservoir holds min(offered to it, ⌊C_r / T⌋) of them (T sub-reservoirs): the equal split.
    The boundaries are the detector's (hrbts, hcb_ts), the true task changes (oracle) or random steps
    (``oracle_boundaries``)."""
    extra = {"oracle_boundaries": sorted(set(cuts))} if name == "oracle_steps" else {}
    buf = build("oracle" if name == "oracle_steps" else name, params, **extra)
    add_stream(buf, s, 0, len(s["step"]))
    long, bounds = buf.long, buf.boundaries
    assert len(long.subs) == len(bounds) + 1
    starts = [0] + [step for _, step, _ in bounds]
    offers = [0] + [offer for offer, _, _ in bounds] + [long.n_offered]
    assert starts == sorted(starts) and [n for _, _, n in bounds] == list(range(2, len(bounds) + 2))
    n_subs, c_r = len(long.subs), buf.long_capacity
    event("one sub-reservoir" if n_subs == 1 else "several sub-reservoirs")
    steps = buf.storage.step
    for j, heap in enumerate(long.subs):
        held = steps[heap.occupied()]
        end = starts[j + 1] if j + 1 < len(starts) else np.iinfo(np.int64).max
        assert ((held >= starts[j]) & (held < end)).all(), f"sub-reservoir {j} mixes across a boundary"
        assert heap.size == min(offers[j + 1] - offers[j], c_r // n_subs), f"sub-reservoir {j}: unequal share"
    residual = long.residual[long.residual_head:]
    assert (steps[residual] < starts[-1]).all() or not len(residual), "the residual holds only older data"
    assert long.size <= c_r
    if name == "oracle":  # told the true changes: one task per sub-reservoir
        for heap in long.subs:
            assert len(set(buf.storage.task[heap.occupied()].tolist())) <= 1
    if name == "oracle_steps":  # every forced step offered to the long-term part after its first row opens one
        assert [b[1] for b in bounds] == [c for c in sorted(set(cuts)) if 0 < c < long.n_offered]


# -------------------------------------------------------------------------------------- detector
@st.composite
def detector_signals(draw: Any) -> np.ndarray:
    """Curiosity-like signals: non-negative segments of a level plus noise, with exact-zero stretches; values
    below 1e-3 are zero, so no window has a mean so small that the two implementations' rounding differ."""
    n_seg = draw(st.integers(1, 6))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    parts = []
    for _ in range(n_seg):
        length = draw(st.integers(1, 300))
        level = draw(st.sampled_from([0.0, 0.2, 1.0, 4.0]))
        spread = draw(st.sampled_from([0.0, 0.1, 0.8, 2.5]))
        parts.append(np.abs(level + spread * rng.standard_normal(length)))
    x = np.concatenate(parts)
    return np.where(x < 1e-3, 0.0, x)


@fixed(max_examples=150)  # signals of up to 1 800 values
@given(x=detector_signals(), n=st.integers(1, 40), k=st.integers(0, 60), m=st.sampled_from([0.4, 1.5, 2.5, 5.0]))
def test_streaming_detector_agrees_with_the_offline_one(x, n, k, m):
    """Both run the same rule (SPEC §3.7), independently implemented. Windows whose σ + δ lies within 1e-9
    of the threshold 1/m are left out (assume): there the sliding and the exact statistics may round to
    different sides, which the detector's docstring allows."""
    mean, std = rolling_stats(x, n)
    tested = np.arange(len(x)) >= n
    live = tested & (mean > 0)
    assume(not np.any(np.abs(std[live] + DELTA - 1 / m) < 1e-9))
    det = SNRDetector(n, k, m)
    fired = [i for i, v in enumerate(x) if det.update(v)]
    assert fired == det.boundaries == detect(x, n, k, m).tolist()
    event("fires" if fired else "no boundary")


# ------------------------------------------------------------------------------------- state_dict
@pytest.mark.parametrize("name", BUFFER_NAMES)
@fixed(max_examples=12)  # x 7 = 84 round trips
@given(params=BUFFER_PARAMS, s=task_streams(min_len=40), cut=st.floats(0.3, 0.9), batch=st.integers(1, 32))
def test_state_dict_round_trip_continues_with_identical_samples(name, params, s, cut, batch):
    length = len(s["step"])
    first = max(int(length * cut), batch)
    assume(first < length)
    buf = build(name, params)
    add_stream(buf, s, 0, first)
    twin = build(name, params)
    twin.load_state_dict(copy.deepcopy(buf.state_dict()))
    assert_same(buf.state_dict(), twin.state_dict())
    for start in range(first, length, 10):  # alternate samples and further adds on both
        k = min(batch, len(buf))  # MTR's rounding, or HRBTS with more sub-reservoirs than slots, may hold fewer
        a, b = buf.sample(k, with_info=True), twin.sample(k, with_info=True)
        assert_same(a[0].__dict__, b[0].__dict__, "batch")
        assert np.array_equal(a[1].slot, b[1].slot)
        add_stream(buf, s, start, min(start + 10, length))
        add_stream(twin, s, start, min(start + 10, length))
    assert_same(buf.state_dict(), twin.state_dict())


# ------------------------------------------------------------------------------ single vs batch add
FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1.0, 0.5, 3.0, 1e39, -1e39, 3.4028235e38, float(2**128 - 2**103),
                     math.nextafter(float(2**128 - 2**103), 0), 2.0**63, 2.0**63 - 1024, 1e300]),
)
INTS = st.one_of(st.integers(-(2**70), 2**70), st.sampled_from([0, 1, 2, -1, 32767, 32768, 2**63 - 1, 2**63,
                                                                 2**64 - 1, 2**64, -(2**63), -(2**63) - 1]))


def _quiet(cast: Any) -> Any:
    """``cast`` without numpy's overflow warning (a float64 beyond float32 or float16 becomes inf on purpose)."""
    def run(x: Any) -> Any:
        with np.errstate(over="ignore"):
            return cast(x)
    return run


#: Scalars of the kinds a caller passes: Python floats, ints and bools, numpy floats, ints and bools.
SCALARS = st.one_of(
    FLOATS, INTS, st.booleans(),
    FLOATS.map(np.float64), FLOATS.map(_quiet(np.float32)), st.booleans().map(np.bool_),
    st.integers(-(2**63), 2**63 - 1).map(np.int64), st.integers(0, 2**64 - 1).map(np.uint64),
)
VECTORS = st.one_of(
    st.lists(FLOATS, min_size=OBS_DIM, max_size=OBS_DIM).map(np.asarray),
    st.lists(FLOATS, min_size=OBS_DIM, max_size=OBS_DIM).map(_quiet(lambda v: np.asarray(v, np.float16))),
    st.lists(st.integers(-(2**63), 2**63 - 1), min_size=OBS_DIM, max_size=OBS_DIM).map(
        lambda v: np.asarray(v, np.int64)),
    st.lists(st.booleans(), min_size=OBS_DIM, max_size=OBS_DIM).map(np.asarray),
)


#: Per field of ``add``: a valid value, and the strategy of anything a caller might pass instead.
FIELDS: dict[str, tuple[Any, st.SearchStrategy]] = {
    "obs": (np.zeros(OBS_DIM), VECTORS),
    "action": (np.zeros(ACT_DIM), VECTORS.map(lambda v: v[:ACT_DIM])),
    "reward": (0.5, SCALARS),
    "next_obs": (np.ones(OBS_DIM), VECTORS),
    "terminated": (False, SCALARS),
    "task": (1, SCALARS),
    "step": (7, SCALARS),
    "curiosity": (None, st.one_of(st.none(), SCALARS)),
    "param": (None, st.one_of(st.none(), SCALARS)),
}


@st.composite
def transitions(draw: Any) -> dict[str, Any]:
    """One transition with up to three fields drawn from anything, the others valid: an example with no
    wild field is stored, one with a single wild field tests that field's rule alone."""
    wild = draw(st.sets(st.sampled_from(sorted(FIELDS)), max_size=3))
    return {name: draw(strategy) if name in wild else good for name, (good, strategy) in FIELDS.items()}


def _outcome(add: Any) -> str | None:
    """None when ``add()`` stored, else the error type; anything but a ValueError is a bug of its own."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # the hot path's float32 overflow, then refused
            add()
    except ValueError:
        return "ValueError"
    return None


@fixed(max_examples=400)  # one-transition adds, about a third of them stored
@given(tr=transitions())
def test_single_and_batch_add_accept_and_refuse_the_same_values(tr):
    """One transition added alone (``make_row``, the hot path) and as a batch of one (``make_transitions``,
    each field as a length-1 array) must both store it, bit for bit the same, or both refuse it with a
    ValueError and store nothing."""
    single, batch = make_buffer("fifo", 4, OBS_DIM, ACT_DIM, seed=0), make_buffer("fifo", 4, OBS_DIM, ACT_DIM, seed=0)

    def row(x: Any) -> Any:
        return None if x is None else np.asarray([x])

    a = _outcome(lambda: single.add(tr["obs"], tr["action"], tr["reward"], tr["next_obs"], tr["terminated"],
                                    task=tr["task"], step=tr["step"], curiosity=tr["curiosity"], param=tr["param"]))
    b = _outcome(lambda: batch.add(tr["obs"][None], tr["action"][None], row(tr["reward"]), tr["next_obs"][None],
                                   row(tr["terminated"]), task=row(tr["task"]), step=row(tr["step"]),
                                   curiosity=row(tr["curiosity"]), param=row(tr["param"])))
    assert a == b, f"single add: {a or 'stored'}; batch add: {b or 'stored'}"
    event("refused" if a else "stored")  # --hypothesis-show-statistics: both outcomes are exercised
    assert len(single) == len(batch) == (0 if a else 1)
    assert_same(single.state_dict(), batch.state_dict())


def test_a_float64_beyond_float32_is_refused_alone_and_in_a_batch():
    """The example that split the two validators: 1e39 is finite in float64 and inf in float32."""
    for name in ("obs", "reward", "param"):
        buf = make_buffer("fifo", 4, OBS_DIM, ACT_DIM, seed=0)
        fields: dict[str, Any] = {"obs": np.zeros(OBS_DIM), "reward": 0.0, "param": None}
        fields[name] = np.array([1e39, 0.0]) if name == "obs" else 1e39
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            with pytest.raises(ValueError, match=name):
                buf.add(fields["obs"], np.zeros(ACT_DIM), fields["reward"], np.zeros(OBS_DIM), False, task=0, step=0,
                        param=fields["param"])
        with pytest.raises(ValueError, match=name):
            buf.add(fields["obs"][None], np.zeros((1, ACT_DIM)), np.asarray([fields["reward"]]), np.zeros((1, OBS_DIM)),
                    [False], task=[0], step=[0], param=None if fields["param"] is None else [fields["param"]])
        assert len(buf) == 0
