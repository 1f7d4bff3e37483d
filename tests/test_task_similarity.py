"""HRBTS's ``task_similarity`` option: a task that comes back returns to its old sub-reservoir (paper §5.1).

Synthetic streams whose answer is known: every task is a linear system Δs = W_task·(s, a) with a little
noise, the curiosity rises at each task change (so that both detectors fire there), and the probe's
decision is checked against the true tasks.
"""

from __future__ import annotations

import copy
import hashlib
import math
import re

import numpy as np
import pytest
from scipy import stats

from curiosity_replay.algos.buffers import make_buffer
from curiosity_replay.algos.buffers.task_separated import StepBoundaries
from curiosity_replay.algos.task_similarity import (
    ALPHA,
    choose_match,
    design_matrix,
    fit_dynamics,
    matched_reference,
    rank_sum_test,
    surprise,
)

SNR = dict(n=50, k=200, m=1.5)
LOGSHIFT = dict(detector_kind="logshift")
SEG = 3000  # steps per segment

# Δs = 0.1·(M s + b a): a damped rotation whose rate and input gain make the task.
TASKS = {
    0: (np.array([[-0.5, 1.0], [-1.0, -0.5]]), np.array([0.0, 1.0])),
    1: (np.array([[-0.5, -2.0], [2.0, -0.5]]), np.array([1.0, 0.0])),
    2: (np.array([[-1.5, 0.5], [-0.5, -1.5]]), np.array([0.7, -0.7])),
}


