"""Non-stationary Gymnasium environments: Pendulum length, Hopper/Walker2d power, Meta-World task.

The task stream of Pathmanathan, Díaz-Rodríguez, Del Ser (2023) changes one parameter of an
environment (paper §3.2, §4.1): the pendulum length l, the "power" p of the Roboschool Hopper/Walker2D
robots, or the Meta-World task. This module provides that stream on Gymnasium and MuJoCo (SPEC §2 h-j,
§4.1-4.3):

* ``pendulum``: ``Pendulum-v1`` with ``env.unwrapped.l = l`` (SPEC §4.1). The length enters both the
  gravity term 3g/(2l)·sin θ and the inertia term 3/(m l²)·u.
* ``hopper`` / ``walker2d``: ``Hopper-v5`` / ``Walker2d-v5`` with the torque-equivalent gear of the
  PyBullet robots (SPEC §2 i, §4.2): gear = 100·p on every Hopper joint and on the Walker hips (thigh
  joints) and knees (leg joints), 30·p on the Walker feet. Actuators are identified by the joint they
  drive (``model.joint(int(model.actuator_trnid[j, 0])).name``), never by position.
* ``metaworld``: task index 0 / 1 / 2 into :data:`METAWORLD_TASKS` (reach-v3, button-press-topdown-v3,
  push-v3; SPEC §2 j, §4.3). One underlying ``gymnasium.make("Meta-World/MT1", env_name=..., seed=...)``
  env per task, built on first use; a task change takes effect at the next ``reset()`` (SPEC §2 h).

Every environment is a :class:`NonStationaryEnv` (a ``gymnasium.Wrapper``) with the same face:
``set_task(value, task_id=...)``, ``task_value``, ``task_id`` and, in the ``info`` of every ``reset`` and
``step``, the hidden ground truth ``info["task_id"]`` and ``info["task_value"]`` (SPEC §2 t; learners
must not read them). A change persists across ``reset()``. :func:`make_env` builds one by name, and
importing this module registers the Gymnasium ids of :data:`GYM_IDS`, e.g.
``gymnasium.make("curiosity_replay/NonStationaryPendulum-v0", task_value=1.4)``.

Episodes follow Gymnasium semantics (SPEC §2 g): Pendulum is never terminal and truncates at 200 steps,
Hopper/Walker2d terminate when unhealthy and truncate at 1000, Meta-World truncates at 500 and never
terminates (terminate-on-success stays off). Stepping an episode that has ended (terminated or
truncated) without a ``reset()`` raises :class:`RuntimeError` for every family: Meta-World itself refuses
to step past truncation (SPEC §4.3 "always reset after truncation"), and for the MuJoCo robots it would
silently simulate a fallen body.

Seeding (SPEC §3.12): ``seed`` given at construction seeds the action space and, for Pendulum and the
MuJoCo robots, is used by the first ``reset()`` that is not given a seed of its own. Meta-World ignores
``reset(seed=...)``, so it is seeded only at construction, through ``gymnasium.make(..., seed=...)``:
task k's env gets a seed derived from ``seed`` and k (:func:`metaworld_task_seed`).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import EnvSpec

from curiosity_replay.extras import explain, missing_extra
from curiosity_replay.tasks.schedules import (
    ENVS,
    EPISODE_STEPS,
    METAWORLD_TASKS,
    SETTINGS_BY_ENV,
    TEST_VALUES,
)
from curiosity_replay.validation import check_choice, check_int, check_real, fail

__all__ = [
    "ENV_NAMES",
    "EPISODE_STEPS",
    "GEAR_COEFFICIENTS",
    "GYM_IDS",
    "METAWORLD_TASKS",
    "TEST_VALUES",
    "NonStationaryEnv",
    "NonStationaryHopper",
    "NonStationaryLocomotion",
    "NonStationaryMetaWorld",
    "NonStationaryPendulum",
    "NonStationaryWalker2d",
    "SCHEDULED_IDS",
    "TEST_VALUE_RTOL",
    "check_env_name",
    "check_reset_seed",
    "check_task_value",
    "gear_coefficients",
    "make_env",
    "metaworld_task_seed",
    "register_envs",
]

# The names and test values are the schedules' (one definition for configs, envs and figures).
ENV_NAMES: tuple[str, ...] = ENVS


#: Gymnasium ids registered on import of this module.
GYM_IDS: dict[str, str] = {
    "pendulum": "curiosity_replay/NonStationaryPendulum-v0",
    "hopper": "curiosity_replay/NonStationaryHopper-v0",
    "walker2d": "curiosity_replay/NonStationaryWalker2d-v0",
    "metaworld": "curiosity_replay/NonStationaryMetaWorld-v0",
}

#: Gymnasium ids of the drifting tasks: one per (env, setting) the paper runs (:data:`SETTINGS_BY_ENV`), each
#: a :class:`~curiosity_replay.tasks.scheduled.ScheduledEnv` whose schedule advances with the env steps taken.
SCHEDULED_IDS: dict[tuple[str, str], str] = {
    (env, setting): f"curiosity_replay/{title}-{setting}-v0"
    for env, title in (("pendulum", "Pendulum"), ("hopper", "Hopper"), ("walker2d", "Walker2d"),
                       ("metaworld", "MetaWorld"))
    for setting in SETTINGS_BY_ENV[env]
}
#: The module of :class:`~curiosity_replay.tasks.scheduled.ScheduledEnv`, the entry point of the drifting ids:
#: Gymnasium imports it on the first ``make`` of one (registering them imports nothing).
SCHEDULED_MODULE = "curiosity_replay.tasks.scheduled"

#: Torque per unit power and unit action, by actuated joint: PyBullet's power_coef (SPEC §2 i, §4.2).
#: MuJoCo gear = coefficient × p, so the joint torque is coefficient × p × clip(a, −1, 1) as in PyBullet.
GEAR_COEFFICIENTS: dict[str, dict[str, float]] = {
    "hopper": {"thigh_joint": 100.0, "leg_joint": 100.0, "foot_joint": 100.0},
    "walker2d": {
        "thigh_joint": 100.0,
        "leg_joint": 100.0,
        "foot_joint": 30.0,
        "thigh_left_joint": 100.0,
        "leg_left_joint": 100.0,
        "foot_left_joint": 30.0,
    },
}

#: Relative tolerance when matching a task value to a test value for the default task id.
TEST_VALUE_RTOL = 1e-6


def check_env_name(name: str) -> str:
    """``name`` if it is one of :data:`ENV_NAMES`; else a ValueError that lists them."""
    return check_choice("environment name", name, ENV_NAMES)


def _check_seed(seed: Any, name: str = "seed", hint: str = "or None for an unseeded first reset") -> int | None:
    """``seed`` as an ``int`` >= 0 (numpy ints pass) or None; a bool or a float is refused, not truncated."""
    return None if seed is None else check_int(name, seed, 0, hint=hint)


def check_reset_seed(seed: Any) -> int | None:
    """The ``seed`` of a ``reset()`` as an ``int`` >= 0 (numpy ints pass) or None.

    Refused, not passed on: Gymnasium would take ``True`` as seed 1, and Meta-World (which ignores
    ``reset(seed=...)``) would have its streams reseeded with ``int(1.5)`` = 1 by a drifting id.
    """
    return _check_seed(seed, "reset seed", "or None to continue the random stream")


def _check_positive(name: str, what: str, value: Any) -> float:
    """A finite number > 0 (Pendulum length, Hopper/Walker power)."""
    return check_real(f"{name} task value ({what})", value, 0.0, low_open=True,
                      hint=f"the test values are {TEST_VALUES[name]}")


#: What the task value of each environment is, for error messages.
_TASK_VALUE_WHAT = {"pendulum": "pendulum length l", "hopper": "power p", "walker2d": "power p"}


def check_task_value(name: str, value: Any) -> Any:
    """``value`` in canonical form if it is a task value of environment ``name``, else ValueError.

    Pendulum length l and Hopper / Walker2d power p: a finite number > 0 (float); Meta-World: a task index
    0, 1 or 2 into :data:`METAWORLD_TASKS` (int).
    """
    name = check_env_name(name)
    if name != "metaworld":
        return _check_positive(name, _TASK_VALUE_WHAT[name], value)
    ok = not isinstance(value, bool) and (
        isinstance(value, numbers.Integral) or (isinstance(value, numbers.Real) and float(value).is_integer())
    )
    if not ok or not 0 <= int(value) < len(METAWORLD_TASKS):
        allowed = ", ".join(f"{i} ({n})" for i, n in enumerate(METAWORLD_TASKS))
        fail("metaworld task value", f"a task index in {{{allowed}}}", value)
    return int(value)


def metaworld_task_seed(seed: int, task_index: int) -> int:
    """Seed of the underlying Meta-World env of one task, derived from the wrapper's seed.

    Each task's env is seeded independently of the others and of the order in which they are built
    (SPEC §3.12, §4.3: "one training env per task, each seeded from the training stream").

    Args:
        seed: the seed given to :class:`NonStationaryMetaWorld` / :func:`make_env`.
        task_index: 0, 1 or 2 (index into :data:`METAWORLD_TASKS`).

    Returns:
        A 32-bit non-negative integer for ``gymnasium.make("Meta-World/MT1", ..., seed=...)``.
    """
    child = np.random.SeedSequence(seed).spawn(len(METAWORLD_TASKS))[task_index]
    return int(child.generate_state(1, dtype=np.uint32)[0])


def gear_coefficients(model: Any, name: str) -> np.ndarray:
    """Per-actuator torque coefficient (gear per unit power), found through each actuator's joint.

    The actuators of ``Walker2d-v5`` have empty names, and actuator order is not part of any contract, so
    each actuator is mapped through the joint it drives, ``model.joint(int(model.actuator_trnid[j, 0]))``
    (SPEC §4.2).

    Args:
        model: the ``mujoco.MjModel`` of a ``Hopper-v5`` or ``Walker2d-v5`` env.
        name: ``"hopper"`` or ``"walker2d"``.

    Returns:
        Coefficients c_j with gear_j = c_j · p.

        Shape: (model.nu,), float64.

    Raises:
        ValueError: if ``name`` is not a locomotion environment.
        RuntimeError: if the model's actuated joints are not exactly those of :data:`GEAR_COEFFICIENTS`
            (e.g. a changed Gymnasium model), so that no joint silently keeps its default gear.
    """
    if name not in GEAR_COEFFICIENTS:
        raise ValueError(f"gear coefficients exist for {sorted(GEAR_COEFFICIENTS)}, not {name!r}")
    table = GEAR_COEFFICIENTS[name]
    joints = [model.joint(int(model.actuator_trnid[j, 0])).name for j in range(model.nu)]
    if sorted(joints) != sorted(table):
        raise RuntimeError(
            f"{name}: the model's actuated joints {joints} differ from the expected {sorted(table)} (SPEC §4.2)"
        )
    return np.array([table[j] for j in joints], dtype=np.float64)


class NonStationaryEnv(gym.Wrapper):
    """Base wrapper: a task parameter settable at run time, ground-truth task labels in ``info``.

    Subclasses implement :meth:`_validate_value` and :meth:`_apply_task`. Pendulum and the MuJoCo robots
    apply a new task at once, in place, also in the middle of an episode (SPEC §2 h); Meta-World defers
    it to the next ``reset()``.

    Attributes:
        name: environment name, one of :data:`ENV_NAMES`.
    """

    name: str = ""

    def __init__(
        self,
        env: gym.Env,
        task_value: Any,
        *,
        task_id: int | None = None,
        seed: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        """Wraps ``env`` and applies the initial task.

        Args:
            env: the underlying (time-limited) Gymnasium env.
            task_value: the initial task value (validated by the subclass).
            task_id: ground-truth id of the initial task; default: its index in :data:`TEST_VALUES`
                or −1.
            seed: seeds the action space and (unless the subclass overrides :meth:`_reset_seed`) the
                first ``reset()`` that is not given its own seed.
            render_mode: the render mode ``env`` was built with (recorded in :attr:`spec`).
        """
        super().__init__(env)
        self._seed = _check_seed(seed)
        self._first_reset_seed: int | None = self._seed
        # Recorded in `spec`, so that gymnasium.make(env.spec) rebuilds the env.
        self._init_kwargs = {
            "task_value": task_value,
            "task_id": task_id,
            "seed": seed,
            "render_mode": render_mode,
        }
        value = self._validate_value(task_value)
        self._task_value: float = value
        self._task_id: int = self._resolve_task_id(value, task_id)
        self._pending: tuple[float, int] | None = None
        self._apply_task(value)
        self._needs_reset = True
        self._ended_by = "no reset() yet"
        self._elapsed_steps = 0
        #: what ``step`` accepts (Pendulum would silently use the first entry of a longer action, or
        #: broadcast a (1, 1) one into its state)
        self._action_shape = self.action_space.shape
        if self._seed is not None:
            self.action_space.seed(self._seed)

    # ------------------------------------------------------------------ task interface

    @property
    def task_value(self) -> float:
        """The task value in effect for the current episode (what ``info["task_value"]`` reports)."""
        return self._task_value

    @property
    def task_id(self) -> int:
        """The ground-truth task id in effect for the current episode (``info["task_id"]``)."""
        return self._task_id

    @property
    def pending_task(self) -> tuple[float, int]:
        """The task value and id in effect after the next ``reset()``: :attr:`task_value` and :attr:`task_id`,
        except on Meta-World between a ``set_task`` and the next reset."""
        return (self._task_value, self._task_id) if self._pending is None else self._pending

    @property
    def test_values(self) -> tuple[float, ...] | tuple[int, ...]:
        """The environment's three test task values (:data:`TEST_VALUES`)."""
        return TEST_VALUES[self.name]

    @property
    def max_episode_steps(self) -> int:
        """Time limit of one episode (:data:`EPISODE_STEPS`)."""
        return EPISODE_STEPS[self.name]

    @property
    def elapsed_steps(self) -> int:
        """Steps taken in the current episode."""
        return self._elapsed_steps

    @property
    def spec(self) -> EnvSpec:  # type: ignore[override]
        """The registered spec of this env, with the constructor arguments as kwargs."""
        return EnvSpec(
            id=GYM_IDS[self.name],
            entry_point=f"{__name__}:{type(self).__name__}",
            max_episode_steps=None,
            order_enforce=False,
            disable_env_checker=True,
            kwargs=dict(self._init_kwargs),
        )

    def set_task(self, value: Any, *, task_id: int | None = None) -> None:
        """Sets the task parameter (SPEC §2 h); the change persists across ``reset()``.

        Args:
            value: Pendulum length l (> 0), Hopper/Walker2d power p (> 0), or Meta-World task index 0..2.
            task_id: ground-truth task id to report in ``info`` (schedules decide ids). Default: the
                index of ``value`` in :attr:`test_values` if it is one of them, else −1.

        Raises:
            ValueError: for a value out of range or a task id that is not an integer ≥ −1.
        """
        checked = self._validate_value(value)
        tid = self._resolve_task_id(checked, task_id)
        if self._defers_task_change():
            self._pending = None if (checked, tid) == (self._task_value, self._task_id) else (checked, tid)
            return
        self._task_value, self._task_id = checked, tid
        self._apply_task(checked)

    def _resolve_task_id(self, value: float, task_id: int | None) -> int:
        if task_id is None:
            for i, v in enumerate(self.test_values):
                if math.isclose(float(value), float(v), rel_tol=TEST_VALUE_RTOL, abs_tol=0.0):
                    return i
            return -1
        return check_int("task_id", task_id, -1, hint="-1 = unknown")

    # ------------------------------------------------------------------ hooks for subclasses

    def _validate_value(self, value: Any) -> float:
        """Returns the value in canonical form or raises ValueError naming the allowed values."""
        raise NotImplementedError

    def _apply_task(self, value: float) -> None:
        """Makes ``value`` the physical parameter of the underlying env."""
        raise NotImplementedError

    def _defers_task_change(self) -> bool:
        """True where a task change may only take effect at the next reset (Meta-World)."""
        return False

    def _before_reset(self) -> None:
        """Called at the start of every ``reset()``."""

    def _reset_seed(self, seed: int | None) -> int | None:
        """The seed passed to the underlying ``reset``."""
        if seed is None:
            seed = self._first_reset_seed
        self._first_reset_seed = None
        return seed

    # ------------------------------------------------------------------ random state

    def rng_states(self) -> dict[str, dict[str, Any]]:
        """The bit-generator state of each underlying env's ``np_random``, by name, for a checkpoint.

        That generator draws the start states, and on Meta-World also the goal and object variation of
        each episode, whose ``reset(seed=...)`` it ignores. Pendulum and the MuJoCo robots hold one env
        (``"env"``); Meta-World one per task built so far (``"task0"``, ...). :meth:`set_rng_states`
        restores them into an env built with the same seed (Meta-World's 50 variations per task come from
        it), so a resumed run continues every stream where the checkpoint left it.
        """
        return {name: dict(env.unwrapped.np_random.bit_generator.state) for name, env in self._rng_envs().items()}

    def set_rng_states(self, states: Mapping[str, Mapping[str, Any]]) -> None:
        """Restore what :meth:`rng_states` returned (Meta-World builds a task's env it does not hold yet).

        Raises:
            ValueError: a name this env does not have, or a state of another generator kind.
        """
        for name, state in states.items():
            env = self._rng_env(name)
            try:
                env.unwrapped.np_random.bit_generator.state = dict(state)
            except (TypeError, ValueError, KeyError) as err:
                raise ValueError(f"{self.name}: random state {name!r} does not fit this env's generator "
                                 f"({err})") from err

    def _rng_envs(self) -> dict[str, gym.Env]:
        """The underlying envs whose generators :meth:`rng_states` reports, by name."""
        return {"env": self.env}

    def _rng_env(self, name: str) -> gym.Env:
        """The underlying env named ``name`` in :meth:`rng_states`."""
        if name != "env":
            raise ValueError(f"{self.name} has one random state, 'env'; got {name!r}")
        return self.env

    # ------------------------------------------------------------------ gymnasium API

    def _with_task(self, info: dict[str, Any]) -> dict[str, Any]:
        info["task_id"] = self._task_id
        info["task_value"] = self._task_value
        return info

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Starts an episode of the current (or just scheduled) task.

        Args:
            seed: passed to the underlying reset (Pendulum, MuJoCo); ignored by Meta-World (SPEC §3.12).
            options: passed to the underlying reset.

        Returns:
            ``(obs, info)`` with ``info["task_id"]`` and ``info["task_value"]`` added.

        Raises:
            ValueError: a ``seed`` that is not an int >= 0 (a bool or a float is refused); nothing changes.
        """
        seed = check_reset_seed(seed)
        self._before_reset()
        obs, info = self.env.reset(seed=self._reset_seed(seed), options=options)
        self._needs_reset = False
        self._elapsed_steps = 0
        return obs, self._with_task(info)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """One environment step of the current task.

        Returns:
            ``(obs, reward, terminated, truncated, info)`` with ``info["task_id"]`` and
            ``info["task_value"]`` added (Meta-World also passes ``info["success"]`` through).

        Raises:
            RuntimeError: if no episode is running: ``reset()`` was never called, or the last step
                returned ``terminated`` or ``truncated`` (SPEC §4.3: always reset after truncation).
            ValueError: an action whose shape is not the action space's, or with a NaN or inf; nothing is stepped.
        """
        if self._needs_reset:
            raise RuntimeError(
                f"{self.name}: step() called with no running episode ({self._ended_by}); "
                "call reset() first (SPEC §4.3: always reset after truncation or termination)"
            )
        if np.shape(action) != self._action_shape:
            raise ValueError(f"{self.name}: action must have the action space's shape {self._action_shape}; got "
                             f"shape {np.shape(action)} (one action per step, no batch dimension)")
        if not np.isfinite(np.asarray(action, np.float64)).all():  # the simulators would carry it on silently
            raise ValueError(f"{self.name}: action must be finite; got {action!r} (a NaN or inf would corrupt the "
                             "simulated state or be dropped with a printed warning; check the policy's output)")
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._elapsed_steps += 1
        if terminated or truncated:
            self._needs_reset = True
            self._ended_by = (
                f"the episode {'terminated' if terminated else 'was truncated'} at step {self._elapsed_steps}"
            )
        return obs, reward, terminated, truncated, self._with_task(info)

    def __repr__(self) -> str:
        return f"<{type(self).__name__} task_value={self._task_value!r} task_id={self._task_id} {self.env}>"


class NonStationaryPendulum(NonStationaryEnv):
    """``Pendulum-v1`` whose length l is the task (SPEC §4.1; paper §3.2).

    ``env.unwrapped.l`` is set in place; it enters the gravity term 3g/(2l)·sin θ and the inertia term
    3/(m l²)·u of θ̈. Action Box(−2, 2, (1,)); observation (cos θ, sin θ, θ̇).
    """

    name = "pendulum"

    def __init__(
        self,
        task_value: float = 1.0,
        *,
        task_id: int | None = None,
        seed: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        """Builds ``gymnasium.make("Pendulum-v1")`` with length ``task_value``.

        Args:
            task_value: pendulum length l > 0 (test values 1.0, 1.4, 1.8).
            task_id: ground-truth task id (default: index in :data:`TEST_VALUES` or −1).
            seed: seeds the action space and the first reset (see the module docstring).
            render_mode: passed to ``gymnasium.make``.
        """
        self._validate_value(task_value)  # before building anything
        env = gym.make("Pendulum-v1", render_mode=render_mode)
        super().__init__(
            env,
            task_value,
            task_id=task_id,
            seed=seed,
            render_mode=render_mode,
        )

    def _validate_value(self, value: Any) -> float:
        return float(check_task_value(self.name, value))

    def _apply_task(self, value: float) -> None:
        self.env.unwrapped.l = float(value)  # type: ignore[attr-defined]


class NonStationaryLocomotion(NonStationaryEnv):
    """MuJoCo robot whose "power" p scales the actuator gears (SPEC §2 i, §4.2; paper §3.2).

    gear_j = c_j · p with c_j from :data:`GEAR_COEFFICIENTS` (100 for every Hopper joint and the Walker
    hips/knees, 30 for the Walker feet), so the joint torque is c_j · p · clip(a_j, −1, 1), as in the
    paper's PyBullet robots. The gear is written into ``env.unwrapped.model.actuator_gear[:, 0]`` in place;
    the model is untouched by ``reset()``, so the change persists.
    """

    gym_id: str = ""

    def __init__(
        self,
        task_value: float | None = None,
        *,
        task_id: int | None = None,
        seed: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        """Builds the MuJoCo env (:attr:`gym_id`) and sets the gears for power ``task_value``.

        Args:
            task_value: power p > 0; default: the first test task (:data:`TEST_VALUES`, e.g. 0.75 for Hopper).
            task_id: ground-truth task id (default: index in :data:`TEST_VALUES` or −1).
            seed: seeds the action space and the first reset (see the module docstring).
            render_mode: passed to ``gymnasium.make``.
        """
        if task_value is None:
            task_value = TEST_VALUES[self.name][0]
        self._validate_value(task_value)  # before building anything
        try:
            env = gym.make(self.gym_id, render_mode=render_mode)
        except gym.error.DependencyNotInstalled as err:  # Gymnasium's MuJoCo envs without mujoco
            raise missing_extra("mujoco", f"the {self.name} env ({self.gym_id})") from err
        model = env.unwrapped.model  # type: ignore[attr-defined]
        # Found once through each actuator's joint; set_task is then one vectorised write (the sine
        # setting calls it every step).
        self._gear_coef = gear_coefficients(model, self.name)
        super().__init__(
            env,
            task_value,
            task_id=task_id,
            seed=seed,
            render_mode=render_mode,
        )

    @property
    def gears(self) -> dict[str, float]:
        """Current gear of each actuator, keyed by the name of the joint it drives (read from the model)."""
        model = self.env.unwrapped.model  # type: ignore[attr-defined]
        return {
            model.joint(int(model.actuator_trnid[j, 0])).name: float(model.actuator_gear[j, 0])
            for j in range(model.nu)
        }

    def _validate_value(self, value: Any) -> float:
        return float(check_task_value(self.name, value))

    def _apply_task(self, value: float) -> None:
        self.env.unwrapped.model.actuator_gear[:, 0] = self._gear_coef * float(value)  # type: ignore[attr-defined]


class NonStationaryHopper(NonStationaryLocomotion):
    """``Hopper-v5`` with gear = 100·p on thigh, leg and foot (SPEC §4.2; Gymnasium default gear 200).

    Observation 11-dim, action Box(−1, 1, (3,)), 1000-step time limit.
    """

    name = "hopper"
    gym_id = "Hopper-v5"


class NonStationaryWalker2d(NonStationaryLocomotion):
    """``Walker2d-v5`` with gear = 100·p on hips and knees, 30·p on the feet (SPEC §4.2; default 100).

    Observation 17-dim, action Box(−1, 1, (6,)), 1000-step time limit.
    """

    name = "walker2d"
    gym_id = "Walker2d-v5"


class NonStationaryMetaWorld(NonStationaryEnv):
    """Meta-World v3 with the task index 0 / 1 / 2 as the task (SPEC §2 j, §4.3; paper §4.1).

    One underlying ``gymnasium.make("Meta-World/MT1", env_name=METAWORLD_TASKS[k], seed=...)`` env per
    task, built the first time task k is used and then kept (each build takes about a second). Each
    reset samples one of the task's 50 goal/object variations. ``set_task`` only schedules a change:
    the wrapper switches to the other task's env at the next ``reset()`` (SPEC §2 h), and ``info`` reports
    the task of the running episode. Episodes end with ``truncated=True`` at step 500 and are never
    terminal (terminate-on-success off); ``info["success"]`` is 1.0 on a step that solves the task.

    Spaces are fixed for the wrapper's lifetime, so that a seeded ``action_space`` survives task
    switches: action Box(−1, 1, (4,), float32); observation Box of shape (39,), float64, with Meta-World's
    hand and gripper bounds and unbounded object and goal entries. (The underlying envs'
    ``observation_space`` still has Meta-World's partially observable goal bounds [0, 0] although MT1
    observes the goal, so their observations lie outside their own space; the env checker is off.)
    """

    name = "metaworld"

    def __init__(
        self,
        task_value: int = 0,
        *,
        task_id: int | None = None,
        seed: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        """Builds the env of the initial task.

        Args:
            task_value: task index 0 (reach-v3), 1 (button-press-topdown-v3) or 2 (push-v3).
            task_id: ground-truth task id (default: the task index).
            seed: base seed; task k's env is made with ``seed=metaworld_task_seed(seed, k)``
                (None: unseeded). The action space is seeded with ``seed``.
            render_mode: passed to every underlying ``gymnasium.make``.
        """
        try:
            import metaworld  # noqa: F401  (registers the "Meta-World/..." ids; needs `packaging`)
        except ModuleNotFoundError as err:
            raise explain(err, "the metaworld env") from err

        self._mw_seed = _check_seed(seed)
        self._render_mode = render_mode
        self._task_envs: dict[int, gym.Env] = {}
        first = self._validate_value(task_value)
        env = self._task_env(int(first))
        low = env.observation_space.low.copy()  # type: ignore[attr-defined]
        high = env.observation_space.high.copy()  # type: ignore[attr-defined]
        # Layout (hand 3, gripper 1, objects 14) x (current, previous), then the goal 3. Objects are
        # already unbounded; the goal bounds differ between tasks, so they are left open.
        low[36:39], high[36:39] = -np.inf, np.inf
        self._fixed_observation_space = gym.spaces.Box(low, high, dtype=np.float64)
        self._fixed_action_space = gym.spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
        super().__init__(
            env,
            first,
            task_id=task_id,
            seed=seed,
            render_mode=render_mode,
        )
        self.observation_space = self._fixed_observation_space
        self.action_space = self._fixed_action_space
        if self._seed is not None:
            self.action_space.seed(self._seed)

    @property
    def task_name(self) -> str:
        """Meta-World name of the task of the running episode, e.g. ``"reach-v3"``."""
        return METAWORLD_TASKS[int(self._task_value)]

    def _task_env(self, index: int) -> gym.Env:
        env = self._task_envs.get(index)
        if env is None:
            seed = None if self._mw_seed is None else metaworld_task_seed(self._mw_seed, index)
            # The passive checker would only warn about Meta-World's stale goal bounds (class docstring).
            env = gym.make(
                "Meta-World/MT1",
                env_name=METAWORLD_TASKS[index],
                seed=seed,
                render_mode=self._render_mode,
                disable_env_checker=True,
            )
            if env.spec is None or env.spec.max_episode_steps not in (None, EPISODE_STEPS[self.name]):
                raise RuntimeError(f"unexpected Meta-World time limit in {env.spec}")
            self._task_envs[index] = env
        return env

    def _validate_value(self, value: Any) -> int:
        return int(check_task_value(self.name, value))

    def _apply_task(self, value: float) -> None:
        self.env = self._task_env(int(value))

    def _defers_task_change(self) -> bool:
        return True

    def _before_reset(self) -> None:
        if self._pending is not None:
            (self._task_value, self._task_id), self._pending = self._pending, None
            self._apply_task(self._task_value)

    def _reset_seed(self, seed: int | None) -> int | None:
        # Meta-World ignores reset(seed=...); it is seeded through make only (SPEC §3.12).
        return None

    def _rng_envs(self) -> dict[str, gym.Env]:
        return {f"task{index}": env for index, env in sorted(self._task_envs.items())}

    def _rng_env(self, name: str) -> gym.Env:
        names = [f"task{i}" for i in range(len(METAWORLD_TASKS))]
        if name not in names:
            raise ValueError(f"metaworld's random states are named {', '.join(names)}; got {name!r}")
        return self._task_env(names.index(name))

    def close(self) -> None:
        """Closes every underlying task env that was built."""
        for env in self._task_envs.values():
            env.close()
        self._task_envs.clear()


_FAMILIES: dict[str, Callable[..., NonStationaryEnv]] = {
    "pendulum": NonStationaryPendulum,
    "hopper": NonStationaryHopper,
    "walker2d": NonStationaryWalker2d,
    "metaworld": NonStationaryMetaWorld,
}


def make_env(
    name: str,
    task_value: Any,
    *,
    seed: int | None = None,
    task_id: int | None = None,
    render_mode: str | None = None,
) -> NonStationaryEnv:
    """Builds a non-stationary environment by name.

    Args:
        name: one of :data:`ENV_NAMES`.
        task_value: initial task value: length l > 0 (pendulum), power p > 0 (hopper, walker2d), task
            index 0..2 (metaworld).
        seed: see the module docstring (Meta-World: seeded through ``gymnasium.make``).
        task_id: ground-truth task id; default: the index of ``task_value`` in :data:`TEST_VALUES`, or −1.
        render_mode: passed to ``gymnasium.make`` of the underlying env(s).

    Returns:
        The wrapped environment, ready for ``reset()``.

    Raises:
        ValueError: unknown name (the message lists the allowed names), or a task value out of range.
    """
    cls = _FAMILIES[check_env_name(name)]
    _check_seed(seed)
    return cls(task_value, task_id=task_id, seed=seed, render_mode=render_mode)


def register_envs() -> None:
    """Registers the ids of :data:`GYM_IDS` and :data:`SCHEDULED_IDS` with Gymnasium (idempotent).

    Run on import of this module, and by Gymnasium's plugin loader through the ``gymnasium.envs`` entry
    point of the installed package (``pyproject.toml``).

    ``gymnasium.make(GYM_IDS[name], task_value=..., seed=..., task_id=...)`` then returns the
    :class:`NonStationaryEnv` itself, and ``gymnasium.make(SCHEDULED_IDS[(env, setting)], ...)`` a
    :class:`~curiosity_replay.tasks.scheduled.ScheduledEnv`: the time limit, order enforcing and (by default)
    env checking are already inside them, so Gymnasium adds no wrappers of its own.

    Episodes have the paper's fixed lengths (:data:`EPISODE_STEPS`: Pendulum 200, Hopper and Walker2d 1000,
    Meta-World 500), set by the inner env. ``gymnasium.make(..., max_episode_steps=N)`` can only shorten them:
    Gymnasium wraps its ``TimeLimit(N)`` outside, so an N above the inner limit still ends episodes there,
    while ``env.spec.max_episode_steps`` reports N. ``gymnasium.make`` keeps N to itself (the entry point
    never sees it), so the ids cannot refuse it; the experiment runner never passes one.
    """
    for name, cls in _FAMILIES.items():
        if GYM_IDS[name] in gym.registry:
            continue
        gym.register(
            id=GYM_IDS[name],
            entry_point=f"{__name__}:{cls.__name__}",
            max_episode_steps=None,
            order_enforce=False,
            disable_env_checker=True,
        )
    for (env, setting), gym_id in SCHEDULED_IDS.items():
        if gym_id in gym.registry:
            continue
        gym.register(
            id=gym_id,
            entry_point=f"{SCHEDULED_MODULE}:make_registered",
            max_episode_steps=None,
            order_enforce=False,
            disable_env_checker=True,
            kwargs={"id_env": env, "id_setting": setting},
        )


register_envs()
