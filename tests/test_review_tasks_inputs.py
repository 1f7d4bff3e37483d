"""Silent traps of the tasks' and the curiosity ensemble's public entry points: bad input is refused when given.

Each test gives one entry point an input that it used to take without a word while it went on doing something
other than what was asked: a NaN action stepping a real Pendulum / MuJoCo env (DESIGN.md, "Conventions": a
bad parameter raises and names what was wrong), a NaN, None or string transition scored or pushed by the
curiosity ensemble (SPEC §3.5), a misspelt ``curiosity_feed`` (SPEC §2 b), a NaN task value given a task id
(SPEC §2 dd), and an explicit schedule answering the raw type of its values.
"""

from __future__ import annotations

from collections import deque

import gymnasium as gym
import numpy as np
import pytest

from curiosity_replay.algos.curiosity import CuriosityEnsemble, push_feed
from curiosity_replay.tasks.envs import SCHEDULED_IDS, make_env
from curiosity_replay.tasks.scheduled import ExplicitSchedule
from curiosity_replay.tasks.schedules import nearest_task

S, A = 3, 1


# ------------------------------------------------------------------------------------------------
# Environments: a NaN or inf action
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name, value, bad", [("pendulum", 1.4, [np.nan]), ("pendulum", 1.0, [-np.inf]),
                                              ("hopper", 4.75, [0.0, np.nan, 0.0]),
                                              ("hopper", 0.75, [np.inf, 0.0, 0.0])])
def test_a_non_finite_action_is_refused_and_nothing_is_stepped(name, value, bad):
    # Pendulum would carry the NaN in its state until the next reset; MuJoCo prints a warning and goes on.
    env, ref = make_env(name, value, seed=0), make_env(name, value, seed=0)
    env.reset(), ref.reset()
    with pytest.raises(ValueError, match=rf"{name}: action must be finite"):
        env.step(np.array(bad, dtype=np.float32))
    assert env.elapsed_steps == 0
    zero = np.zeros(env.action_space.shape, np.float32)
    np.testing.assert_array_equal(env.step(zero)[0], ref.step(zero)[0])  # the episode goes on unharmed
    env.close(), ref.close()


def test_a_drifting_id_refuses_a_nan_action_without_advancing_its_schedule():
    env = gym.make(SCHEDULED_IDS[("pendulum", "prolonged")], seed=0)
    env.reset()
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(np.array([np.nan], np.float32))
    assert env.schedule_step == 0
    _, _, _, _, info = env.step(np.zeros(1, np.float32))
    assert np.isfinite(info["task_value"]) and info["schedule_step"] == 1


# ------------------------------------------------------------------------------------------------
# Curiosity ensemble: what score and push take
# ------------------------------------------------------------------------------------------------


def _ensemble() -> CuriosityEnsemble:
    return CuriosityEnsemble(S, A, weights=(1.0, 1.0, 1.0), fifo_capacity=16, batch_size=4, hidden=(8,), seed=0)


def _good() -> dict[str, object]:
    return dict(obs=np.zeros(S, np.float32), action=np.zeros(A, np.float32), reward=np.float32(0.5),
                next_obs=np.ones(S, np.float32))


@pytest.mark.parametrize("field, value, message", [
    ("obs", np.array([0.0, np.nan, 0.0]), "obs holds NaN or inf"),
    ("next_obs", np.array([np.inf, 0.0, 0.0]), "next_obs holds NaN or inf"),
    ("action", np.array([-np.inf]), "action holds NaN or inf"),
    ("reward", np.nan, "reward holds NaN or inf"),
    ("obs", np.array([1e300, 0.0, 0.0]), r"obs holds NaN or inf \(or values beyond float32\)"),
    ("reward", None, "reward must hold real numbers; got None"),
    ("reward", "1.5", "reward must hold real numbers; got '1.5'"),
    ("action", np.array([1 + 2j]), "action must hold real numbers"),
    ("obs", np.array([None, 0.0, 0.0]), "obs must hold real numbers"),
])
@pytest.mark.filterwarnings("ignore:overflow encountered in cast:RuntimeWarning")  # 1e300 cast to float32
def test_score_and_push_refuse_what_is_not_a_finite_real_transition(field, value, message):
    # None became NaN, a string was parsed as a number and a complex number lost its imaginary part; a NaN
    # scored the curiosity NaN (the buffer's priority) and, pushed, trained every net on it.
    ens = _ensemble()
    ens.push(**_good())
    bad = {**_good(), field: value}
    for call in (ens.score, ens.score_details, ens.push):
        with pytest.raises(ValueError, match=message):
            call(**bad)  # type: ignore[operator]
    assert len(ens) == 1
    assert np.isfinite(ens.score(**_good())).all()  # type: ignore[arg-type]