# --- golden begin
def golden_stream(buf, n_steps=6000, seed=3):
    """A stream on which the detectors fire: curiosity with a burst of spread at every 1 500th step."""
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(n_steps, buf.obs_dim)).astype(np.float32)
    act = rng.uniform(-1, 1, size=(n_steps, buf.act_dim)).astype(np.float32)
    nxt = (obs + 0.1 * rng.normal(size=obs.shape)).astype(np.float32)
    t = np.arange(n_steps)
    since = t % 1500
    # libm's exp, not np.exp: numpy's AVX-512 exp rounds some values otherwise, so the digests would depend on the CPU
    exp = np.vectorize(math.exp, otypes=[np.float64])
    cur = exp(0.2 * rng.normal(size=n_steps) + 3.0 * exp(-since / 100.0)) * 0.05
    cur[since < 30] += 2.0 * np.abs(rng.normal(size=int((since < 30).sum())))
    for i in range(n_steps):
        buf.add(obs[i], act[i], float(i % 5), nxt[i], False, task=int(t[i] // 1500) % 3, step=int(t[i]),
                curiosity=float(cur[i]))


def state_digest(obj, h=None):
    """sha256 over a nested state (dict keys sorted; arrays by dtype, shape and bytes)."""
    top = h is None
    h = hashlib.sha256() if top else h
    if isinstance(obj, dict):
        for key in sorted(obj, key=str):
            h.update(repr(key).encode())
            state_digest(obj[key], h)
    elif isinstance(obj, (list, tuple)):
        h.update(f"seq{len(obj)}".encode())
        for item in obj:
            state_digest(item, h)
    elif isinstance(obj, np.ndarray):
        h.update(f"{obj.dtype}{obj.shape}".encode())
        h.update(np.ascontiguousarray(obj).tobytes())
    else:
        h.update(repr(obj).encode())
    return h.hexdigest() if top else None


def golden_digest(name, **kw):
    """Digest of a buffer's state and of three batches after :func:`golden_stream`."""
    buf = make_buffer(name, 1000, obs_dim=3, act_dim=1, seed=5, record_trace=True, **kw)
    golden_stream(buf)
    batches = [buf.sample(64) for _ in range(3)]
    rows = [np.concatenate([b.obs, b.action, b.next_obs], axis=1) for b in batches]
    return state_digest({"state": buf.state_dict(), "rows": rows, "boundaries": buf.boundaries})
# --- golden end


#: The buffers' settings of :data:`GOLDEN`.
GOLDEN_KW = {
    "snr": SNR,
    "logshift": LOGSHIFT,
    "default": {},
    "snr_max2": {**SNR, "max_subreservoirs": 2},
}
#: :func:`golden_digest` computed by the code before the option existed (its parent commit).
GOLDEN = {
    ("hrbts", "snr"): "64a888dbadbda774d65d510701bb59baa407ec73c6c658a3a00fd9b88bbecae9",
    ("hrbts", "logshift"): "a18c6f9424e087d46158b1243850392eeab60e9d3d43c77b3f44a015e9d4c881",
    ("hcb_ts", "snr"): "150fba71797ce883bbb219bd196e13ff79d4e405ea57f72c21dba9bcaceff9bc",
    ("oracle", "default"): "3902c895ba6ba9ee90b3c5f945666aa70a6ea07635395b92f11215524b6fc90a",
    ("hrbts", "snr_max2"): "3a487745e362c1266135af833f1a584529b09181fdcf6070552d66d504c489cf",
    ("hcb_ts", "logshift"): "a946281a59a78ac6e451bd3cc5ae2e4620f56a9137e0ab3212eab90cbaff4910",
}


@pytest.mark.parametrize("name,kind", list(GOLDEN))
def test_option_off_is_bit_identical_to_the_paper_rule(name, kind):
    kw = dict(GOLDEN_KW[kind])
    assert golden_digest(name, **kw) == GOLDEN[(name, kind)]
    if name == "oracle":  # no such option
        return
    assert golden_digest(name, task_similarity=False, **kw) == GOLDEN[(name, kind)]
    buf = make_buffer(name, 1000, obs_dim=3, act_dim=1, seed=5, task_similarity=False, **kw)
    assert "task_similarity" not in buf.config()
    assert buf.boundary_targets is None


# ------------------------------------------------------------------------------------- synthetic tasks
def task_stream(buf, tasks, *, seed=0, drift=0.0, spikes=True, seg=SEG, start=0, stop=None):
    """Push one segment of ``seg`` steps per entry of ``tasks`` (task ids of :data:`TASKS`); only the steps
    in [start, stop) are added, so that a stream can be cut and continued.

    Episodes of 100 steps start from s ~ N(c, 0.5²), c drifting by ``drift`` per step; actions ~ U(−1, 1);
    curiosity has a level and spread jump at every change of task (``spikes``) and is quiet otherwise.
    """
    rng = np.random.default_rng(seed)
    step, s = 0, np.zeros(2)
    for seg_i, task in enumerate(tasks):
        m, b = TASKS[task]
        for i in range(seg):
            if step % 100 == 0:
                s = drift * step + 0.5 * rng.normal(size=2)
            a = rng.uniform(-1, 1, size=1)
            s2 = s + 0.1 * (m @ s + b * a[0]) + 1e-3 * rng.normal(size=2)
            jump = spikes and seg_i > 0 and tasks[seg_i - 1] != task
            level = 3.0 * np.exp(-i / 100.0) if jump else 0.0
            cur = 0.05 * np.exp(0.2 * rng.normal() + level)
            if jump and i < 30:
                cur += 2.0 * abs(rng.normal())
            if start <= step and (stop is None or step < stop):
                buf.add(s.astype(np.float32), a.astype(np.float32), 0.0, s2.astype(np.float32), False,
                        task=int(task), step=step, curiosity=float(cur))
            s = s2 if step % 100 != 99 else s
            step += 1


def build(kind="snr", name="hrbts", capacity=2000, seed=0, steps=None, **kw):
    """An HRBTS with the option on; ``steps`` replaces the detector by forced boundaries at those steps."""
    params = {**(SNR if kind == "snr" else LOGSHIFT), **kw}
    buf = make_buffer(name, capacity, obs_dim=2, act_dim=1, seed=seed, task_similarity=True, **params)
    if steps is not None:
        buf.long.boundaries = StepBoundaries(buf.storage, steps)
    return buf


def main_task(buf):
    """Per sub-reservoir, its most common true task."""
    parts = buf.composition_by_part()
    return [max(parts[f"sub{j}"].items(), key=lambda kv: kv[1])[0] for j in range(len(buf.long.subs))]


@pytest.mark.parametrize("kind", ["snr", "logshift"])
def test_a_recurring_task_returns_to_its_sub_reservoir(kind):
    tasks = [0, 1, 0, 2, 1]
    buf = build(kind)
    task_stream(buf, tasks)
    assert len(buf.long.subs) == 3
    assert main_task(buf) == [0, 1, 2]
    assert buf.boundary_targets == [1, 0, 2, 1]
    assert [b[2] for b in buf.boundaries] == [2, 2, 3, 3]
    # Every boundary is the first detection after a true change (the front delays it by C_f offers).
    changes = np.array([SEG * i for i in range(1, 5)])
    found = np.array([b[1] for b in buf.boundaries])
    assert np.all((found >= changes) & (found < changes + 400))
    # Each sub-reservoir holds its task almost alone: only the offers before a detection leak.
    for j, part in enumerate(buf.composition_by_part()[f"sub{j}"] for j in range(3)):
        assert part[main_task(buf)[j]] / sum(part.values()) > 0.85


def test_without_the_option_each_recurrence_opens_a_sub_reservoir():
    tasks = [0, 1, 0, 2, 1]
    buf = make_buffer("hrbts", 2000, obs_dim=2, act_dim=1, seed=0, **SNR)
    task_stream(buf, tasks)
    assert len(buf.long.subs) == 5
    assert buf.boundary_targets is None


@pytest.mark.parametrize("kind", ["snr", "logshift"])
def test_a_step_change_to_a_new_task_opens_a_new_sub_reservoir(kind):
    buf = build(kind)
    task_stream(buf, [0, 2])
    assert len(buf.long.subs) == 2 and buf.boundary_targets == [1]
    assert main_task(buf) == [0, 2]
    assert buf.long.active == 1


@pytest.mark.parametrize("kind", ["snr", "logshift"])
def test_a_stationary_stream_opens_nothing(kind):
    # Quiet curiosity: the detector stays silent; forced false alarms return to the one sub-reservoir.
    buf = build(kind)
    task_stream(buf, [0, 0, 0], spikes=False)
    assert len(buf.long.subs) == 1 and buf.boundaries == []
    forced = build(kind, steps=[2500, 5200, 7700])
    task_stream(forced, [0, 0, 0], spikes=False)
    assert len(forced.long.subs) == 1
    assert forced.boundary_targets == [0, 0, 0]
    assert [b[2] for b in forced.boundaries] == [1, 1, 1]
    assert len(forced.long.subs[0].heap) + forced.long.residual_size == forced.long_capacity


def test_a_slow_drift_of_the_states_opens_nothing():
    # The visited states move far over the run (the policy drifts), the dynamics stay: boundaries forced
    # every 1 500 steps all return to the one sub-reservoir.
    buf = build(steps=list(range(1500, 9000, 1500)))
    task_stream(buf, [0, 0, 0], spikes=False, drift=2e-4)
    assert buf.boundary_targets == [0] * 5
    assert len(buf.long.subs) == 1


def test_returning_restores_the_split_and_keeps_the_budget():
    buf = build(steps=[SEG, 2 * SEG])
    task_stream(buf, [0, 1, 0], spikes=False)
    long = buf.long
    assert buf.boundary_targets == [1, 0]
    assert long.cap == long.capacity // 2 and len(long.subs) == 2
    assert long.size <= long.capacity
    assert all(h.size <= long.cap for h in long.subs)
    parts = buf.part_slots()
    every = np.sort(np.concatenate([*parts.values(), np.asarray(buf.storage._free)]))
    np.testing.assert_array_equal(every, np.arange(buf.storage.capacity))
    # Task 0's sub-reservoir holds data of both its visits.
    steps = buf.storage.step[parts["sub0"]]
    assert steps.min() < SEG and steps.max() >= 2 * SEG


def test_hcb_ts_with_the_option_returns_too():
    buf = build(name="hcb_ts")
    task_stream(buf, [0, 1, 0])
    assert buf.boundary_targets == [1, 0] and main_task(buf) == [0, 1]


# ---------------------------------------------------------------------------------------- state
@pytest.mark.parametrize("kind", ["snr", "logshift"])
@pytest.mark.parametrize("cut", [SEG + 150, SEG + 180, 2 * SEG])  # inside the probe (both kinds), after it
def test_state_dict_round_trip_continues_bit_identically(kind, cut):
    whole = build(kind, seed=4)
    task_stream(whole, [0, 1, 0], seed=1)
    first = build(kind, seed=4)
    task_stream(first, [0, 1, 0], seed=1, stop=cut)
    assert first.boundaries, "the cut falls after the first boundary"
    second = build(kind, seed=4)
    second.load_state_dict(copy.deepcopy(first.state_dict()))
    assert state_digest(second.state_dict()) == state_digest(first.state_dict())
    task_stream(second, [0, 1, 0], seed=1, start=cut)
    assert state_digest(second.state_dict()) == state_digest(whole.state_dict())
    np.testing.assert_array_equal(second.sample(128).obs, whole.sample(128).obs)
    assert second.boundary_targets == whole.boundary_targets == [1, 0]


def test_a_probe_is_running_at_the_round_trip_cut():
    buf = build("logshift", seed=4)
    task_stream(buf, [0, 1, 0], seed=1, stop=SEG + 180)
    assert buf.long.similarity.active and 0 < buf.long.similarity.n < buf.probe_length()


def test_a_damaged_similarity_state_is_refused_and_changes_nothing():
    buf = build(steps=[SEG, 2 * SEG])
    task_stream(buf, [0, 1, 0], spikes=False)
    state = buf.state_dict()
    before = state_digest(buf.state_dict())
    for path, value in ((("similarity", "targets"), np.array([0, 7])), (("active",), 5), (("active",), 1),
                        (("similarity", "n"), 10_000)):
        bad = copy.deepcopy(state)
        where = bad["policy"]["long"]
        for key in path[:-1]:
            where = where[key]
        where[path[-1]] = value
        with pytest.raises(ValueError, match="long"):
            buf.load_state_dict(bad)
        assert state_digest(buf.state_dict()) == before
    off = make_buffer("hrbts", 2000, obs_dim=2, act_dim=1, seed=0, **SNR)
    with pytest.raises(ValueError, match="task_similarity"):
        off.load_state_dict(state)


def test_config_records_the_option_only_when_on():
    assert build().config()["task_similarity"] is True
    with pytest.raises(ValueError, match="task_similarity"):
        make_buffer("hrbts", 2000, obs_dim=2, act_dim=1, seed=0, task_similarity=1, **SNR)


def test_probe_length_comes_from_the_detector():
    assert build("snr").probe_length() == 50  # n = 50 < k + 1
    assert build("snr", n=300, k=99).probe_length() == 100  # capped at k + 1
    assert build("logshift").probe_length() == 100  # (WARMUP + RUN)·BLOCK


# ----------------------------------------------------------------------------------------- the test
def test_rank_sum_test_agrees_with_scipy():
    rng = np.random.default_rng(0)
    for n1, n2, shift in ((30, 200, 0.0), (50, 50, 0.5), (10, 400, -0.3)):
        new = rng.normal(shift, 1.0, n1).round(1)  # rounded: ties
        ref = rng.normal(0.0, 1.0, n2).round(1)
        z, p = rank_sum_test(new, ref)
        want = stats.mannwhitneyu(new, ref, alternative="greater", method="asymptotic", use_continuity=False)
        assert p == pytest.approx(want.pvalue, rel=1e-9, abs=1e-12)
    assert rank_sum_test(np.ones(3), np.ones(5)) == (0.0, 1.0)


def test_the_level_holds_for_a_probe_of_the_same_task():
    # Exchangeable rows of one task: a probe is called new in about ALPHA of the cases.
    rng = np.random.default_rng(1)
    w = rng.normal(size=(4, 3))
    new = 0
    trials = 400
    for _ in range(trials):
        x = rng.normal(size=(1200, 3))
        y = np.c_[np.ones(1200), x] @ w + 0.1 * rng.standard_t(5, size=(1200, 3))
        match = choose_match([(x[:1000], y[:1000])], x[1000:1100], y[1000:1100])
        new += match.target is None
    assert new / trials < 3 * ALPHA + 0.01


def test_decisions_do_not_depend_on_the_units():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(1000, 3))
    y0 = x @ rng.normal(size=(3, 2)) + 0.01 * rng.normal(size=(1000, 2))
    y1 = x @ rng.normal(size=(3, 2)) + 0.01 * rng.normal(size=(1000, 2))
    probe_x = rng.normal(size=(100, 3))
    probe_y = probe_x @ np.linalg.lstsq(x, y1, rcond=None)[0]
    held = [(x, y0), (x, y1)]
    base = choose_match(held, probe_x, probe_y)
    assert base.target == 1
    scaled = choose_match([(1e3 * a, 1e-4 * b) for a, b in held], 1e3 * probe_x, 1e-4 * probe_y)
    assert scaled.target == base.target
    np.testing.assert_allclose(scaled.z, base.z, rtol=1e-6)


