"""Gymnasium ids of the drifting tasks (envs.SCHEDULED_IDS): registration, schedule clock, check_env."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from curiosity_replay.experiments.config import load_config
from curiosity_replay.tasks.envs import EPISODE_STEPS, GYM_IDS, SCHEDULED_IDS
from curiosity_replay.tasks.scheduled import ScheduledEnv
from curiosity_replay.tasks.schedules import SETTINGS_BY_ENV, make_schedule

README = Path(__file__).resolve().parents[1] / "README.md"
PROLONGED = SCHEDULED_IDS[("pendulum", "prolonged")]
SINE = SCHEDULED_IDS[("pendulum", "sine")]

# Run in a fresh interpreter that never imports curiosity_replay itself: what a user gets after installing.
FRESH = textwrap.dedent("""
    import json, sys
    from importlib.metadata import entry_points
    import gymnasium as gym
    import gymnasium.envs.registration as reg
    ids = json.loads(sys.argv[1])
    found = [ep for ep in entry_points(group="gymnasium.envs") if ep.value.startswith("curiosity_replay.")]
    out = {"entry_points": [ep.value for ep in found], "plugin_loader": hasattr(reg, "load_plugin_envs"),
           "imported_before_make": "curiosity_replay" in sys.modules}
    if not found:
        print(json.dumps(out))
        sys.exit(0)
    if out["plugin_loader"]:
        # Gymnasium < 1.0 ran the plugins at `import gymnasium`: the bare id works as it is.
        envs = [gym.make(i) for i in ids]
    else:
        # Gymnasium >= 1.0 has no plugin loader: its own "module:id" form imports the package, which registers.
        envs = [gym.make("curiosity_replay:" + ids[0])]
        # ... and the installed entry point is what a plugin loader would call.
        found[0].load()()
        envs += [gym.make(i) for i in ids[1:]]
    infos = [e.reset(seed=0)[1] for e in envs]
    out["task_ids"] = [int(i["task_id"]) for i in infos]
    out["types"] = sorted({type(e).__name__ for e in envs})
    print(json.dumps(out))
""")


def test_every_paper_pair_has_an_id():
    pairs = {(env, setting) for env, settings in SETTINGS_BY_ENV.items() for setting in settings}
    assert set(SCHEDULED_IDS) == pairs
    assert SCHEDULED_IDS[("pendulum", "prolonged")] == "curiosity_replay/Pendulum-prolonged-v0"
    assert all(i in gym.registry for i in SCHEDULED_IDS.values())


def test_make_works_in_a_fresh_interpreter_from_the_installed_entry_point():
    pairs = [pair for pair in SCHEDULED_IDS if pair[0] != "metaworld"]
    ids = [SCHEDULED_IDS[p] for p in pairs]
    proc = subprocess.run([sys.executable, "-c", FRESH, json.dumps(ids)], capture_output=True, text=True,
                          timeout=300, cwd="/")  # "/": the checkout is not on sys.path, only the installed package
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["entry_points"] == ["curiosity_replay.tasks.envs:register_envs"], (
        "the package's gymnasium.envs entry point is not installed: reinstall it (pip install --no-deps "
        f"--no-build-isolation -e .); found {out['entry_points']}")
    assert not out["imported_before_make"]
    assert out["types"] == ["ScheduledEnv"]
    assert out["task_ids"] == [make_schedule(env, setting).task_id(0) for env, setting in pairs]


# What the README says of the id forms on the pinned Gymnasium, checked in an interpreter that imports nothing
# of this package: the "curiosity_replay:" form works, the bare id is Gymnasium's own namespace error.
FORMS = textwrap.dedent("""
    import json, sys
    import gymnasium as gym
    out = {}
    for gym_id in sys.argv[1:]:
        try:
            env = gym.make(gym_id)
            out[gym_id] = ["ok", type(env).__name__]
        except Exception as err:
            out[gym_id] = [type(err).__name__, str(err)]
    print(json.dumps(out))
