"""Tests of the non-stationary environments (SPEC §2 h-j, §4.1-4.3, §3.12).

Physics is checked against closed forms (Pendulum-v1's θ̈ and small-oscillation period; MuJoCo motor
torque = gear × clip(ctrl, −1, 1)) with expected gears written out from SPEC §4.2's table, not computed
by the code under test.
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Iterator

import gymnasium as gym
import numpy as np
import pytest

from curiosity_replay.tasks import envs as E
from curiosity_replay.tasks.envs import (
    ENV_NAMES,
    EPISODE_STEPS,
    GYM_IDS,
    METAWORLD_TASKS,
    TEST_VALUES,
    NonStationaryEnv,
    gear_coefficients,
    make_env,
)

G, M, DT = 10.0, 1.0, 0.05  # Pendulum-v1 constants (SPEC §4.1)


def test_constants() -> None:
    assert ENV_NAMES == ("pendulum", "hopper", "walker2d", "metaworld")
    assert TEST_VALUES == {
        "pendulum": (1.0, 1.4, 1.8),
        "hopper": (0.75, 4.75, 8.75),
        "walker2d": (1.4, 7.4, 13.4),
        "metaworld": (0, 1, 2),
    }
    assert EPISODE_STEPS == {"pendulum": 200, "hopper": 1000, "walker2d": 1000, "metaworld": 500}
    assert METAWORLD_TASKS == ("reach-v3", "button-press-topdown-v3", "push-v3")
    assert set(GYM_IDS) == set(ENV_NAMES)


# ---------------------------------------------------------------------------------------------- Pendulum


def _pendulum_thdot_after(env: NonStationaryEnv, th: float, u: float) -> float:
    """θ̇ after one step from state (θ, θ̇ = 0) with torque u."""
    env.unwrapped.state = np.array([th, 0.0])
    env.step(np.array([u], dtype=np.float32))
    return float(env.unwrapped.state[1])


@pytest.mark.parametrize("length", [1.0, 1.4, 1.8, 0.5])
def test_pendulum_angular_acceleration_follows_length(length: float) -> None:
    env = make_env("pendulum", length, seed=0)
    env.reset()
    assert env.unwrapped.l == length
    th, u = 0.7, 0.8
    expected = (3 * G / (2 * length) * math.sin(th) + 3.0 / (M * length**2) * u) * DT
    assert _pendulum_thdot_after(env, th, u) == pytest.approx(expected, rel=1e-6)
    # With the default length this would be a different number: the change is measurable.
    default = (3 * G / 2 * math.sin(th) + 3.0 * u) * DT
    if length != 1.0:
        assert abs(expected - default) > 0.05


def _small_oscillation_period(length: float) -> float:
    """Period (s) of the zero-torque swing about the hanging position θ = π, from 200 simulated steps."""
    env = make_env("pendulum", length, seed=0)
    env.reset()
    env.unwrapped.state = np.array([math.pi + 0.05, 0.0])
    phase = [float(env.unwrapped.state[0]) - math.pi]
    for _ in range(EPISODE_STEPS["pendulum"]):
        env.step(np.zeros(1, dtype=np.float32))
        phase.append(float(env.unwrapped.state[0]) - math.pi)
    x = np.array(phase)
    up = np.nonzero((x[:-1] < 0) & (x[1:] >= 0))[0]  # upward zero crossings, interpolated
    t = (up + x[up] / (x[up] - x[up + 1])) * DT
    assert len(t) >= 3
    return float(np.mean(np.diff(t)))


def test_pendulum_small_oscillation_period_grows_as_sqrt_length() -> None:
    periods = {length: _small_oscillation_period(length) for length in TEST_VALUES["pendulum"]}
    for length, period in periods.items():
        # θ̈ = 3g/(2l)·sin θ about θ = π gives T = 2π·sqrt(2l / (3g)); semi-implicit Euler is within 1 %.
        assert period == pytest.approx(2 * math.pi * math.sqrt(2 * length / (3 * G)), rel=0.02)
    assert periods[1.8] / periods[1.0] == pytest.approx(math.sqrt(1.8), rel=0.02)
    assert periods[1.0] < periods[1.4] < periods[1.8]


def test_pendulum_length_persists_across_reset_and_applies_mid_episode() -> None:
    env = make_env("pendulum", 1.0, seed=1)
    env.reset()
    env.step(np.zeros(1, dtype=np.float32))
    env.set_task(1.8)  # in place, mid-episode (SPEC §2 h)
    assert env.unwrapped.l == 1.8 and env.task_value == 1.8 and env.task_id == 2
    th = 1.1
    expected = 3 * G / (2 * 1.8) * math.sin(th) * DT
    assert _pendulum_thdot_after(env, th, 0.0) == pytest.approx(expected, rel=1e-6)
    for _ in range(3):
        _, info = env.reset()
        assert env.unwrapped.l == 1.8 and info["task_value"] == 1.8 and info["task_id"] == 2
        assert _pendulum_thdot_after(env, th, 0.0) == pytest.approx(expected, rel=1e-6)


# ----------------------------------------------------------------------------------- Hopper, Walker2d

# SPEC §4.2's table, written out: the expected gear of each actuated joint per test power.
EXPECTED_GEARS = {
    ("hopper", 0.75): {"thigh_joint": 75, "leg_joint": 75, "foot_joint": 75},
    ("hopper", 4.75): {"thigh_joint": 475, "leg_joint": 475, "foot_joint": 475},
    ("hopper", 8.75): {"thigh_joint": 875, "leg_joint": 875, "foot_joint": 875},
    **{
        ("walker2d", p): {
            "thigh_joint": hip,
            "leg_joint": hip,
            "foot_joint": foot,
            "thigh_left_joint": hip,
            "leg_left_joint": hip,
            "foot_left_joint": foot,
        }
        for p, hip, foot in [(1.4, 140, 42), (7.4, 740, 222), (13.4, 1340, 402)]
    },
}


@pytest.fixture(scope="module")
def locomotion() -> Iterator[dict[str, NonStationaryEnv]]:
    built = {name: make_env(name, TEST_VALUES[name][0], seed=0) for name in ("hopper", "walker2d")}
    yield built
    for env in built.values():
        env.close()


def _joint_torques(env: NonStationaryEnv, action: np.ndarray) -> dict[str, float]:
    """Generalised actuator force on each actuated joint's dof after one step with ``action``."""
    env.step(action)
    model, data = env.unwrapped.model, env.unwrapped.data
    out = {}
    for j in range(model.nu):
        joint = model.joint(int(model.actuator_trnid[j, 0]))
        out[joint.name] = float(data.qfrc_actuator[int(model.jnt_dofadr[joint.id])])
    return out


