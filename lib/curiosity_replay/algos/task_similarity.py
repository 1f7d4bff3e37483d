"""Is the data after a detected boundary a task the task-separated reservoir already holds?

HRBTS opens a new sub-reservoir at every detected boundary, so a task that is met several times gets
several sub-reservoirs and a larger share of the buffer than the others (Pathmanathan, Díaz-Rodríguez,
Del Ser 2023, paper §5.1, the second open problem). With ``task_similarity`` on, a boundary first
gathers a short *probe* of the transitions that follow it and asks, for every sub-reservoir held, whether
the probe is new to that sub-reservoir's data. The probe's task is the held task that finds it least new,
provided that one does not find it significantly new; otherwise it is a new task.

Reasoning.

1. *What identifies a task.* The tasks of this project are environment parameters (a pendulum's length,
   a robot's power) or Meta-World tasks: what changes is the dynamics p(s' | s, a), while the states
   visited also move as the policy learns, within a task as much as across tasks. So the test compares
   dynamics, not the distribution of (s, a, s'): a two-sample test on the joint distribution would call
   the same task new whenever the policy has changed.
2. *A model per sub-reservoir.* Each held sub-reservoir's data fit a least-squares model of the state
   change Δs = s' − s on the features of (s, a): affine, or with all second-order monomials where the
   sub-reservoir holds :data:`OBS_PER_PARAMETER` rows per coefficient (Harrell 2015, "Regression Modeling
   Strategies", 2nd ed., section 4.4: about 15 observations per parameter). This is the paper's own notion of
   novelty, the error of a forward model trained on experience (paper §2.2.1, Fig. 1), asked per task:
   data of the task a model was fit on do not surprise it, data of another task do. A linear model is
   enough for the question: Pendulum's θ̈ = 3g/(2l)·sin θ + 3/(m l²)·u is linear in (sin θ, u), with
   coefficients that change with l.
3. *Surprise.* A row's surprise under a model is its squared residual, each output dimension divided by
   the model's own residual variance in that dimension, summed, and divided by 1 + h, h the row's leverage
   (the prediction-interval variance of least squares): the negative Gaussian log-likelihood of a new row
   up to constants. Dimensions the model predicts exactly weigh most, and the units of the observation
   cancel.
4. *The test.* The model is fit on alternate blocks, as long as the probe, of the sub-reservoir's rows in
   arrival order; the other blocks are held out (whole blocks, so that a held-out row's neighbours in time
   are not in the fit). Each probe row is matched to its nearest held-out row in the model's input space,
   without replacement (Rosenbaum 1989, "Optimal matching for observational studies", JASA 84(408)), so
   that the reference visits the states the probe visits: where a model fits worse, both are more
   surprising. A one-sided Wilcoxon-Mann-Whitney rank-sum test of "the probe is more surprising than the
   matched held-out rows" (Mann & Whitney 1947, Ann. Math. Statist. 18(1)), in its normal approximation
   with the tie correction, gives z and the p-value; ranks make it free of the surprise's scale and of
   its distribution.
5. *The decision.* The closest held task is the one of smallest z (ties: the lower index). The probe
   returns to it when its p-value is at least :data:`ALPHA`; so a true recurrence is opened as a new task
   with probability about ALPHA, the threshold being a false-alarm rate, not a distance. The probe's rows
   are consecutive, hence serially dependent, which makes the p-values smaller than nominal: the level is
   set low (1e-3) for that reason, and an error of this kind opens a new sub-reservoir, the paper's own
   behaviour. A sub-reservoir too small to fit the affine model is no candidate. The sub-reservoir in use
   before the boundary is a candidate too: a detector's false alarm then returns to it.
6. *The probe's length* comes from the detector: the SNR rule's window n, capped at k + 1 so that the
   probe ends before the rule can fire again; the log-shift rule's (WARMUP + RUN)·BLOCK values, the
   shortest spacing of its boundaries. Nothing is drawn at random: the decision is a function of the
   stored data, so it is as deterministic as the buffer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from curiosity_replay import statecheck as sc

__all__ = [
    "ALPHA",
    "OBS_PER_PARAMETER",
    "ProbeState",
    "Match",
    "choose_match",
    "design_matrix",
    "fit_dynamics",
    "rank_sum_test",
    "surprise",
]

#: Level of the rank-sum test: a true recurrence is opened as a new task with about this probability.
ALPHA: float = 0.001
#: Rows per coefficient the second-order model needs (else the affine one; Harrell 2015, section 4.4).
OBS_PER_PARAMETER: int = 15
#: At most this many fit rows and as many held-out rows per sub-reservoir, evenly spaced in arrival order
#: (the cost of a decision, not its statistics: far more rows than coefficients).
MAX_ROWS: int = 5_000
# The residual variance of a dimension is floored at this fraction of the target's variance (plus the
# smallest normal double), so a dimension that one sub-reservoir predicts exactly stays finite.
_VAR_FLOOR = 1e-12
_TINY = 2.2250738585072014e-308


def design_matrix(x: np.ndarray, degree: int) -> np.ndarray:
    """Features of the inputs x = (s, a): a constant, x, and for ``degree`` 2 every product x_i·x_j (i ≤ j).

    Shape:
        x: (k, d) -> (k, 1 + d) for degree 1, (k, 1 + d + d(d + 1)/2) for degree 2; float64
    """
    x = np.asarray(x, np.float64)
    cols = [np.ones((len(x), 1)), x]
    if degree == 2:
        i, j = np.triu_indices(x.shape[1])
        cols.append(x[:, i] * x[:, j])
    return np.concatenate(cols, axis=1)


def n_parameters(d: int, degree: int) -> int:
    """Coefficients per output of :func:`design_matrix` for d inputs."""
    return 1 + d + (d * (d + 1) // 2 if degree == 2 else 0)


@dataclass(frozen=True)
class DynamicsModel:
    """A least-squares model of Δs on features of (s, a), with its per-dimension residual variance.

    Shape:
        mean, scale: (d,) input standardisation; coef: (p, S); var: (S,); gram_inv: (p, p), (ZᵀZ)⁺ of the fit
    """

    degree: int
    mean: np.ndarray
    scale: np.ndarray
    coef: np.ndarray
    var: np.ndarray
    gram_inv: np.ndarray


def fit_dynamics(x: np.ndarray, y: np.ndarray) -> DynamicsModel | None:
    """Fit y on the features of x (point 2 of the module docstring); None when the rows are too few for
    the affine model (no more rows than coefficients).

    Shape:
        x: (k, d) inputs (s, a); y: (k, S) targets Δs
    """
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    k, d = x.shape
    degree = 2 if k >= OBS_PER_PARAMETER * n_parameters(d, 2) else 1
    if k <= n_parameters(d, 1):
        return None
    mean = x.mean(axis=0)
    scale = x.std(axis=0)
    scale[scale == 0.0] = 1.0  # a constant input carries no information; the intercept absorbs it
    z = design_matrix((x - mean) / scale, degree)
    coef, *_ = np.linalg.lstsq(z, y, rcond=None)
    resid = y - z @ coef
    dof = max(k - z.shape[1], 1)
    var = np.maximum((resid**2).sum(axis=0) / dof, _VAR_FLOOR * y.var(axis=0) + _TINY)
    return DynamicsModel(degree, mean, scale, coef, var, np.linalg.pinv(z.T @ z))


def surprise(model: DynamicsModel, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Σ_dims residual² / (residual variance · (1 + h)) of each row under ``model`` (point 3), with h = zᵀ(ZᵀZ)⁻¹z
    the row's leverage: the variance of a new row's prediction error is σ²(1 + h), the classical prediction
    interval of least squares, so rows far from the fit's inputs are not more surprising for that alone.

    Shape:
        x: (k, d); y: (k, S) -> (k,) float64
    """
    z = design_matrix((np.asarray(x, np.float64) - model.mean) / model.scale, model.degree)
    resid = np.asarray(y, np.float64) - z @ model.coef
    leverage = np.einsum("ij,jk,ik->i", z, model.gram_inv, z)
    return (resid**2 / model.var).sum(axis=1) / (1.0 + np.maximum(leverage, 0.0))