def test_valid_inputs_of_any_real_dtype_score_as_their_float32_cast():
    ens = _ensemble()
    rng = np.random.default_rng(0)
    o, a, o2 = rng.normal(size=(5, S)), rng.normal(size=(5, A)), rng.normal(size=(5, S))
    r = rng.normal(size=5)
    cast = [x.astype(np.float32) for x in (o, a, r, o2)]
    np.testing.assert_array_equal(ens.score(o, a, r, o2), ens.score(*cast))
    np.testing.assert_array_equal(ens.score(o[0].tolist(), a[0].tolist(), float(r[0]), o2[0].tolist()),
                                  ens.score(cast[0][0], cast[1][0], cast[2][0], cast[3][0]))
    assert ens.score(np.zeros(S, np.int64), np.array([True]), 1, np.ones(S, np.int32)).shape == (1,)


@pytest.mark.parametrize("kwargs, message", [
    (dict(feed="evcted", front_capacity=2), "curiosity_feed must be one of 'evicted', 'new'; got 'evcted'"),
    (dict(feed="evicted", front_capacity=-1), "front_capacity must be an integer >= 0; got -1"),
    (dict(feed="evicted", front_capacity=2.5), "front_capacity must be an integer >= 0; got 2.5"),
    (dict(feed="evicted", front_capacity=True), "front_capacity must be an integer >= 0; got True"),
])
def test_push_feed_refuses_a_misspelt_feed_or_a_bad_front_capacity(kwargs, message):
    # A misspelt feed fed as "new"; -1 fed the new transition; 2.5 delayed by 3 rows.
    ens = _ensemble()
    delay: deque = deque()
    transition = (np.zeros(S, np.float32), np.zeros(A, np.float32), 0.0, np.zeros(S, np.float32))
    with pytest.raises(ValueError, match=message):
        push_feed(ens, transition, delay=delay, **kwargs)  # type: ignore[arg-type]
    assert len(ens) == 0 and not delay


def test_push_feed_with_valid_arguments_delays_by_the_front():
    ens = _ensemble()
    delay: deque = deque()
    for i in range(4):
        row = np.full(S, i, np.float32)
        push_feed(ens, (row, np.zeros(A, np.float32), float(i), row), feed="evicted", front_capacity=np.int64(2),
                  delay=delay)
    # Two new rows while the front fills, then the rows of steps 0 and 1 as the front evicts them.
    np.testing.assert_array_equal(ens._reward[:4], [0.0, 1.0, 0.0, 1.0])


# ------------------------------------------------------------------------------------------------
# Schedules
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("values", [[np.nan], [1.4, np.inf], np.array([[1.0], [-np.inf]])])
def test_nearest_task_refuses_a_non_finite_value(values):
    # argmin answered task 0 for every one of them (+inf is nearest the largest test value, not the first).
    with pytest.raises(ValueError, match="nearest_task: values must be finite"):
        nearest_task(values, (1.0, 1.4, 1.8))


def test_an_explicit_schedule_answers_its_values_as_the_env_takes_them():
    mw = ExplicitSchedule("metaworld", (0, 10), (1.0, np.int64(2)), total_steps=20)
    assert mw.values == (1, 2) and all(type(mw.value(s)) is int for s in (0, 15))
    pend = ExplicitSchedule("pendulum", (0, 10), (np.float32(1.4), 1), total_steps=20)
    assert all(type(pend.value(s)) is float for s in (0, 15))
    assert pend.values == (float(np.float32(1.4)), 1.0) and pend.segment_tasks == (1, 0)