def test_a_sub_reservoir_too_small_to_fit_is_no_candidate():
    rng = np.random.default_rng(3)
    x, y = rng.normal(size=(4, 3)), rng.normal(size=(4, 2))
    assert fit_dynamics(x[:2], y[:2]) is None
    match = choose_match([(x, y)], x, y)
    assert match.target is None and match.closest is None and np.isnan(match.z).all()


def test_surprise_weighs_each_dimension_by_its_own_residual_variance():
    rng = np.random.default_rng(4)
    x = rng.normal(size=(2000, 2))
    # Two noise dimensions six orders of magnitude apart weigh alike (each adds about 1), and an exactly
    # predicted one adds nothing.
    y = np.c_[x[:, 0], 1e3 * rng.normal(size=2000), 1e-3 * rng.normal(size=2000)]
    model = fit_dynamics(x, y)
    assert model is not None
    assert surprise(model, x, y).mean() == pytest.approx(2.0, rel=0.05)


# ------------------------------------------------------------------------------------ capacity and shares
def watch_capacity(buf, every=25):
    """Check after every ``every``-th offer to the long-term part that it holds min(placed offers, C_r) rows
    outside the running probe, and never more than cap per sub-reservoir; return the log of checks."""
    long, checks = buf.long, []
    offer = long.offer

    def checked(slot):
        kept = offer(slot)
        if long.n_offered % every == 0:
            probe = long.similarity.n
            held = long.size - probe
            assert held == min(long.n_offered - probe, long.capacity), (long.n_offered, held)
            assert all(h.size <= long.cap for h in long.subs)
            assert len(buf) <= buf.capacity + buf.probe_length()
            checks.append(held)
        return kept

    long.offer = checked
    return checks


