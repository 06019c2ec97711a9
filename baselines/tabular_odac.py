"""Tabular ODAC (thesis Fig 2.1, App. B.3 "Description of Figure 2.1") on the 8×8 Box 2D grid.

Look-up tables for Q(s, a), π(a|s) and the dynamics model p_d(s'|s, a) over the grid's free cells, for the
one commanded goal g (the env's fixed goal cell). One iteration (one budget unit):

1. model update (App. B.3): p_d ← (1 − m) p_d + m p_true, m = 0.01, from a uniform p_d^(0);
2. policy evaluation: ``bellman_backups_per_iteration`` applications of the operator T^π of Eq. 2.16,
   with q0 = q_Δ(Δ_{t+1}=0) from Eq. 2.15 recomputed per (s, a) before each backup:

       q0(s,a)  = σ( E_{s'~p_d(·|s,a), a'~π(·|s')}[Q(s',a')] − log p_d(g|s,a) + logit p0 )
       r(s,a)   = (1 − q0) log p_d(g|s,a) − KL_Bern(q0 ‖ p0)                       (Eq. 2.14)
       V(s)     = E_{a~π}[Q(s,a)] − w KL(π(·|s) ‖ p(·))                             (Eq. 2.17, −KL)
       Q(s,a)  ← r(s,a) + q0(s,a) E_{s'~p_d(·|s,a)}[V(s')]                          (Eq. 2.16)

3. policy improvement (Eq. 2.18 with the KL weighted by w): π(a|s) ∝ p(a) exp(Q(s,a) / w).

The entropy weight w: Theorem 1 weights KL(π‖p) by 1, App. B.3 weights "the entropy reward" by 0.01. The policy
maximising E_π[Q] − w KL(π‖p) is p(a) exp(Q/w) / Z, so V and the improvement step use the same w (with w = 1 they
are Eqs. 2.17 and 2.18 exactly); the Bernoulli KL of the time posterior keeps weight 1, as in Theorem 1. Eq. 2.17
prints +KL, a sign typo: Theorem 1 and Eqs. 2.8 and 2.12 have −KL(π‖p). Eq. 2.15's q0 uses E[Q(s',a')] without
the entropy term, per (s, a) (fig-2.1's choices).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from scipy.special import log_softmax

from .. import envs  # noqa: F401  (registers the goalbench ids)
from ..benchmark.interfaces import Method
from ..envs.box2d_grid import Box2DGridEnv

_STATE_KEYS = ("q", "log_policy", "model", "model_true_weight", "iteration", "rng")


@dataclass
class TabularODACConfig:
    # App. B.3: "The entropy reward is weighted by 0.01".
    entropy_weight: float = 0.01
    # App. B.3: "the time prior p(T) is geometric with parameter 0.5". The parameter is the per-step
    # reach probability p_Δ(Δ_{t+1}=1), as in §2.3.5 ("geometric with parameter 0.01, i.e.
    # p_Δ(Δ_{t+1}=0) = 0.99"); the continue probability is p0 = 1 − time_prior. (Corollaries 2-3 in
    # App. B call the continue probability the parameter; at 0.5 the two readings coincide.)
    time_prior: float = 0.5
    # App. B.3: p_d^(t+1) = 0.99 p_d^(t) + 0.01 p_true.
    model_mixing: float = 0.01
    # [NS] The deep version clips q̂0 ≤ p0 because q0 → 1 destabilises bootstrapping with function
    # approximation (§2.3.4.2). Tabular backups are exact and q0 = σ(·) < 1 while the mixed model keeps
    # p_d(g|s,a) > 0, so no clip is needed; clipping at p0 = 0.5 would also pin q0 = 0.5 and make the
    # reward flat in every state where continuing beats stopping, i.e. remove the shaping Fig 2.1 shows.
    clip_q0_at_prior: bool = False
    # [NS] App. B.3 updates Q "according to Eq. 2.16" each iteration without saying how often; one
    # application of T^π per iteration is the literal reading.
    bellman_backups_per_iteration: int = 1
    # [NS] App. B.3: tables "randomly initialized". Q ~ N(0, std²) and π = softmax(N(0, std²) logits).
    initial_q_std: float = 1.0
    initial_policy_logit_std: float = 1.0

    def __post_init__(self) -> None:
        if not self.entropy_weight > 0:
            raise ValueError(f"entropy_weight must be > 0, got {self.entropy_weight}")
        if not 0 < self.time_prior < 1:
            raise ValueError(f"time_prior (geometric reach probability) must be in (0, 1), got {self.time_prior}")
        if not 0 < self.model_mixing <= 1:
            raise ValueError(f"model_mixing must be in (0, 1], got {self.model_mixing}")
        if self.bellman_backups_per_iteration < 1:
            raise ValueError(f"bellman_backups_per_iteration must be >= 1, got {self.bellman_backups_per_iteration}")
        if self.initial_q_std < 0 or self.initial_policy_logit_std < 0:
            raise ValueError("initial_q_std and initial_policy_logit_std must be >= 0")


class _GreedyAgent:
    """Acts with argmax_a π(a|s) for the observed cell; a snapshot of the policy when it was made."""

    def __init__(self, env: Box2DGridEnv, greedy_actions: np.ndarray) -> None:
        self._env = env
        self._actions = greedy_actions
        self._goal = env.cell_centres()[env.goal_index]

    def reset(self, observation: dict[str, np.ndarray], horizon: int) -> None:
        if not np.allclose(observation["desired_goal"], self._goal):
            raise ValueError(
                f"tabular ODAC was trained for the goal {self._goal.tolist()} only, "
                f"got desired_goal {np.asarray(observation['desired_goal']).tolist()}"
            )

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        return np.asarray(self._actions[self._env.state_index(observation["observation"])], dtype=np.int64)


class _DerivedReward:
    """r(s, a, g; q0) of Eq. 2.14 under the model and q0 at the time it was made (a snapshot)."""

    def __init__(self, env: Box2DGridEnv, reward_table: np.ndarray) -> None:
        self._env = env
        self._table = reward_table

    def __call__(self, states: np.ndarray, actions: np.ndarray, goals: np.ndarray) -> np.ndarray:
        actions = np.asarray(actions)
        if not np.issubdtype(actions.dtype, np.integer) or np.any((actions < 0) | (actions >= self._table.shape[1])):
            raise ValueError(f"actions must be integers in [0, {self._table.shape[1] - 1}]")
        if np.any(self._env.state_index(np.asarray(goals, dtype=np.float64)) != self._env.goal_index):
            raise ValueError(
                "tabular ODAC's reward is defined for its configured goal only, "
                f"{self._env.cell_centres()[self._env.goal_index].tolist()}"
            )
        return self._table[self._env.state_index(np.asarray(states, dtype=np.float64)), actions]


class TabularODAC(Method):
    name = "tabular-odac"
    config_class = TabularODACConfig
    budget_unit = "iterations"
    task_kinds = frozenset({"tabular"})

    def __init__(self, task_id: str, config: TabularODACConfig, *, seed: int, device: str = "cpu") -> None:
        super().__init__(task_id, config, seed=seed, device=device)
        env = gym.make(task_id).unwrapped
        if not isinstance(env, Box2DGridEnv):
            raise ValueError(f"tabular ODAC needs a Box2DGrid task (a tabular env), got {task_id!r}")
        self._env = env
        self._true_model = env.transition_matrix()  # (S, A, S)
        self._goal = env.goal_index
        num_states, num_actions = self._true_model.shape[:2]
        self._log_action_prior = np.full(num_actions, -np.log(num_actions))  # §2.3.5: uniform p(a)
        self._continue_prior = 1.0 - config.time_prior  # p0 = p_Δ(Δ_{t+1}=0)

        self._rng = np.random.default_rng(seed)
        self._q = config.initial_q_std * self._rng.standard_normal((num_states, num_actions))
        logits = config.initial_policy_logit_std * self._rng.standard_normal((num_states, num_actions))
        self._log_policy = log_softmax(logits, axis=1)
        self._model = np.full((num_states, num_actions, num_states), 1.0 / num_states)  # App. B.3: uniform p_d^(0)
        self._model_true_weight = 0.0  # weight of p_true in p_d; 1 − 0.99^t from a uniform start
        self._iteration = 0

    @property
    def progress(self) -> int:
        return self._iteration

    # --- the tabular operators --------------------------------------------------------------------

    def _time_posterior_and_reward(self) -> tuple[np.ndarray, np.ndarray]:
        """q0 (Eq. 2.15) and r (Eq. 2.14) per (s, a) under the current model, Q and π."""
        log_likelihood = np.log(self._model[:, :, self._goal])  # log p_d(g|s,a), (S, A)
        expected_next_q = self._model @ np.sum(np.exp(self._log_policy) * self._q, axis=1)
        logit_p0 = np.log(self._continue_prior) - np.log1p(-self._continue_prior)
        logit_q0 = expected_next_q - log_likelihood + logit_p0
        if self.config.clip_q0_at_prior:
            logit_q0 = np.minimum(logit_q0, logit_p0)  # q0 ≤ p0 ⇔ logit q0 ≤ logit p0
        # Log-space Bernoulli terms so q0 ≈ 1 (large logits) stays finite.
        log_q0, log_q1 = -np.logaddexp(0.0, -logit_q0), -np.logaddexp(0.0, logit_q0)
        q0, q1 = np.exp(log_q0), np.exp(log_q1)
        kl_bernoulli = q0 * (log_q0 - np.log(self._continue_prior)) + q1 * (log_q1 - np.log1p(-self._continue_prior))
        return q0, q1 * log_likelihood - kl_bernoulli

    def _soft_value(self) -> np.ndarray:
        """V(s) = E_π[Q] − w KL(π(·|s) ‖ p), shape (S,)."""
        policy = np.exp(self._log_policy)
        kl_policy = np.sum(policy * (self._log_policy - self._log_action_prior), axis=1)
        return np.sum(policy * self._q, axis=1) - self.config.entropy_weight * kl_policy

    def _iterate(self) -> dict[str, float]:
        mixing = self.config.model_mixing
        self._model = (1.0 - mixing) * self._model + mixing * self._true_model
        self._model_true_weight = (1.0 - mixing) * self._model_true_weight + mixing

        for _ in range(self.config.bellman_backups_per_iteration):
            q0, reward = self._time_posterior_and_reward()
            new_q = reward + q0 * (self._model @ self._soft_value())
            residual = float(np.max(np.abs(new_q - self._q)))
            self._q = new_q

        self._log_policy = log_softmax(self._log_action_prior + self._q / self.config.entropy_weight, axis=1)
        self._iteration += 1
        policy = np.exp(self._log_policy)
        return {
            "q0_mean": float(q0.mean()),
            "q0_min": float(q0.min()),
            "q0_max": float(q0.max()),
            "derived_reward_mean": float(reward.mean()),
            "model_true_weight": self._model_true_weight,
            "policy_entropy": float(-np.sum(policy * self._log_policy, axis=1).mean()),
            "q_mean": float(self._q.mean()),
            "bellman_residual": residual,
        }

    # --- Method API ---------------------------------------------------------------------------------

    def train(self, units: int) -> dict[str, float]:
        if units < 0:
            raise ValueError(f"units must be >= 0, got {units}")
        diagnostics: dict[str, float] = {}
        for _ in range(units):
            diagnostics = self._iterate()
        return diagnostics

    def agent(self) -> _GreedyAgent:
        return _GreedyAgent(self._env, np.argmax(self._log_policy, axis=1))

    def reward_function(self) -> _DerivedReward:
        _, reward = self._time_posterior_and_reward()
        return _DerivedReward(self._env, reward)

    def state_dict(self) -> dict[str, Any]:
        return {
            "q": self._q.copy(),
            "log_policy": self._log_policy.copy(),
            "model": self._model.copy(),
            "model_true_weight": self._model_true_weight,
            "iteration": self._iteration,
            "rng": self._rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        missing = sorted(set(_STATE_KEYS) - set(state))
        if missing:
            raise ValueError(f"state dict is missing {missing}; expected keys {list(_STATE_KEYS)}")
        for key, reference in (("q", self._q), ("log_policy", self._log_policy), ("model", self._model)):
            if np.shape(state[key]) != reference.shape:
                raise ValueError(f"state[{key!r}] has shape {np.shape(state[key])}, expected {reference.shape}")
        self._q = np.array(state["q"], dtype=np.float64)
        self._log_policy = np.array(state["log_policy"], dtype=np.float64)
        self._model = np.array(state["model"], dtype=np.float64)
        self._model_true_weight = float(state["model_true_weight"])
        self._iteration = int(state["iteration"])
        self._rng.bit_generator.state = state["rng"]