""")


def test_which_id_forms_work_in_a_fresh_interpreter_as_the_readme_says():
    bare = SCHEDULED_IDS[("pendulum", "prolonged")]
    prefixed = "curiosity_replay:" + bare
    proc = subprocess.run([sys.executable, "-c", FORMS, bare, prefixed], capture_output=True, text=True, timeout=300,
                          cwd="/")
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out[prefixed] == ["ok", "ScheduledEnv"]
    if hasattr(gym.envs.registration, "load_plugin_envs"):  # Gymnasium < 1.0 loads the entry point itself
        assert out[bare] == ["ok", "ScheduledEnv"]
    else:
        assert out[bare][0] == "NamespaceNotFound" and "Namespace curiosity_replay not found" in out[bare][1]
        assert "Namespace curiosity_replay not found" in README.read_text()

# check_env advises checking env.unwrapped; the ids are wrappers by design (the schedule lives in them).
@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
@pytest.mark.parametrize("gym_id", [i for (env, _), i in SCHEDULED_IDS.items() if env != "metaworld"])
def test_check_env_passes(gym_id):
    check_env(gym.make(gym_id, seed=0), skip_render_check=True)


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
def test_check_env_passes_metaworld():
    # Meta-World builds take seconds; a short explicit schedule keeps the check bounded.
    env = gym.make(SCHEDULED_IDS[("metaworld", "prolonged")], seed=0, change_points=(0, 500), values=(0, 1),
                   total_steps=1000)
    check_env(env, skip_render_check=True)


def test_schedule_advances_with_env_steps_across_episodes():
    env = gym.make("curiosity_replay/Pendulum-prolonged-v0", change_points=(0, 300, 500), values=(1.0, 1.4, 1.8),
                   total_steps=600)
    _, info = env.reset(seed=1)
    seen = []
    for _ in range(700):
        _, _, term, trunc, info = env.step(env.action_space.sample())
        seen.append((info["schedule_step"], info["task_id"], info["task_value"], env.unwrapped.l))
        if term or trunc:
            env.reset()  # no seed: the stream goes on
    steps, tasks, values, lengths = map(np.array, zip(*seen))
    assert steps.tolist() == list(range(1, 701))
    # info of step t reports the task the step was taken in (value for t applied before step t, SPEC §3.0)
    assert tasks[:300].tolist() == [0] * 300 and tasks[300:500].tolist() == [1] * 200 and set(tasks[500:]) == {2}
    np.testing.assert_array_equal(values, lengths)
    _, info = env.reset(seed=1)
    assert info["schedule_step"] == 0 and info["task_id"] == 0  # a seeded reset starts the stream again


def test_default_is_the_paper_schedule_and_profiles_scale_it():
    inner = gym.make("curiosity_replay/Hopper-frequent-v0")
    assert isinstance(inner, ScheduledEnv)
    assert inner.schedule.change_points == make_schedule("hopper", "frequent").change_points
    smoke = gym.make("curiosity_replay/Pendulum-prolonged-v0", profile="smoke")
    assert smoke.schedule.change_points == (0, 160, 960) and smoke.schedule.total_steps == 1200
    scaled = gym.make("curiosity_replay/Pendulum-prolonged-v0", time_scale=0.1)
    assert scaled.schedule.change_points == (0, 2000, 12000)


def test_sine_values_follow_the_schedule():
    env = gym.make("curiosity_replay/Pendulum-sine-v0", time_scale=0.01)
    sched = env.schedule
    env.reset(seed=0)
    for t in range(50):
        _, _, _, _, info = env.step(env.action_space.sample())
        assert info["task_value"] == sched.value(t) and info["task_id"] == sched.task_id(t)


def test_bad_schedule_arguments_are_clear_errors():
    with pytest.raises(ValueError, match="at most one of profile, time_scale, change_points"):
        ScheduledEnv("pendulum", "prolonged", profile="smoke", time_scale=0.5)
    with pytest.raises(ValueError, match="no drifting task for env='walker2d', setting='sine'"):
        ScheduledEnv("walker2d", "sine")
    with pytest.raises(ValueError, match="strictly increasing env steps starting at 0"):
        ScheduledEnv("pendulum", "prolonged", change_points=(10, 5), values=(1.0, 1.4))
    with pytest.raises(ValueError, match="change_points and values go together"):
        ScheduledEnv("pendulum", "prolonged", change_points=(0, 5))


def _shape(schedule) -> tuple:
    """What tells two paper schedules apart: (variant, change points, values, T)."""
    return schedule.variant, schedule.change_points, schedule.values, schedule.total_steps


def test_schedule_variant_and_sine_freq_reach_the_profile_schedule():
    # With profile=, they override the profile's values: the quick profile's stationary control of claim (g).
    stationary = gym.make(PROLONGED, profile="quick", schedule_variant="stationary").get_wrapper_attr("schedule")
    want = load_config("pendulum", "prolonged", "quick", {"schedule_variant": "stationary"}).schedule
    assert _shape(stationary) == _shape(want) and stationary.values == (1.0,)
    sine = gym.make(SINE, profile="quick", sine_freq=123.0).get_wrapper_attr("schedule")
    assert sine.sine_freq == 123.0 and sine.total_steps == load_config("pendulum", "sine", "quick").schedule.total_steps
    # Not given: the same schedules as before, the paper's and the profile's.
    assert _shape(gym.make(PROLONGED).get_wrapper_attr("schedule")) == _shape(make_schedule("pendulum", "prolonged"))
    quick = gym.make(PROLONGED, profile="quick").get_wrapper_attr("schedule")
    assert _shape(quick) == _shape(load_config("pendulum", "prolonged", "quick").schedule)
    assert gym.make(SINE, profile="quick").get_wrapper_attr("schedule").sine_freq == 1e-4
    shifted = gym.make(PROLONGED, schedule_variant="shifted", time_scale=0.5).get_wrapper_attr("schedule")
    assert _shape(shifted) == _shape(make_schedule("pendulum", "prolonged", schedule_variant="shifted",
                                                   time_scale=0.5))


def test_schedule_variant_and_sine_freq_fail_where_they_cannot_apply():
    with pytest.raises(ValueError, match=r"schedule_variant / sine_freq shape the paper's schedule; an explicit "
                                         r"schedule \(change_points, values\) has neither: drop them "
                                         r"\(got schedule_variant='bogus', sine_freq=0\.001\)"):
        gym.make(SINE, change_points=(0, 400), values=(1.0, 1.8), sine_freq=1e-3, schedule_variant="bogus")
    with pytest.raises(ValueError, match=r"drop them \(got schedule_variant='stationary'\)"):
        gym.make(PROLONGED, change_points=(0, 400), values=(1.0, 1.8), schedule_variant="stationary")
    with pytest.raises(ValueError, match="schedule_variant must be one of 'table4'.*got 'bogus'"):
        gym.make(PROLONGED, profile="quick", schedule_variant="bogus")
    with pytest.raises(ValueError, match="sine_freq applies to the sine setting only"):
        gym.make(PROLONGED, profile="quick", sine_freq=1e-3)
    with pytest.raises(ValueError, match=r"sine_freq must be a finite real number > 0.*got -1\.0"):
        gym.make(SINE, profile="quick", sine_freq=-1.0)


def _episode_length(env) -> int:
    env.reset(seed=0)
    for n in range(1, 10_000):
        *_, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            return n
    raise AssertionError("the episode never ended")


def test_max_episode_steps_can_only_shorten_episodes_as_the_readme_says():
    fixed = EPISODE_STEPS["pendulum"]
    for gym_id in (GYM_IDS["pendulum"], PROLONGED):
        assert _episode_length(gym.make(gym_id, max_episode_steps=50)) == 50
        longer = gym.make(gym_id, max_episode_steps=fixed + 300)
        # Gymnasium's TimeLimit sits outside the env's own: the spec says 500, the episode still ends at 200.
        assert _episode_length(longer) == fixed == 200 and longer.spec.max_episode_steps == fixed + 300
    text = " ".join(README.read_text().split())
    assert "Episodes have the paper's fixed lengths: Pendulum 200 steps, Hopper and Walker2d 1000, Meta-World 500. " \
           "`gym.make(..., max_episode_steps=N)` can only shorten them." in text
    assert EPISODE_STEPS == {"pendulum": 200, "hopper": 1000, "walker2d": 1000, "metaworld": 500}