def _gear_by_joint(env: NonStationaryEnv) -> dict[str, float]:
    model = env.unwrapped.model
    return {
        model.joint(int(model.actuator_trnid[j, 0])).name: float(model.actuator_gear[j, 0])
        for j in range(model.nu)
    }


@pytest.mark.parametrize(("name", "power"), sorted(EXPECTED_GEARS))
def test_gears_land_on_the_right_joints(locomotion: dict, name: str, power: float) -> None:
    env = locomotion[name]
    env.set_task(power)
    assert _gear_by_joint(env) == pytest.approx(EXPECTED_GEARS[(name, power)])
    assert env.gears == pytest.approx(EXPECTED_GEARS[(name, power)])
    # Only the first gear column is the motor's; the rest stay zero.
    assert np.all(env.unwrapped.model.actuator_gear[:, 1:] == 0)


@pytest.mark.parametrize("name", ["hopper", "walker2d"])
def test_joint_torque_for_a_fixed_action_scales_with_power(locomotion: dict, name: str) -> None:
    env = locomotion[name]
    nu = env.action_space.shape[0]
    # One component beyond the ±1 range checks the clip(a, −1, 1) of SPEC §4.2.
    action = np.array([0.5, -0.25, 1.7, -0.8, 0.3, -2.0][:nu], dtype=np.float32)
    joints = [
        env.unwrapped.model.joint(int(env.unwrapped.model.actuator_trnid[j, 0])).name for j in range(nu)
    ]
    torques = {}
    for power in TEST_VALUES[name]:
        env.set_task(power)
        env.reset(seed=0)
        torques[power] = _joint_torques(env, action)
        expected = {
            jn: EXPECTED_GEARS[(name, power)][jn] * float(np.clip(a, -1, 1)) for jn, a in zip(joints, action)
        }
        assert torques[power] == pytest.approx(expected, rel=1e-6)
    lo, hi = TEST_VALUES[name][0], TEST_VALUES[name][2]
    for jn in joints:
        assert torques[hi][jn] / torques[lo][jn] == pytest.approx(hi / lo, rel=1e-6)