@pytest.mark.parametrize("delay", [deque(maxlen=2), deque([None, None, None])])
def test_push_feed_refuses_a_delay_line_that_is_not_the_fronts(delay):
    # deque(maxlen=2) dropped every evicted row before it was read (all pushes were the new row); three rows
    # behind a front of two delayed the feed by three.
    ens = _ensemble()
    transition = (np.zeros(S, np.float32), np.zeros(A, np.float32), 0.0, np.zeros(S, np.float32))
    before = list(delay)
    with pytest.raises(ValueError, match="delay must be an unbounded deque of at most front_capacity=2 rows"):
        push_feed(ens, transition, feed="evicted", front_capacity=2, delay=delay)
    assert len(ens) == 0 and list(delay) == before
    push_feed(ens, transition, feed="new", front_capacity=2, delay=delay)  # "new" does not read the delay line
    assert len(ens) == 1


def test_load_state_dict_refuses_a_fifo_whose_write_position_disagrees_with_its_size():
    ens = _ensemble()
    for i in range(5):
        ens.push(**{**_good(), "reward": np.float32(i)})
    state = ens.state_dict()
    state["fifo"]["write"] = 2  # push() writes at the size until the FIFO is full: rows 2.. would be overwritten
    fresh = _ensemble()
    with pytest.raises(ValueError, match=r"'ensemble.fifo.write' \(2\) and 'ensemble.fifo.size' \(5\) disagree"):
        fresh.load_state_dict(state)
    assert len(fresh) == 0
    fresh.load_state_dict(ens.state_dict())
    assert len(fresh) == 5 and fresh._write == 5
    full = _ensemble()
    for _ in range(20):  # wrapped: any write position is consistent with a full FIFO
        full.push(**_good())
    other = _ensemble()
    other.load_state_dict(full.state_dict())
    assert (len(other), other._write) == (16, 4)


def test_a_drifting_id_refuses_another_env_or_setting():
    # Gymnasium merges the caller's kwargs over the registered ones: env="hopper" built a Hopper under the
    # Pendulum id, whose spec then named Hopper.
    pid = SCHEDULED_IDS[("pendulum", "prolonged")]
    for kwargs, named in ((dict(env="hopper"), "env='pendulum'; got env='hopper'"),
                          (dict(setting="sine"), "setting='prolonged'; got setting='sine'")):
        with pytest.raises(ValueError, match=f"{pid} is {named}"):
            gym.make(pid, **kwargs)
    env = gym.make(pid, env="pendulum", setting="prolonged", seed=0)  # the id's own pair may be repeated
    assert (env.unwrapped.spec.id, env.get_wrapper_attr("setting")) == (pid, "prolonged")
    env.close()


def _metaworld_task1_obs(make_seed: int, reset_seed: int) -> np.ndarray:
    """The first observation of task 1 of a two-task Meta-World stream made with ``make_seed`` and reset with
    ``reset_seed``: task 1's env is built only when the stream reaches it (at the reset after step 3)."""
    env = gym.make(SCHEDULED_IDS[("metaworld", "prolonged")], change_points=(0, 3), values=(0, 1), total_steps=10,
                   seed=make_seed)
    env.reset(seed=reset_seed)
    for _ in range(4):
        env.step(np.zeros(env.action_space.shape, np.float32))
    obs, info = env.reset()
    assert info["task_id"] == 1
    env.close()
    return obs


def test_a_seeded_reset_of_metaworld_seeds_the_task_envs_built_after_it():
    pytest.importorskip("metaworld")
    # Task 1's env was built from the construction seed, so reset(seed=5) gave a stream that depended on
    # the seed given to make as well.
    np.testing.assert_array_equal(_metaworld_task1_obs(0, 5), _metaworld_task1_obs(5, 5))
    assert not np.array_equal(_metaworld_task1_obs(0, 5), _metaworld_task1_obs(0, 0))