@pytest.mark.parametrize("tasks,steps,targets", [
    # true boundaries, then a false alarm every 300 steps in the last three segments: all 29 return to sub 2
    ([0, 1, 2, 2, 2], [SEG, 2 * SEG, *range(2 * SEG + 300, 5 * SEG, 300)], [1, 2] + [2] * 29),
    ([0, 1, 0, 1], [SEG, 2 * SEG, 3 * SEG], [1, 0, 1]),
])
def test_returns_keep_the_full_capacity_and_equal_shares(tasks, steps, targets):
    buf = build(steps=steps)
    checks = watch_capacity(buf)
    task_stream(buf, tasks, spikes=False)
    long = buf.long
    assert buf.boundary_targets == targets
    t = len(set(tasks))
    assert len(long.subs) == t and long.cap == long.capacity // t
    # Every sub-reservoir holds its share C_r // T, the rounding remainder stays in the residual: C_r kept.
    assert [h.size for h in long.subs] == [long.capacity // t] * t
    assert long.size == long.capacity == 1900
    assert long.residual_size == long.capacity % t
    assert checks and checks[-1] == long.capacity
    assert main_task(buf) == sorted(set(tasks))


def test_a_new_task_is_placed_as_the_paper_rule_places_it():
    # One true change: the decision "new" makes the paper's boundary and places the probe's rows as the
    # paper's rule inserts them, so the parts hold the same transitions as without the option (no batch is
    # drawn, so both buffers' generators give the same keys in the same order).
    on = build(steps=[SEG])
    task_stream(on, [0, 2], spikes=False)
    off = make_buffer("hrbts", 2000, obs_dim=2, act_dim=1, seed=0, **SNR)
    off.long.boundaries = StepBoundaries(off.storage, [SEG])
    task_stream(off, [0, 2], spikes=False)
    assert on.boundary_targets == [1]
    np.testing.assert_array_equal(on.long.part_sizes()[:-1], off.long.part_sizes())
    for part in ("sub0", "sub1", "residual"):
        np.testing.assert_array_equal(np.sort(on.storage.step[on.part_slots()[part]]),
                                      np.sort(off.storage.step[off.part_slots()[part]]))


def test_a_boundary_during_a_probe_decides_it_before_the_limit_is_read():
    # max_subreservoirs = 2: a false alarm's probe is cut short by a second false alarm 10 offers later; the
    # first returns to sub 0, so the second is not at the limit and probes too; the true change then opens sub 1.
    buf = build(steps=[2500, 2510, 2 * SEG], max_subreservoirs=2)
    task_stream(buf, [0, 0, 1], spikes=False)
    assert buf.boundary_targets == [0, 0, 1]
    assert [b[2] for b in buf.boundaries] == [1, 1, 2]


def test_the_boundaries_table_records_the_count_after_the_decision():
    buf = build(steps=[SEG, 2 * SEG])
    task_stream(buf, [0, 1, 0], spikes=False, stop=SEG + buf.front_capacity + 10)
    # Inside the probe: the sub-reservoirs that hold data (the probe's rows are the part "probe"), target -1.
    assert buf.long.similarity.active
    assert buf.boundaries[-1][2] == len(buf.long.subs) == 1 and buf.boundary_targets == [-1]
    assert len(buf.part_slots()["probe"]) == 10
    task_stream(buf, [0, 1, 0], spikes=False, start=SEG + buf.front_capacity + 10)
    assert buf.boundary_targets == [1, 0]
    assert [b[2] for b in buf.boundaries] == [2, 2] and len(buf.long.subs) == 2
    assert len(buf.part_slots()["probe"]) == 0


# ------------------------------------------------------------------------------- the side sample (hcb_ts)
def noisy_stream(buf, deltas, seg=3000, seed=0):
    """One segment per entry of ``deltas``: task 0 of :data:`TASKS` with its rotation matrix shifted by the
    entry, noise N(0, 0.01²), curiosity = the squared noise (the most curious rows are the noisiest)."""
    rng = np.random.default_rng(seed)
    m, b = TASKS[0]
    for i, d in enumerate(deltas):
        s = rng.normal(size=(seg, 2)).astype(np.float32)
        a = rng.uniform(-1, 1, size=(seg, 1)).astype(np.float32)
        e = 0.01 * rng.standard_normal(size=(seg, 2))
        nxt = (s + 0.1 * (s @ (m + d).T + a * b) + e).astype(np.float32)
        buf.add(s, a, np.zeros(seg), nxt, np.zeros(seg, bool), task=np.full(seg, i),
                step=np.arange(i * seg, (i + 1) * seg), curiosity=(e**2).sum(1))


def test_hcb_ts_tests_on_a_uniform_side_sample_not_on_its_most_curious_rows():
    buf = build(name="hcb_ts", capacity=1053, steps=[3000, 6000], n=300, k=1000)
    noisy_stream(buf, [0.0, 0.1, 0.0])
    assert buf.boundary_targets == [1, 0]  # the shifted task is new, the first comes back
    # The same probe tested on sub 0's kept rows (its noisiest) finds nothing new.
    long, st = buf.long, buf.storage
    kept = long.subs[0].occupied()
    kept = kept[st.step[kept] < 3000]
    kept_x = np.c_[st.obs[kept], st.action[kept]].astype(np.float64)
    kept_y = (st.next_obs[kept] - st.obs[kept]).astype(np.float64)
    rng = np.random.default_rng(9)
    s, a = rng.normal(size=(300, 2)), rng.uniform(-1, 1, size=(300, 1))
    m, b = TASKS[0]
    probe_y = 0.1 * (s @ (m + 0.1).T + a * b) + 0.01 * rng.standard_normal(size=(300, 2))
    assert choose_match([(kept_x, kept_y)], np.c_[s, a], probe_y).target == 0
    assert choose_match([long.similarity.samples[0].rows()], np.c_[s, a], probe_y).target is None
    # The side sample is a uniform sample of everything offered to sub 0, over both of its visits.
    sample = long.similarity.samples[0]
    assert sample.seen > sample.size == 2000
    arrival = sample.arrival[: sample.filled]
    assert arrival.min() < 300 and arrival.max() >= 6000 and 0.25 < (arrival >= 6000).mean() < 0.75


# ---------------------------------------------------------------------------- the level with few rows held
def test_the_level_holds_when_fewer_rows_are_held_out_than_the_probe_has():
    # 130 rows held: 100 fit, 30 held out, for a probe of 100 rows. Matching that reused the 30 reference
    # rows about 3 times each called 1.7 % of these probes new at level 1e-3; thinned to 30 pairs, 0.2 %.
    rng = np.random.default_rng(1)
    w = rng.normal(size=(4, 3))
    trials, new = 500, 0
    for _ in range(trials):
        x = rng.normal(size=(230, 3))
        y = np.c_[np.ones(230), x] @ w + 0.1 * rng.standard_t(5, size=(230, 3))
        new += choose_match([(x[:130], y[:130])], x[130:], y[130:]).target is None
    assert new / trials <= 3 * ALPHA


def test_matching_refuses_more_probe_rows_than_held_out_rows():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(50, 2))
    model = fit_dynamics(x, x @ rng.normal(size=(2, 2)))
    assert model is not None
    assert len(set(matched_reference(model, x[:20], x[20:]).tolist())) == 20
    with pytest.raises(ValueError, match="without replacement"):
        matched_reference(model, x[:31], x[31:])


