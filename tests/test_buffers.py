"""Closed-form and statistical tests of every buffer policy (observation = stream index; SPEC §6)."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from scipy import stats

from curiosity_replay.algos.buffers import BUFFER_NAMES, CURIOSITY_BUFFERS, largest_remainder_split, make_buffer
from helpers import push_stream, random_curiosity, stored_indices

DETECTOR = dict(n=20, k=50, m=1.5)


def build(name: str, capacity: int = 200, seed: int = 0, **kw):
    params = {**DETECTOR, **kw} if name in ("hrbts", "hcb_ts") else kw
    return make_buffer(name, capacity, obs_dim=3, act_dim=2, seed=seed, **params)


# ------------------------------------------------------------------------------------ largest remainder
def test_largest_remainder_split_is_exact_and_breaks_ties_to_lower_index():
    assert largest_remainder_split(512, np.array([1, 1, 1])).tolist() == [171, 171, 170]
    assert largest_remainder_split(10, np.array([0, 5, 5])).tolist() == [0, 5, 5]
    assert largest_remainder_split(7, np.array([3, 0, 4])).tolist() == [3, 0, 4]
    rng = np.random.default_rng(1)
    for _ in range(200):
        sizes = rng.integers(0, 50, rng.integers(1, 8))
        sizes[rng.integers(len(sizes))] += 1
        b = int(rng.integers(1, 600))
        draws = largest_remainder_split(b, sizes)
        assert draws.sum() == b
        quota = b * sizes / sizes.sum()
        assert np.all(draws >= np.floor(quota)) and np.all(draws <= np.floor(quota) + 1)
        assert np.all(draws[sizes == 0] == 0)


@pytest.mark.parametrize("total, sizes, match", [
    (5, np.array([0, 0]), r"sizes must be .*a positive sum.*got \[0, 0\]"),
    (5, np.array([3, -1]), r"sizes must be .*non-negative.*got \[3, -1\]"),
    (5, np.array([2.7, 1.2]), r"sizes must be .*integers.*got \[2.7, 1.2\]"),
    (5, np.array([True, False]), r"sizes must be .*integers"),
    (5, np.array([[1, 2]]), r"sizes must be a 1-d array"),
    (-1, np.array([1, 2]), r"total must be an integer >= 0; got -1"),
    (2.0, np.array([1, 2]), r"total must be an integer >= 0; got 2.0"),
])
def test_largest_remainder_split_refuses_sizes_or_totals_outside_its_contract(total, sizes, match):
    with pytest.raises(ValueError, match=match):
        largest_remainder_split(total, sizes)


# ------------------------------------------------------------------------------------------------ FIFO
@pytest.mark.parametrize("chunk", [0, 37, 1000])
def test_fifo_keeps_exactly_the_last_capacity(chunk):
    buf = build("fifo", capacity=100)
    push_stream(buf, 0, 1234, chunk=chunk)
    assert len(buf) == 100
    assert stored_indices(buf).tolist() == list(range(1134, 1234))
    sample = buf.sample(100).obs[:, 0]
    assert sample.min() >= 1134 and sample.max() < 1234


def test_fifo_batch_and_single_adds_give_the_same_state():
    single, batched = build("fifo", 64), build("fifo", 64)
    push_stream(single, 0, 300)
    push_stream(batched, 0, 300, chunk=50)
    a, b = single.state_dict(), batched.state_dict()
    for name in ("rows", "step", "task", "curiosity"):
        np.testing.assert_array_equal(a["storage"][name], b["storage"][name])
    np.testing.assert_array_equal(single.sample(64).obs, batched.sample(64).obs)


# ------------------------------------------------------------------------------------------------- HRB
def test_hrb_reservoir_is_a_uniform_sample_chi_square():
    """Offered M = 1000 items, the C_r = 95 reservoir keeps each with probability C_r / M."""
    segments, trials, offered = 10, 300, 1000
    counts = np.zeros(segments)
    for seed in range(trials):
        buf = build("hrb", capacity=100, seed=seed)  # front 5, reservoir 95
        push_stream(buf, 0, offered + 5, chunk=1005)
        kept = stored_indices(buf, "reservoir")
        assert len(kept) == 95 and kept.max() < offered  # the last 5 are still in the front
        counts += np.bincount(kept * segments // offered, minlength=segments)
    result = stats.chisquare(counts)
    print(f"HRB survivors per segment over {trials} seeds: {counts.astype(int).tolist()}, p = {result.pvalue:.3f}")
    assert result.pvalue > 1e-3
    # The same statistic must reject a biased keep-the-most-recent policy: the test has power.
    biased = np.zeros(segments)
    biased[-1] = counts.sum()
    assert stats.chisquare(biased).pvalue < 1e-6


def test_hrb_front_is_the_most_recent_and_batches_split_25_487():
    buf = build("hrb", capacity=20_000)
    push_stream(buf, 0, 25_000, chunk=5000)
    assert stored_indices(buf, "fifo").tolist() == list(range(24_000, 25_000))
    obs = buf.sample(512).obs[:, 0]
    assert (obs[:25] >= 24_000).all()  # the front's 25 rows come first
    assert len(obs) == 512


def test_hybrid_front_fills_the_batch_while_the_long_term_part_is_small():
    buf = build("hrb", capacity=2000)  # front 100
    push_stream(buf, 0, 110)  # 10 items in the reservoir
    obs = buf.sample(64).obs[:, 0]
    assert len(obs) == 64
    assert (obs[54:] < 10).all() and (obs[:54] >= 10).all()


# ------------------------------------------------------------------------------------------------- HCB
def test_hcb_keeps_exactly_the_highest_curiosity_offered():
    buf = build("hcb", capacity=200)  # front 10, reservoir 190
    total = 3000
    push_stream(buf, 0, total, curiosity=random_curiosity)
    offered = np.arange(total - 10)
    top = offered[np.argsort(random_curiosity(offered))[-190:]]
    assert stored_indices(buf, "reservoir").tolist() == sorted(top.tolist())
    assert stored_indices(buf, "fifo").tolist() == list(range(total - 10, total))


@pytest.mark.parametrize("direction", ["decreasing", "increasing"])
def test_hcb_with_monotone_keys(direction):
    buf = build("hcb", capacity=200)
    sign = -1.0 if direction == "decreasing" else 1.0
    push_stream(buf, 0, 1000, curiosity=lambda i: 5000.0 + sign * i)
    kept = stored_indices(buf, "reservoir").tolist()
    # Offered items are 0..989; decreasing keys keep the first 190, increasing keys the last 190.
    assert kept == (list(range(190)) if direction == "decreasing" else list(range(800, 990)))


def test_hcb_rejects_equal_keys():
    buf = build("hcb", capacity=20)  # front 1, reservoir 19
    push_stream(buf, 0, 100, curiosity=lambda i: np.ones(len(i)))
    assert stored_indices(buf, "reservoir").tolist() == list(range(19))


# ------------------------------------------------------------------------------------------------- MTR
def test_mtr_with_certain_promotion_is_a_fifo_of_max_size():
    buf = build("mtr", capacity=301, n_sub=3, beta=1.0)  # sub-buffers of 100, max_size 300
    push_stream(buf, 0, 2000)
    assert len(buf) == 300 and buf.capacity == 301
    assert stored_indices(buf).tolist() == list(range(1700, 2000))
    assert stored_indices(buf, "sub0").tolist() == list(range(1900, 2000))
    assert stored_indices(buf, "sub2").tolist() == list(range(1700, 1800))


def test_mtr_without_promotion_parks_everything_in_the_overflow():
    buf = build("mtr", capacity=300, n_sub=3, beta=0.0)
    push_stream(buf, 0, 2000)
    assert stored_indices(buf, "sub0").tolist() == list(range(1900, 2000))
    assert stored_indices(buf, "overflow").tolist() == list(range(1700, 1900))
    assert len(buf) == 300
    wasteful = build("mtr", capacity=300, n_sub=3, beta=0.0, no_waste=False)
    push_stream(wasteful, 0, 2000)
    assert stored_indices(wasteful).tolist() == list(range(1900, 2000))


def test_mtr_cascade_total_and_order_invariants():
    buf = build("mtr", capacity=600, n_sub=3, beta=0.5, seed=3)
    for stop in range(100, 5000, 100):
        push_stream(buf, stop - 100, stop)
        assert len(buf) <= buf.max_size == 600
        if stop >= 600:
            assert len(buf) == 600  # with no_waste the total stays at max_size once full
        parts = buf.part_slots()
        # Each sub-buffer holds items older than the faster one before it (a cascade of FIFOs).
        for j in range(2):
            newer, older = stored_indices(buf, f"sub{j}"), stored_indices(buf, f"sub{j + 1}")
            if len(newer) and len(older):
                assert older.max() < newer.min()
        assert sum(len(s) for s in parts.values()) == len(buf)


def test_mtr_batches_are_split_proportionally_by_largest_remainder():
    buf = build("mtr", capacity=600, n_sub=3, beta=0.5, seed=5)
    push_stream(buf, 0, 1777)
    parts = {name: set(stored_indices(buf, name).tolist()) for name in buf.part_slots()}
    sizes = np.array([len(parts[name]) for name in ("overflow", "sub0", "sub1", "sub2")])
    for batch_size in (512, 100, 7):
        obs = buf.sample(batch_size).obs[:, 0].astype(int)
        got = [sum(o in parts[name] for o in obs) for name in ("overflow", "sub0", "sub1", "sub2")]
        assert got == largest_remainder_split(batch_size, sizes).tolist()


# ------------------------------------------------------------------------------------ task separation
def heap_entries(heap):
    return sorted(heap.heap)  # (key, arrival, slot), lowest first


def test_boundary_hands_over_exactly_the_lowest_priority_items_and_loses_none():
    buf = make_buffer("oracle", 400, 3, 2, seed=7, oracle_boundaries=[1000, 1500, 1600])  # front 20, C_r 380
    long = buf.long
    done = 0
    # The transition with step s is offered when transition s + 20 arrives (the front holds 20).
    for stop, n_subs in ((1020, 1), (1520, 2), (1620, 3)):
        push_stream(buf, done, stop)
        done = stop + 1
        before = {j: heap_entries(h) for j, h in enumerate(long.subs)}
        residual_before = set(long.residual[long.residual_head:].tolist())
        total_before = long.size
        held_before = set(stored_indices(buf).tolist())
        arrival_before, index_before = buf.arrival.copy(), buf.storage.obs[:, 0].astype(int).copy()
        assert len(long.subs) == n_subs
        push_stream(buf, stop, stop + 1)  # the next offer is the transition with the boundary step
        assert len(long.subs) == n_subs + 1
        cap = 380 // (n_subs + 1)
        moved = set()
        for j, entries in before.items():
            r = max(0, len(entries) - cap)
            assert heap_entries(long.subs[j]) == entries[r:]  # kept: all but the r smallest (key, arrival)
            moved |= {slot for _, _, slot in entries[:r]}
        # The pool is the moved items plus the old residual, oldest first; the boundary transition's own
        # insert into the new sub-reservoir then takes the oldest pool item's slot (SPEC §3.8).
        pool = sorted(moved | residual_before, key=lambda slot: arrival_before[slot])
        residual = long.residual[long.residual_head:]
        assert residual.tolist() == pool[1:]
        assert long.size == total_before  # a boundary leaves the total unchanged
        assert held_before - {index_before[pool[0]]} <= set(stored_indices(buf).tolist())


def test_a_forced_boundary_opens_one_sub_reservoir_however_many_rows_share_its_step():
    """Four envs add four rows per step: the boundary at step 50 is one boundary, not four; a listed step
    no row carries (75) opens one at the first row past it; and a checkpoint keeps which have fired."""
    buf = make_buffer("oracle", 200, 2, 1, seed=0, oracle_boundaries=[50, 75])
    k = 4
    for t in range(100):
        if t == 75:
            continue
        if t == 60:
            state = buf.state_dict()
        buf.add(np.full((k, 2), t, np.float32), np.zeros((k, 1), np.float32), np.zeros(k, np.float32),
                np.zeros((k, 2), np.float32), np.zeros(k, bool), task=0, step=t)
    assert [step for _, step, _ in buf.boundaries] == [50, 76]
    assert len(buf.long.subs) == 3
    again = make_buffer("oracle", 200, 2, 1, seed=0, oracle_boundaries=[50, 75])
    again.load_state_dict(state)
    assert again.long.boundaries.n_fired == 1


@pytest.mark.parametrize("first", [0, 5])
def test_a_forced_boundary_before_any_offered_row_opens_no_empty_sub_reservoir(first):
    """schedule.change_points start at 0 (the first task's start): a boundary there has nothing before it to
    separate, so it opens no sub-reservoir; left empty, sub0 would hold a third of the budget for the whole run."""
    def run(boundaries):
        buf = make_buffer("oracle", 2000, 1, 1, 0, oracle_boundaries=boundaries)
        for t in range(first, 4000):
            buf.add(np.array([t], np.float32), np.zeros(1), 0.0, np.zeros(1), False, task=int(t >= 1000), step=t)
        return buf
    with_start, without = run([0, 1000]), run([1000])
    assert len(with_start) == len(without) == 2000
    assert with_start.boundaries == without.boundaries == [(1000 - first, 1000, 2)]
    sizes = {name: len(slots) for name, slots in with_start.part_slots().items()}
    assert sizes == {"fifo": 100, "sub0": 950, "sub1": 950, "residual": 0}
    assert with_start.long.boundaries.n_fired == 2  # the step at the start is consumed, not pending


def test_residual_gives_one_item_per_accepted_insert_until_empty():
    buf = make_buffer("oracle", 400, 3, 2, seed=1, oracle_boundaries=[2000])  # C_r 380
    push_stream(buf, 0, 2021)
    long = buf.long
    # 190 moved at the boundary; the boundary transition's insert took one.
    assert long.residual_size == 189 and [h.size for h in long.subs] == [190, 1]
    push_stream(buf, 2021, 2100)
    assert long.residual_size == 190 - 80 and long.subs[1].size == 80  # still growing: all accepted
    push_stream(buf, 2100, 6000)
    assert long.residual_size == 0 and [h.size for h in long.subs] == [190, 190]
    assert long.size == 380


def test_oracle_places_boundaries_at_true_task_changes():
    buf = make_buffer("oracle", 400, 3, 2, seed=0)
    push_stream(buf, 0, 3000, task_of=lambda i: (i >= 1000).astype(int) + (i >= 2000))
    assert [(step, t) for _, step, t in buf.boundaries] == [(1000, 2), (2000, 3)]
    assert buf.composition(exclude_fifo=True) == pytest.approx({0: 1 / 3, 1: 1 / 3, 2: 1 / 3}, abs=0.01)


def test_hrbts_detector_opens_a_sub_reservoir_at_a_curiosity_burst():
    def curiosity(i):
        quiet = 0.5 + 0.01 * np.sin(i)
        burst = 0.5 + 3.0 * (i % 2)  # std 1.5 > 1/m
        return np.where((i >= 3000) & (i < 3030), burst, quiet)

    buf = make_buffer("hrbts", 400, 3, 2, seed=0, n=20, k=500, m=1.5, record_trace=True)
    push_stream(buf, 0, 6000, curiosity=curiosity)
    # The detector sees each transition when it leaves the 20-slot front, so offer index = step. The
    # window std first exceeds 1/m = 0.667 with the second 3.5 in the window: 3*sqrt(.1*.9) = 0.9 at 3003
    # (one 3.5 gives 3*sqrt(.05*.95) = 0.654).
    assert [step for _, step, _ in buf.boundaries] == [3003]
    assert len(buf.long.subs) == 2
    assert buf.detector.boundaries == [3003]
    trace = buf.detector_trace()
    assert len(trace["step"]) == 6000 - 20 and trace["step"][3003] == 3003 and trace["env_time"][3003] == 3023
    assert np.flatnonzero(trace["boundary"]).tolist() == [3003]
    with pytest.raises(ValueError, match="record_trace=False"):
        make_buffer("hrbts", 400, 3, 2, seed=0, n=20, k=500, m=1.5).detector_trace()


def test_hcb_ts_keys_by_curiosity_inside_each_sub_reservoir():
    buf = make_buffer("hcb_ts", 400, 3, 2, seed=0, n=20, k=10_000, m=1.5)
    push_stream(buf, 0, 3000, curiosity=random_curiosity)
    assert not buf.boundaries
    offered = np.arange(3000 - 20)
    top = offered[np.argsort(random_curiosity(offered))[-380:]]
    assert stored_indices(buf, "sub0").tolist() == sorted(top.tolist())


# ------------------------------------------------------------------------------------ every buffer
@pytest.mark.parametrize("name", BUFFER_NAMES)
def test_every_batch_has_exactly_batch_size_rows(name):
    buf = build(name, capacity=300)
    rng = np.random.default_rng(0)
    done = 0
    for stop in (1, 5, 17, 60, 299, 301, 1000, 2500):
        push_stream(buf, done, stop, curiosity=random_curiosity)
        done = stop
        for batch_size in {1, len(buf) // 2 + 1, len(buf), int(rng.integers(1, len(buf) + 1))}:
            batch = buf.sample(batch_size)
            assert len(batch) == batch_size
            assert batch.obs.shape == (batch_size, 3) and batch.action.shape == (batch_size, 2)
            assert batch.reward.shape == batch.terminated.shape == (batch_size,)
            assert batch.obs.dtype == np.float32 and batch.terminated.dtype == np.bool_
            np.testing.assert_array_equal(batch.next_obs, batch.obs + 1)  # rows stay whole
        assert len(buf) <= buf.capacity


@pytest.mark.parametrize("name", BUFFER_NAMES)
def test_state_dict_round_trip_is_bit_identical(name):
    buf = build(name, capacity=300, seed=11)
    push_stream(buf, 0, 700, curiosity=random_curiosity, task_of=lambda i: (i >= 400).astype(int))
    saved = copy.deepcopy(buf.state_dict())
    restored = build(name, capacity=300, seed=999)  # a different seed: everything must come from the state
    restored.load_state_dict(saved)

    def continue_stream(b):
        out = []
        for stop in range(750, 1500, 50):
            push_stream(b, stop - 50, stop, curiosity=random_curiosity, task_of=lambda i: (i >= 1000).astype(int))
            batch = b.sample(64)
            out.append((batch.obs.copy(), batch.reward.copy(), b.composition(), b.composition(exclude_fifo=True)))
        return out

    push_stream(buf, 700, 700)
    for (o1, r1, c1, n1), (o2, r2, c2, n2) in zip(continue_stream(buf), continue_stream(restored)):
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        assert c1 == c2 and n1 == n2


@pytest.mark.parametrize("name", ["hrb", "mtr", "hrbts", "hcb"])
def test_batch_adds_equal_single_adds(name):
    a, b = build(name, 300, seed=2), build(name, 300, seed=2)
    push_stream(a, 0, 1500, curiosity=random_curiosity)
    push_stream(b, 0, 1500, curiosity=random_curiosity, chunk=111)
    np.testing.assert_array_equal(a.sample(256).obs, b.sample(256).obs)
    assert a.composition_by_part() == b.composition_by_part()


def test_composition_views():
    buf = build("hrb", capacity=200)  # front 10
    push_stream(buf, 0, 200, task_of=lambda i: (i >= 150).astype(int))
    assert buf.composition() == {0: 0.75, 1: 0.25}
    assert buf.composition(exclude_fifo=True) == pytest.approx({0: 150 / 190, 1: 40 / 190})
    assert buf.composition_counts() == {0: 150, 1: 50}
    assert set(buf.composition_by_part()) == {"fifo", "reservoir"}
    assert build("fifo").composition() == {}


def test_max_subreservoirs_caps_the_number_of_boundaries():
    buf = make_buffer("oracle", 400, 3, 2, seed=0, oracle_boundaries=[500, 1000, 1500], max_subreservoirs=2)
    push_stream(buf, 0, 3000)
    assert len(buf.long.subs) == 2 and [step for _, step, _ in buf.boundaries] == [500]
    with pytest.raises(ValueError, match="max_subreservoirs must be an integer >= 1"):
        make_buffer("hrbts", 400, 3, 2, seed=0, n=5, k=5, m=1.0, max_subreservoirs=0)


def test_the_curiosity_buffers_are_the_ones_that_need_curiosity():
    needs = tuple(n for n in BUFFER_NAMES if make_buffer(n, 100, 2, 1, seed=0, n=10, k=20, m=1.5).needs_curiosity)
    assert needs == CURIOSITY_BUFFERS