@pytest.mark.parametrize("name", ["hopper", "walker2d"])
def test_power_persists_across_reset_and_applies_mid_episode(locomotion: dict, name: str) -> None:
    env = locomotion[name]
    lo, mid, hi = TEST_VALUES[name]
    env.set_task(lo)
    env.reset(seed=1)
    nu = env.action_space.shape[0]
    action = np.full(nu, 0.5, dtype=np.float32)
    env.step(action)
    env.set_task(hi, task_id=5)  # in place, mid-episode (SPEC §2 h)
    _, _, _, _, info = env.step(action)
    assert info["task_value"] == hi and info["task_id"] == 5
    thigh_dof = int(env.unwrapped.model.jnt_dofadr[env.unwrapped.model.joint("thigh_joint").id])
    assert env.unwrapped.data.qfrc_actuator[thigh_dof] == pytest.approx(
        EXPECTED_GEARS[(name, hi)]["thigh_joint"] * 0.5
    )
    for _ in range(2):
        _, info = env.reset()
        assert info["task_value"] == hi and info["task_id"] == 5
        assert env.gears == pytest.approx(EXPECTED_GEARS[(name, hi)])
        torques = _joint_torques(env, action)
        assert torques["thigh_joint"] == pytest.approx(EXPECTED_GEARS[(name, hi)]["thigh_joint"] * 0.5)
    env.set_task(mid)
    assert env.task_id == 1


def test_gear_coefficients_follow_the_joint_not_the_actuator_position() -> None:
    env = gym.make("Walker2d-v5")
    model = env.unwrapped.model
    before = gear_coefficients(model, "walker2d")
    assert before.tolist() == [100, 100, 30, 100, 100, 30]
    # Swap the joints driven by actuators 2 (foot) and 3 (left thigh): the coefficients must follow.
    model.actuator_trnid[[2, 3], 0] = model.actuator_trnid[[3, 2], 0]
    assert gear_coefficients(model, "walker2d").tolist() == [100, 100, 100, 30, 100, 30]
    # An actuator on an unexpected joint (rootz) is refused rather than silently left at its gear.
    model.actuator_trnid[0, 0] = model.joint("rootz").id
    with pytest.raises(RuntimeError, match="actuated joints"):
        gear_coefficients(model, "walker2d")
    env.close()


def test_hopper_terminates_and_refuses_to_step_past_the_end() -> None:
    env = make_env("hopper", 8.75, seed=3)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(env.action_space.sample())
    env.reset()
    for step in range(1, EPISODE_STEPS["hopper"] + 1):  # noqa: B007 (read after the loop)
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            break
    assert terminated and step < 200  # random actions at high power fall within tens of steps (SPEC §4.2)
    with pytest.raises(RuntimeError, match="terminated"):
        env.step(env.action_space.sample())
    env.reset()
    env.step(env.action_space.sample())


def test_pendulum_truncates_at_200_and_refuses_to_step_past_it() -> None:
    env = make_env("pendulum", 1.4, seed=0)
    env.reset()
    for step in range(1, 201):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not terminated
        assert truncated == (step == 200)
    with pytest.raises(RuntimeError, match="truncated at step 200"):
        env.step(env.action_space.sample())