def test_leverage_is_the_quadratic_form():
    rng = np.random.default_rng(5)
    x = rng.normal(size=(300, 3))
    y = x @ rng.normal(size=(3, 2)) + rng.normal(size=(300, 2))
    model = fit_dynamics(x, y)
    assert model is not None
    z = design_matrix((x - model.mean) / model.scale, model.degree)
    lev = np.einsum("ij,jk,ik->i", z, model.gram_inv, z)
    resid = y - z @ model.coef
    want = (resid**2 / model.var).sum(axis=1) / (1.0 + lev)
    np.testing.assert_allclose(surprise(model, x, y), want, rtol=1e-12)


def test_a_running_probe_state_is_checked():
    buf = build(steps=[SEG])
    task_stream(buf, [0, 1], spikes=False, stop=SEG + buf.front_capacity + 10)
    state = buf.state_dict()
    sim = state["policy"]["long"]["similarity"]
    assert sim["active"] and sim["n"] == 10
    length = buf.probe_length()
    full = copy.deepcopy(state)
    f = full["policy"]["long"]["similarity"]
    f["n"] = length  # the next offer would write past the probe
    for key, width in (("x", 3), ("y", 2)):
        f[key] = np.zeros((length, width))
    for key in ("keys", "slots", "arrivals"):
        f[key] = np.zeros(length, f[key].dtype)
    no_log = copy.deepcopy(state)
    no_log["policy"]["long"]["boundary_log"] = np.zeros((0, 3), np.int64)
    no_log["policy"]["long"]["similarity"]["targets"] = np.zeros(0, np.int64)
    undecided_early = copy.deepcopy(state)
    undecided_early["policy"]["long"]["similarity"]["active"] = False
    for bad in (full, no_log, undecided_early):
        with pytest.raises(ValueError, match="similarity"):
            buf.load_state_dict(bad)


