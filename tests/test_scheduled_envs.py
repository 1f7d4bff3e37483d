"""Drifting envs with the user's own tasks (ids, validation) and a stream that starts at a given step."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from curiosity_replay.tasks.envs import SCHEDULED_IDS, check_task_value
from curiosity_replay.tasks.scheduled import ExplicitSchedule, ScheduledEnv
from curiosity_replay.tasks.schedules import make_schedule

PENDULUM = "curiosity_replay/Pendulum-prolonged-v0"


def _task_ids_seen(env, steps: int) -> list[int]:
    env.reset(seed=0)
    seen = []
    for _ in range(steps):
        _, _, term, trunc, info = env.step(env.action_space.sample())
        seen.append(info["task_id"])
        if term or trunc:
            env.reset()
    return seen


def test_values_of_ones_own_get_ids_of_their_own():
    env = gym.make(PENDULUM, change_points=(0, 10, 20, 30), values=(1.0, 1.1, 1.0, 1.2), total_steps=40)
    assert _task_ids_seen(env, 40) == [0] * 10 + [1] * 10 + [0] * 10 + [2] * 10
    # ... while a stream of the paper's test values, and every paper schedule, keeps the paper's ids.
    env = gym.make(PENDULUM, change_points=(0, 10), values=(1.8, 1.0), total_steps=20)
    assert _task_ids_seen(env, 20) == [2] * 10 + [0] * 10
    for env_name, setting in SCHEDULED_IDS:
        if env_name == "metaworld":
            continue
        paper = make_schedule(env_name, setting)
        scheduled = ScheduledEnv(env_name, setting)
        steps = np.array(sorted({*paper.change_points, paper.total_steps - 1}))
        assert [scheduled.schedule.task_id(int(t)) for t in steps] == paper.task_ids(steps).tolist()


def test_task_ids_can_be_named_explicitly():
    listed = gym.make(PENDULUM, change_points=(0, 5, 10), values=(1.0, 1.1, 1.0), total_steps=15,
                      task_ids=(4, 7, 4))
    assert _task_ids_seen(listed, 15) == [4] * 5 + [7] * 5 + [4] * 5
    mapped = ExplicitSchedule("pendulum", (0, 5), (1.0, 1.1), 10, task_ids={1.0: 3, 1.1: 0})
    assert (mapped.task_id(0), mapped.task_id(5)) == (3, 0)
    nearest = ExplicitSchedule("pendulum", (0, 5, 9), (1.0, 1.1, 1.7), 10, task_ids="nearest")
    assert mapped.segment_tasks == (3, 0) and nearest.segment_tasks == (0, 0, 2)  # SPEC §2 dd


def test_bad_task_values_fail_when_the_env_is_built():
    with pytest.raises(ValueError, match=r"values\[1\] \(in force from env step 300\): pendulum task value .*"
                                         r"must be a finite number > 0.*got -3\.0.*pass one valid task value"):
        gym.make(PENDULUM, change_points=(0, 300), values=(1.0, -3.0), total_steps=600)
    with pytest.raises(ValueError, match=r"values\[2\].*task index in \{0 \(reach-v3\)"):
        ScheduledEnv("metaworld", "prolonged", change_points=(0, 5, 9), values=(0, 1, 5), total_steps=10)
    with pytest.raises(ValueError, match="hopper task value .*power p"):
        check_task_value("hopper", float("nan"))


def test_bad_task_ids_are_clear_errors():
    with pytest.raises(ValueError, match="task_ids must be a list of 2 entries"):
        ExplicitSchedule("pendulum", (0, 5), (1.0, 1.1), 10, task_ids=(0, 1, 2))
    with pytest.raises(ValueError, match=r"task_ids\[1\] must be an integer >= 0"):
        ExplicitSchedule("pendulum", (0, 5), (1.0, 1.1), 10, task_ids=(0, -1))
    with pytest.raises(ValueError, match=r"values also hold \[1\.1\]; give every value an id"):
        ExplicitSchedule("pendulum", (0, 5), (1.0, 1.1), 10, task_ids={1.0: 0})
    with pytest.raises(ValueError, match="task_ids must be one of 'nearest'"):
        ExplicitSchedule("pendulum", (0, 5), (1.0, 1.1), 10, task_ids="distinct")
    with pytest.raises(ValueError, match="pass it with change_points and values"):
        ScheduledEnv("pendulum", "prolonged", task_ids=(0, 1, 2))


def test_a_stream_can_start_at_a_given_step_and_a_seeded_reset_keeps_it():
    env = gym.make(PENDULUM, change_points=(0, 100), values=(1.0, 1.8), total_steps=200, start_step=150)
    _, info = env.reset(seed=0)
    assert info["schedule_step"] == 150 and info["task_id"] == 2 and env.unwrapped.l == 1.8
    _, _, _, _, info = env.step(env.action_space.sample())
    assert info["schedule_step"] == 151 and info["task_value"] == 1.8
    _, info = env.reset(seed=0)
    assert info["schedule_step"] == 150
    with pytest.raises(ValueError, match="start_step must be an integer >= 0"):
        gym.make(PENDULUM, start_step=-1)


def test_resume_at_moves_the_clock_and_the_task():
    env = gym.make(PENDULUM, change_points=(0, 100), values=(1.0, 1.8), total_steps=200)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.get_wrapper_attr("resume_at")(120)
    assert env.unwrapped.l == 1.8 and env.get_wrapper_attr("schedule_step") == 120
    _, _, _, _, info = env.step(env.action_space.sample())
    assert (info["schedule_step"], info["task_id"]) == (121, 2)
    assert env.reset(seed=3)[1]["schedule_step"] == 120  # SB3's learn after a load makes a seeded reset


def test_float_change_points_and_total_steps_are_refused_not_truncated():
    with pytest.raises(ValueError, match=r"change_points\[1\] must be an integer >= 0; got 400\.9; env steps"):
        gym.make(PENDULUM, change_points=(0, 400.9), values=(1.0, 1.8))
    with pytest.raises(ValueError, match=r"total_steps must be an integer >= 1; got 800\.7"):
        gym.make(PENDULUM, change_points=(0, 400), values=(1.0, 1.8), total_steps=800.7)
    with pytest.raises(ValueError, match=r"change_points\[0\] must be an integer >= 0; got False"):
        ExplicitSchedule("pendulum", (False, 5), (1.0, 1.8), 10)
    with pytest.raises(ValueError, match=r"change_points must be a list; got 400"):
        ExplicitSchedule("pendulum", 400, (1.0,), 10)
    # numpy ints pass, as plain ints.
    from_numpy = ExplicitSchedule("pendulum", np.array([0, 400]), (1.0, 1.8), np.int64(800))
    assert from_numpy.change_points == (0, 400) and from_numpy.total_steps == 800
    assert {type(c) for c in (*from_numpy.change_points, from_numpy.total_steps)} == {int}


@pytest.mark.parametrize("step", [-1, 10, 2.5, True])
def test_explicit_schedule_refuses_steps_outside_it(step):
    # Before, step -1 gave the last segment's value, 10 (= T) and 2.5 an answer as if in range.
    schedule = ExplicitSchedule("pendulum", (0, 5), (1.0, 1.8), 10)
    for query in (schedule.value, schedule.task_id):
        with pytest.raises(ValueError, match=r"step must be an integer in \[0, 9\]; got .*total_steps = 10"):
            query(step)
    assert (schedule.value(np.int64(4)), schedule.value(5), schedule.task_id(9)) == (1.0, 1.8, 2)


@pytest.mark.parametrize("seed", [True, 1.5])
def test_scheduled_reset_refuses_a_bad_seed_before_restarting_the_stream(seed):
    env = ScheduledEnv("pendulum", "prolonged", change_points=(0, 5), values=(1.0, 1.8), total_steps=20)
    env.reset(seed=0)
    for _ in range(7):
        env.step(env.action_space.sample())
    with pytest.raises(ValueError, match=r"reset seed must be an integer >= 0"):
        env.reset(seed=seed)
    assert env.schedule_step == 7 and env.unwrapped.l == 1.8


@pytest.mark.parametrize("env_name", ["pendulum", "metaworld"])
def test_a_new_task_id_with_the_same_value_is_reported_from_its_change_point(env_name):
    """Two tasks of one value (a task the schedule names anew) are two tasks: info["task_id"] follows the
    schedule's id (Meta-World from the episode that starts after the change)."""
    value = 1.0 if env_name == "pendulum" else 0
    env = ScheduledEnv(env_name, "prolonged", change_points=(0, 3), values=(value, value), task_ids=(0, 1),
                       total_steps=10)
    env.reset(seed=0)
    ids = [env.step(env.action_space.sample())[4]["task_id"] for _ in range(6)]
    if env_name == "metaworld":
        env.reset()
        ids.append(env.step(env.action_space.sample())[4]["task_id"])
        assert ids[:3] == [0, 0, 0] and ids[-1] == 1
    else:
        assert ids == [0, 0, 0, 1, 1, 1]
    env.close()