def rank_sum_test(new: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    """One-sided Wilcoxon-Mann-Whitney test that ``new`` is stochastically larger than ``ref`` (point 4).

    Normal approximation of U with average ranks for ties and the tie-corrected variance.

    Returns:
        (z, p): the standardised U of ``new`` and the upper-tail p-value 1 − Φ(z) (z = 0, p = 1 when every
        value is tied).

    Shape:
        new: (n1,), ref: (n2,), n1, n2 >= 1
    """
    n1, n2 = len(new), len(ref)
    pooled = np.concatenate([np.asarray(new, np.float64), np.asarray(ref, np.float64)])
    _, inverse, counts = np.unique(pooled, return_inverse=True, return_counts=True)
    # Average rank of each distinct value: the ranks below it plus the mean of its own run of ties.
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    ranks = (first + (counts + 1) / 2.0)[inverse]
    u = ranks[:n1].sum() - n1 * (n1 + 1) / 2.0
    n = n1 + n2
    var = n1 * n2 / 12.0 * ((n + 1) - float((counts**3 - counts).sum()) / (n * (n - 1) if n > 1 else 1))
    if var <= 0.0:
        return 0.0, 1.0
    zval = (u - n1 * n2 / 2.0) / math.sqrt(var)
    return zval, 0.5 * math.erfc(zval / math.sqrt(2.0))


@dataclass(frozen=True)
class Match:
    """The decision on one probe: the closest held sub-reservoir and whether the probe returns to it.

    Attributes:
        target: index of the sub-reservoir the probe returns to; None: a new task.
        closest: index of the candidate of smallest z; None when no sub-reservoir was a candidate.
        z, p: per held sub-reservoir, the rank-sum statistic and p-value (NaN: not a candidate).

    Shape:
        z, p: (T,) float64
    """

    target: int | None
    closest: int | None
    z: np.ndarray
    p: np.ndarray


def _halves(x: np.ndarray, y: np.ndarray, block: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rows (in arrival order) in alternate blocks of ``block``: the even blocks fit, the odd ones are held
    out, each thinned evenly to at most MAX_ROWS. Whole blocks, so that a held-out row's neighbours in time
    are not in the fit (they would make its error look in-sample)."""
    even = (np.arange(len(x)) // max(block, 1)) % 2 == 0
    if even.all():  # fewer rows than one block: alternate rows instead
        even = np.arange(len(x)) % 2 == 0
    fit_x, fit_y, hold_x, hold_y = x[even], y[even], x[~even], y[~even]
    step_fit = -(-len(fit_x) // MAX_ROWS)
    step_hold = -(-len(hold_x) // MAX_ROWS)
    return fit_x[::step_fit], fit_y[::step_fit], hold_x[::step_hold], hold_y[::step_hold]


def matched_reference(model: DynamicsModel, probe_x: np.ndarray, hold_x: np.ndarray) -> np.ndarray:
    """For each probe row in turn, the nearest held-out row not matched yet, in the model's standardised
    input space (greedy nearest-neighbour matching without replacement; Rosenbaum 1989, "Optimal matching
    for observational studies", JASA 84(408)). Without replacement, so that the reference is as many
    distinct rows as the probe; once every held-out row is used, matching starts over.

    Shape:
        probe_x: (n, d); hold_x: (m, d) -> (n,) int64
    """
    px = (np.asarray(probe_x, np.float64) - model.mean) / model.scale
    hx = (np.asarray(hold_x, np.float64) - model.mean) / model.scale
    dist = (hx**2).sum(axis=1)[None, :] - 2.0 * px @ hx.T  # squared distance up to a per-row constant
    out = np.empty(len(px), np.int64)
    used = np.zeros(len(hx), bool)
    for i in range(len(px)):
        if used.all():
            used[:] = False
        row = np.where(used, np.inf, dist[i])
        out[i] = int(np.argmin(row))
        used[out[i]] = True
    return out


def choose_match(held: list[tuple[np.ndarray, np.ndarray]], probe_x: np.ndarray, probe_y: np.ndarray,
                 alpha: float = ALPHA) -> Match:
    """Decide the probe's task among the held sub-reservoirs (points 4 and 5 of the module docstring).

    Args:
        held: per sub-reservoir, its rows' inputs (s, a) and targets Δs in arrival order.
        probe_x, probe_y: the probe's inputs and targets.
        alpha: level of the rank-sum test.

    Shape:
        held[j]: ((n_j, S + A), (n_j, S)); probe_x: (n, S + A); probe_y: (n, S)
    """
    z = np.full(len(held), np.nan)
    p = np.full(len(held), np.nan)
    for j, (x, y) in enumerate(held):
        if len(x) < 2:
            continue
        fit_x, fit_y, hold_x, hold_y = _halves(x, y, len(probe_x))
        model = fit_dynamics(fit_x, fit_y)
        if model is None or not len(hold_x):
            continue
        new = surprise(model, probe_x, probe_y)
        ref = surprise(model, hold_x, hold_y)[matched_reference(model, probe_x, hold_x)]
        z[j], p[j] = rank_sum_test(new, ref)
    if np.isnan(z).all():
        return Match(None, None, z, p)
    closest = int(np.nanargmin(z))
    return Match(closest if p[closest] >= alpha else None, closest, z, p)


class ProbeState:
    """What the task-separated reservoir keeps while a probe runs, and the target of every boundary.

    Attributes:
        length: rows a probe gathers (point 6 of the module docstring).
        alpha: level of the rank-sum test.
        x, y: the probe's inputs (s, a) and targets Δs, the first ``n`` rows filled.
        n: rows gathered; ``active`` is False between probes.
        moved_sub, moved_key, moved_arrival, moved_slot: the items that the probed boundary moved from each
            older sub-reservoir into the residual pool, restored when the probe returns to a held task.
        targets: per logged boundary, the index of the sub-reservoir that its data went to.

    Shape:
        x: (length, S + A); y: (length, S) float64; moved_*: (r,)
    """

    def __init__(self, length: int, obs_dim: int, act_dim: int, alpha: float = ALPHA) -> None:
        self.length = int(length)
        self.alpha = float(alpha)
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.x = np.zeros((self.length, obs_dim + act_dim))
        self.y = np.zeros((self.length, obs_dim))
        self.n = 0
        self.active = False
        self.moved_sub = np.zeros(0, np.int64)
        self.moved_key = np.zeros(0, np.float64)
        self.moved_arrival = np.zeros(0, np.int64)
        self.moved_slot = np.zeros(0, np.int64)
        self.targets: list[int] = []

    def start(self, moved: list[tuple[int, float, int, int]]) -> None:
        """Begin a probe; ``moved`` lists (sub-reservoir, key, arrival, slot) of the items moved to the pool."""
        self.active, self.n = True, 0
        self.moved_sub = np.array([m[0] for m in moved], np.int64)
        self.moved_key = np.array([m[1] for m in moved], np.float64)
        self.moved_arrival = np.array([m[2] for m in moved], np.int64)
        self.moved_slot = np.array([m[3] for m in moved], np.int64)

    def record(self, obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> bool:
        """Add one offered transition to the probe; return whether the probe is now complete.

        Shape:
            obs, next_obs: (S,); action: (A,)
        """
        self.x[self.n, : self.obs_dim] = obs
        self.x[self.n, self.obs_dim :] = action
        self.y[self.n] = np.asarray(next_obs, np.float64) - np.asarray(obs, np.float64)
        self.n += 1
        return self.n == self.length

    def decide(self, held: list[tuple[np.ndarray, np.ndarray]]) -> Match:
        """End the probe and decide it on the rows gathered (:func:`choose_match`)."""
        self.active = False
        return choose_match(held, self.x[: self.n], self.y[: self.n], self.alpha)

    _KEYS = ("n", "active", "x", "y", "moved_sub", "moved_key", "moved_arrival", "moved_slot", "targets")

    def state_dict(self) -> dict[str, Any]:
        return {"n": self.n, "active": self.active, "x": self.x[: self.n].copy(), "y": self.y[: self.n].copy(),
                "moved_sub": self.moved_sub.copy(), "moved_key": self.moved_key.copy(),
                "moved_arrival": self.moved_arrival.copy(), "moved_slot": self.moved_slot.copy(),
                "targets": np.asarray(self.targets, np.int64)}

    def check_state(self, path: str, state: Any, n_boundaries: int, n_subs: int, n_slots: int) -> None:
        """Validate a :meth:`state_dict` against the reservoir's boundary count, sub-reservoirs and slots.

        Raises:
            ValueError: naming the entry.
        """
        sc.check_keys(path, state, self._KEYS)
        n = sc.check_int(f"{path}.n", state["n"], 0, self.length)
        if not isinstance(state["active"], (bool, np.bool_)):
            raise ValueError(f"state entry '{path}.active' must be a bool")
        sc.check_array(f"{path}.x", state["x"], "f", (n, self.obs_dim + self.act_dim), finite=True)
        sc.check_array(f"{path}.y", state["y"], "f", (n, self.obs_dim), finite=True)
        sub = sc.check_array(f"{path}.moved_sub", state["moved_sub"], "iu", (None,), lo=0, hi=max(n_subs - 1, 0))
        r = len(sub)
        sc.check_array(f"{path}.moved_key", state["moved_key"], "f", (r,), finite=True)
        sc.check_array(f"{path}.moved_arrival", state["moved_arrival"], "iu", (r,), lo=0)
        sc.check_array(f"{path}.moved_slot", state["moved_slot"], "iu", (r,), lo=0, hi=n_slots - 1)
        sc.check_array(f"{path}.targets", state["targets"], "iu", (n_boundaries,), lo=0, hi=max(n_subs - 1, 0))

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.n, self.active = int(state["n"]), bool(state["active"])
        self.x[: self.n], self.y[: self.n] = state["x"], state["y"]
        self.moved_sub = np.asarray(state["moved_sub"], np.int64).copy()
        self.moved_key = np.asarray(state["moved_key"], np.float64).copy()
        self.moved_arrival = np.asarray(state["moved_arrival"], np.int64).copy()
        self.moved_slot = np.asarray(state["moved_slot"], np.int64).copy()
        self.targets = [int(t) for t in state["targets"]]