@pytest.mark.parametrize(("path", "dtype"), [
    (("x",), np.float32), (("y",), np.float128), (("keys",), np.float32), (("slots",), np.uint64),
    (("arrivals",), np.int32), (("targets",), np.uint64), (("samples", 0, "x"), np.float32),
    (("samples", 0, "arrival"), np.uint64),
])
def test_a_probe_state_of_other_dtypes_is_refused(path, dtype):
    # Loading casts into the probe's arrays: a float128 row would turn inf, a uint64 slot beyond int64 negative.
    buf = build(steps=[SEG])
    task_stream(buf, [0, 1], spikes=False, stop=SEG + buf.front_capacity + 10)
    bad = copy.deepcopy(buf.state_dict())
    where = bad["policy"]["long"]["similarity"]
    for key in path[:-1]:
        where = where[key]
    expected = where[path[-1]].dtype
    where[path[-1]] = where[path[-1]].astype(dtype)
    entry = ".".join(str(key) if isinstance(key, str) else f"[{key}]" for key in path).replace(".[", "[")
    with pytest.raises(ValueError, match=rf"'policy.long.similarity.{re.escape(entry)}' has dtype "
                                         rf"{np.dtype(dtype)}; expected {expected}"):
        buf.load_state_dict(bad)


# ------------------------------------------------------------------------------------ max_subreservoirs
def test_at_the_limit_a_recurring_task_still_returns():
    # max_subreservoirs = number of tasks: the recurrences are probed at the limit and return, each sub pure.
    steps = [SEG * i for i in range(1, 6)]
    tasks = [0, 1, 2, 0, 1, 2]
    free = build(steps=steps)
    task_stream(free, tasks, spikes=False)
    limited = build(steps=steps, max_subreservoirs=3)
    task_stream(limited, tasks, spikes=False)
    for buf in (free, limited):
        assert buf.boundary_targets == [1, 2, 0, 1, 2]
        assert [b[2] for b in buf.boundaries] == [2, 3, 3, 3, 3]
        for j in range(3):
            assert set(buf.composition_by_part()[f"sub{j}"]) == {j}