@pytest.mark.parametrize("name", ["pendulum", "hopper", "walker2d"])
def test_seed_at_construction_makes_first_reset_and_actions_reproducible(name: str) -> None:
    a, b, c = (make_env(name, TEST_VALUES[name][1], seed=s) for s in (7, 7, 8))
    oa, ob, oc = a.reset()[0], b.reset()[0], c.reset()[0]
    np.testing.assert_array_equal(oa, ob)
    assert not np.array_equal(oa, oc)
    np.testing.assert_array_equal(a.action_space.sample(), b.action_space.sample())
    # An explicit reset seed wins over the construction seed.
    np.testing.assert_array_equal(a.reset(seed=8)[0], oc)


def test_rng_states_restore_the_start_state_stream() -> None:
    a, b = make_env("hopper", 1.0, seed=3), make_env("hopper", 1.0, seed=4)
    a.reset()
    states = a.rng_states()
    assert list(states) == ["env"]
    b.reset()  # the first reset seeds from the construction seed; a resume restores the state after it
    b.set_rng_states(states)
    np.testing.assert_array_equal(a.reset()[0], b.reset()[0])
    with pytest.raises(ValueError, match="one random state, 'env'; got 'task0'"):
        b.set_rng_states({"task0": states["env"]})
    with pytest.raises(ValueError, match="does not fit"):
        b.set_rng_states({"env": {"bit_generator": "PCG64"}})


# ----------------------------------------------------------------------------------------- Meta-World

CLASS_OF_TASK = {0: "SawyerReachEnvV3", 1: "SawyerButtonPressTopdownEnvV3", 2: "SawyerPushEnvV3"}


@pytest.mark.parametrize("task", [0, 1, 2])
def test_metaworld_each_task_constructs(task: int) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the wrapper's own env checker is off: no Meta-World warnings
        env = make_env("metaworld", task, seed=task)
        obs, info = env.reset()
    assert type(env.unwrapped).__name__ == CLASS_OF_TASK[task]
    assert env.task_name == METAWORLD_TASKS[task]
    assert obs.shape == (39,) and env.observation_space.shape == (39,)
    assert env.action_space.shape == (4,)
    assert env.action_space.low.tolist() == [-1] * 4 and env.action_space.high.tolist() == [1] * 4
    assert env.observation_space.contains(obs)
    assert np.any(obs[36:39] != 0)  # MT1 observes the goal
    assert info["task_id"] == task and info["task_value"] == task
    env.close()


def test_metaworld_episode_truncates_at_500_and_never_passes_it() -> None:
    env = make_env("metaworld", 0, seed=0)
    env.reset()
    rewards = []
    for step in range(1, 501):
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        rewards.append(reward)
        assert not terminated  # terminate-on-success is off (SPEC §4.3)
        assert truncated == (step == 500)
        assert "success" in info and info["task_id"] == 0
    assert env.elapsed_steps == 500
    assert 0.0 <= min(rewards) and max(rewards) <= 10.0
    with pytest.raises(RuntimeError, match="truncated at step 500"):
        env.step(env.action_space.sample())
    env.reset()
    _, _, _, truncated, _ = env.step(env.action_space.sample())
    assert not truncated and env.elapsed_steps == 1
    env.close()


def test_metaworld_task_switch_takes_effect_at_the_next_reset() -> None:
    env = make_env("metaworld", 0, seed=0)
    env.reset()
    reach = env.unwrapped
    env.step(env.action_space.sample())
    env.set_task(1, task_id=7)
    assert env.task_value == 0 and env.task_id == 0 and env.pending_task == (1, 7)
    _, _, _, _, info = env.step(env.action_space.sample())  # the running episode stays on reach
    assert info["task_id"] == 0 and info["task_value"] == 0 and env.unwrapped is reach
    _, info = env.reset()
    assert info["task_id"] == 7 and info["task_value"] == 1 and env.task_value == 1
    assert type(env.unwrapped).__name__ == CLASS_OF_TASK[1]
    _, _, _, _, info = env.step(env.action_space.sample())
    assert info["task_id"] == 7
    # The change persists across resets; switching back reuses the same reach env (its RNG continues).
    _, info = env.reset()
    assert info["task_id"] == 7
    env.set_task(0)
    env.reset()
    assert env.unwrapped is reach and env.task_id == 0
    # A scheduled switch back to the running task cancels the pending one.
    env.set_task(2)
    env.set_task(0)
    env.reset()
    assert env.unwrapped is reach
    env.close()


