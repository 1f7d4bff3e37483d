"""Every buffer's ``boundaries`` and ``sample(n, with_info=True)`` (what was replayed, with the same draws)."""

from __future__ import annotations

import numpy as np
import pytest

from curiosity_replay.algos.buffers import BUFFER_NAMES, SampleInfo, make_buffer

PARAMS = dict(n=20, k=40, m=3.0)


def _filled(kind: str, steps: int = 300):
    buf = make_buffer(kind, capacity=120, obs_dim=2, act_dim=1, seed=4, **PARAMS)
    rng = np.random.default_rng(0)
    for t in range(steps):
        task = int(t >= steps // 2)
        obs = rng.normal(task, 1.0, 2)
        buf.add(obs, rng.normal(size=1), float(task), obs + 0.1, False, task=task, step=t,
                curiosity=float(rng.uniform()) + 5.0 * task, param=1.0 + task)
    return buf


@pytest.mark.parametrize("kind", BUFFER_NAMES)
def test_sample_with_info_draws_the_same_rows_and_says_where_they_came_from(kind):
    plain, informed = _filled(kind), _filled(kind)
    for _ in range(3):
        batch = plain.sample(64)
        other, info = informed.sample(64, with_info=True)
        assert isinstance(info, SampleInfo) and len(info) == 64
        np.testing.assert_array_equal(batch.obs, other.obs)
        store = informed.storage
        np.testing.assert_array_equal(store.gather(info.slot).obs, other.obs)
        np.testing.assert_array_equal(info.task, (info.step >= 150).astype(np.int16))
        np.testing.assert_array_equal(info.param, 1.0 + info.task)
        for name, slots in informed.part_slots().items():
            assert set(info.slot[info.part == name]) <= set(slots.tolist())
    np.testing.assert_array_equal(plain.sample(16).obs, informed.sample(16).obs)  # the RNGs stayed in step


@pytest.mark.parametrize("kind", BUFFER_NAMES)
def test_every_buffer_has_boundaries_empty_where_it_places_none(kind):
    buf = _filled(kind)
    assert isinstance(buf.boundaries, list)
    assert buf.places_boundaries == (kind in ("hrbts", "hcb_ts", "oracle"))
    if kind == "oracle":
        assert [step for _, step, _ in buf.boundaries] == [150]
    if not buf.places_boundaries:
        assert buf.boundaries == []
    assert sum(sum(c.values()) for c in buf.composition_by_part().values()) == len(buf)


def test_sample_info_refuses_a_slot_that_holds_nothing():
    buf = make_buffer("fifo", capacity=10, obs_dim=2, act_dim=1, seed=0)
    buf.add(np.zeros(2), np.zeros(1), 0.0, np.zeros(2), False, task=0, step=0)
    with pytest.raises(ValueError, match=r"slots \[5\] hold no stored transition"):
        buf.sample_info(np.array([5]))