def test_at_the_limit_a_new_task_stays_where_the_paper_rule_puts_it():
    # max_subreservoirs = 2 and a third task: no held task matches, so its data stay in the active sub 1.
    buf = build(steps=[SEG, 2 * SEG], max_subreservoirs=2)
    task_stream(buf, [0, 1, 2], spikes=False)
    assert buf.boundary_targets == [1, 1] and len(buf.long.subs) == 2 and buf.long.active == 1
    assert [b[2] for b in buf.boundaries] == [2, 2]
    assert set(buf.composition_by_part()["sub1"]) == {1, 2}


# ------------------------------------------------------------------------------------ small probes
def test_min_p_value_is_the_p_of_a_complete_separation():
    from curiosity_replay.algos.task_similarity import min_p_value
    for n1, n2 in ((1, 1), (6, 6), (7, 7), (5, 40)):
        assert min_p_value(n1, n2) == pytest.approx(rank_sum_test(np.arange(n2, n2 + n1), np.arange(n2))[1])
    assert min_p_value(6, 6) > ALPHA > min_p_value(7, 7)


@pytest.mark.parametrize("n", [1, 3, 6])
def test_a_probe_too_small_to_be_called_new_is_new(n):
    # Very different dynamics and too few rows for the test to reach its level: new, not a silent return.
    rng = np.random.default_rng(n)
    x = rng.normal(size=(1000, 3))
    y = x @ rng.normal(size=(3, 2)) + 0.01 * rng.normal(size=(1000, 2))
    probe_x = rng.normal(size=(n, 3))
    probe_y = 100.0 * probe_x @ rng.normal(size=(3, 2))
    match = choose_match([(x, y)], probe_x, probe_y)
    assert match.target is None and match.closest is None
    # Seven rows can be told apart.
    probe_x = rng.normal(size=(7, 3))
    assert choose_match([(x, y)], probe_x, 100.0 * probe_x @ rng.normal(size=(3, 2))).closest == 0