def test_metaworld_rng_states_hold_every_task_env_and_restore_its_variations() -> None:
    """Meta-World draws each episode's goal and object variation from the task env's generator (it ignores
    reset(seed=...)): restoring the states of every task env built so far continues each stream."""
    a = make_env("metaworld", 0, seed=5)
    a.reset()
    a.set_task(2)
    a.reset()
    states = a.rng_states()
    assert sorted(states) == ["task0", "task2"]
    b = make_env("metaworld", 2, seed=5)  # the same 50 variations per task, drawn from further on
    for _ in range(3):
        b.reset()
    b.set_rng_states(states)  # builds b's reach env, which a holds
    for _ in range(3):
        np.testing.assert_array_equal(a.reset()[0], b.reset()[0])
    a.set_task(0), b.set_task(0)
    np.testing.assert_array_equal(a.reset()[0], b.reset()[0])
    with pytest.raises(ValueError, match="named task0, task1, task2; got 'env'"):
        b.set_rng_states({"env": states["task0"]})
    for env in (a, b):
        env.close()


def test_metaworld_is_seeded_through_make() -> None:
    a, b, c = (make_env("metaworld", 2, seed=s) for s in (11, 11, 12))
    first = [env.reset()[0] for env in (a, b, c)]
    np.testing.assert_array_equal(first[0], first[1])
    assert not np.array_equal(first[0], first[2])
    # reset(seed=...) is ignored by Meta-World (SPEC §3.12): the streams stay in step.
    np.testing.assert_array_equal(a.reset(seed=999)[0], b.reset()[0])
    # The wrapper's action space keeps its seeded stream across a task switch.
    ref = gym.spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
    ref.seed(11)
    a2 = make_env("metaworld", 0, seed=11)
    s1 = a2.action_space.sample()
    a2.set_task(1)
    a2.reset()
    np.testing.assert_array_equal(
        np.stack([s1, a2.action_space.sample()]), np.stack([ref.sample(), ref.sample()])
    )
    for env in (a, b, c, a2):
        env.close()


# --------------------------------------------------------------------------------- common interface


@pytest.mark.parametrize("name", ENV_NAMES)
def test_info_carries_task_labels_on_reset_and_step(name: str) -> None:
    value = TEST_VALUES[name][2]
    env = make_env(name, value, seed=0)
    _, info = env.reset()
    assert (info["task_id"], info["task_value"]) == (2, value)
    _, _, _, _, info = env.step(env.action_space.sample())
    assert (info["task_id"], info["task_value"]) == (2, value)
    if name != "metaworld":
        env.set_task(TEST_VALUES[name][0] * 1.1)  # not a test value: id −1 unless the caller says
        _, _, _, _, info = env.step(env.action_space.sample())
        assert info["task_id"] == -1 and info["task_value"] == pytest.approx(TEST_VALUES[name][0] * 1.1)
        env.set_task(TEST_VALUES[name][0] * 1.1, task_id=4)
        _, _, _, _, info = env.step(env.action_space.sample())
        assert info["task_id"] == 4
    env.close()


@pytest.mark.parametrize("name", ENV_NAMES)
def test_registered_gymnasium_ids(name: str) -> None:
    value = TEST_VALUES[name][1]
    env = gym.make(GYM_IDS[name], task_value=value, seed=0)
    assert isinstance(env, NonStationaryEnv) and env.name == name
    assert env.task_value == value and env.task_id == 1
    _, info = env.reset()
    assert info["task_value"] == value
    assert env.spec.id == GYM_IDS[name] and env.spec.kwargs["task_value"] == value
    env.close()