# ------------------------------------------------------------------------------------ detection latency
def test_the_latency_window_is_the_detectors():
    assert build("snr", n=300, k=1000).latency_window() == 300
    assert build("snr", n=300, k=99).latency_window() == 300  # the window, not the (capped) probe
    assert build("logshift").latency_window() == build("logshift").probe_length() == 100


def test_side_rows_of_the_last_window_before_a_boundary_are_left_out():
    from curiosity_replay.algos.task_similarity import SideSample
    sample = SideSample(10, 1, 1)
    rng = np.random.default_rng(0)
    for t in (4, 0, 3, 1, 2):
        sample.offer(np.array([float(t)]), np.array([0.0]), t, rng)
    np.testing.assert_array_equal(sample.rows()[0][:, 0], [0, 1, 2, 3, 4])
    np.testing.assert_array_equal(sample.rows((2, 4))[0][:, 0], [0, 1, 4])


def test_a_late_detection_does_not_merge_a_new_task_into_the_previous_one():
    # The boundary comes D = 300 offers after the change to a slightly shifted task (delta = 0.05): those 300
    # rows of the new task sit in sub 0's side sample. Left out (W = n = 300), the shift is found in 3 of 4
    # seeds with a larger z in each; kept, in 1 of 4.
    found = {}
    for latency in (0, 300):
        found[latency] = []
        for seed in range(4):
            buf = make_buffer("hrbts", 4000, obs_dim=2, act_dim=1, seed=seed, task_similarity=True, n=300,
                              k=1000, m=1.5)
            assert buf.long.similarity.latency == 300
            buf.long.similarity.latency = latency
            buf.long.boundaries = StepBoundaries(buf.storage, [3300])
            decide, matches = buf.long.similarity.decide, []
            buf.long.similarity.decide = lambda decide=decide, matches=matches: matches.append(decide()) or matches[-1]
            noisy_stream(buf, [0.0, 0.05], seed=seed)
            found[latency].append((buf.boundary_targets[0] == 1, matches[0].z[0]))
    assert sum(new for new, _ in found[300]) >= 3 and sum(new for new, _ in found[0]) <= 1
    assert all(with_[1] > without[1] for with_, without in zip(found[300], found[0]))


# ------------------------------------------------------------------------------------ low-severity rules
def test_a_boundary_before_the_budget_is_full_still_fills_it():
    # The first boundary comes after 1 500 of C_r = 1 900 offers: 550 rows go to the residual, and the
    # growth of sub 1 frees none of them until the long-term part holds C_r.
    buf = build(steps=[1600, 3200])
    checks = watch_capacity(buf)
    task_stream(buf, [0, 1, 0], spikes=False, seg=1600)
    assert buf.boundary_targets == [1, 0] and checks[-1] == buf.long.capacity


def test_the_closest_candidate_is_the_one_of_smallest_effect_not_of_smallest_z():
    # Two copies of one task: the big side sample gives a larger |z| for the same effect; with a probe that
    # is a little off both, the effect size, not z, picks the closer one.
    rng = np.random.default_rng(6)
    w = rng.normal(size=(3, 2))
    x = rng.normal(size=(4000, 3))
    y = x @ w + 0.1 * rng.normal(size=(4000, 2))
    probe_x = rng.normal(size=(200, 3))
    probe_y = probe_x @ w + 0.1 * rng.normal(size=(200, 2))
    match = choose_match([(x[:400], y[:400]), (x, y)], probe_x, probe_y)
    assert match.closest == int(np.nanargmin(match.effect))
    new, ref = rng.normal(0.3, 1, 40), rng.normal(0, 1, 60)
    from curiosity_replay.algos.task_similarity import rank_sum
    u, z, p = rank_sum(new, ref)
    assert (z, p) == rank_sum_test(new, ref)
    assert u == pytest.approx(stats.mannwhitneyu(new, ref, alternative="greater").statistic)