def test_gymnasium_make_rebuilds_from_spec_and_defaults() -> None:
    env = make_env("pendulum", 1.8, seed=3, task_id=9)
    again = gym.make(env.spec)
    assert isinstance(again, E.NonStationaryPendulum) and again.task_value == 1.8 and again.task_id == 9
    np.testing.assert_array_equal(env.reset()[0], again.reset()[0])
    default = gym.make(GYM_IDS["hopper"])
    assert default.task_value == TEST_VALUES["hopper"][0]


def test_unknown_name_raises_with_allowed_names() -> None:
    with pytest.raises(ValueError, match="name must be one of 'pendulum', 'hopper', 'walker2d', 'metaworld'"):
        make_env("cartpole", 1.0)


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("pendulum", 0.0),
        ("pendulum", -1.0),
        ("pendulum", float("nan")),
        ("pendulum", float("inf")),
        ("pendulum", "1.0"),
        ("hopper", 0),
        ("walker2d", -7.4),
        ("hopper", True),
    ],
)
def test_bad_length_or_power_raises(name: str, value: object) -> None:
    allowed = re.escape(str(TEST_VALUES[name]))
    with pytest.raises(ValueError, match=f"{name} task value .*test values are {allowed}"):
        make_env(name, value)


@pytest.mark.parametrize("value", [3, -1, 1.5, True, "reach-v3"])
def test_bad_metaworld_index_raises_with_allowed_tasks(value: object) -> None:
    with pytest.raises(ValueError, match=r"0 \(reach-v3\), 1 \(button-press-topdown-v3\), 2 \(push-v3\)"):
        make_env("metaworld", value)


def test_bad_set_task_arguments_raise_and_leave_the_task_unchanged() -> None:
    env = make_env("pendulum", 1.4)
    with pytest.raises(ValueError, match="must be a finite number > 0"):
        env.set_task(-0.5)
    with pytest.raises(ValueError, match="task_id"):
        env.set_task(1.0, task_id=-2)
    with pytest.raises(ValueError, match="task_id"):
        env.set_task(1.0, task_id=1.0)  # type: ignore[arg-type]
    assert env.task_value == 1.4 and env.unwrapped.l == 1.4 and env.task_id == 1
    with pytest.raises(ValueError, match="seed"):
        make_env("pendulum", 1.0, seed=-1)


@pytest.mark.parametrize("seed", [True, 1.5, -1, "1"])
def test_bad_reset_seed_is_refused_and_changes_nothing(seed: object) -> None:
    # Gymnasium took True as seed 1; a drifting Meta-World id reseeded its streams with int(1.5) = 1.
    env, ref = make_env("pendulum", 1.4, seed=0), make_env("pendulum", 1.4, seed=0)
    with pytest.raises(ValueError, match=r"reset seed must be an integer >= 0; got .*or None to continue"):
        env.reset(seed=seed)  # type: ignore[arg-type]
    np.testing.assert_array_equal(env.reset()[0], ref.reset()[0])  # the construction seed still applies


def test_numpy_int_reset_seed_is_the_same_seed() -> None:
    env = make_env("pendulum", 1.4)
    np.testing.assert_array_equal(env.reset(seed=np.int64(7))[0], env.reset(seed=7)[0])


@pytest.mark.parametrize("action", [np.zeros(3), np.zeros((1, 1)), np.float32(0.5), [0.5, 0.1]])
def test_pendulum_refuses_an_action_of_another_shape(action: object) -> None:
    # Pendulum-v1 used the first entry of a longer action, and broadcast a (1, 1) one into a (3, 1) state.
    env, ref = make_env("pendulum", 1.4, seed=0), make_env("pendulum", 1.4, seed=0)
    env.reset(), ref.reset()
    with pytest.raises(ValueError, match=r"pendulum: action must have the action space's shape \(1,\); got shape"):
        env.step(action)
    assert env.elapsed_steps == 0
    same = np.array([0.3], np.float32)
    for got, want in zip(env.step(same), ref.step(same)):
        np.testing.assert_array_equal(got, want)
    env.step([0.3])  # a list of the right shape is an action as before
