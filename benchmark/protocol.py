"""Fixed, versioned evaluation protocols.

A protocol owns everything an evaluation depends on: test goals and start states generated from its
own fixed seed, the number of episodes, the horizon and the metric definitions. Its cases are hashed,
and the hash is stored beside the code (``benchmark/frozen/*.json``); an evaluator whose cases no
longer match the stored hash refuses to run, so a changed protocol must get a new version and old
results stay comparable with the old version only.

Metric schema for goal-reaching protocols (one schema for every task):

* ``final_distance`` and ``<component>_distance`` per named component (as the thesis names them);
* ``normalised_final_distance`` where the thesis normalises (final over initial distance);
* ``min_distance``, ``success_final``, ``success_any``, ``return``.

On image tasks the result also keeps ``rollout_strips`` (the thesis's Fig 3.2 material): for the first
``STRIP_EPISODES`` test episodes, the goal image and ``STRIP_FRAMES`` observations evenly spaced from the first
to the last step, uint8 (episodes, 1 + frames, H, W, 3).
"""

from __future__ import annotations

import hashlib
import json
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from importlib import resources
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, cast

import gymnasium as gym
import numpy as np

from .interfaces import Agent, CapabilityMissing, Method

if TYPE_CHECKING:  # not at run time: the evaluators import no task module until they build a task
    from ..envs.core import GoalTask


@dataclass
class EvaluationResult:
    """Scalar metrics (means over episodes), arrays worth storing, and rollouts for the recording."""

    metrics: dict[str, float]
    artifacts: dict[str, np.ndarray] = field(default_factory=dict)
    rollouts: list[dict[str, np.ndarray]] = field(default_factory=list)


STRIP_EPISODES = 3
STRIP_FRAMES = 6

# Which way is better for the metrics the evaluators and methods report (names without ``eval/``/``train/``):
# what an outside method is compared on. Metrics not matched (reward values, probes) have no direction.
LOWER_IS_BETTER_ENDINGS = ("distance", "gradient_variance")
HIGHER_IS_BETTER_PARTS = ("success", "entropy", "coverage", "pickup", "return")


def metric_direction(metric: str) -> str | None:
    """ "lower", "higher" or None (no better side) for a stored metric name such as ``eval/final_distance``."""
    name = metric.rsplit("/", 1)[-1]
    if name == "nll" or name.startswith("nll_") or name.endswith(LOWER_IS_BETTER_ENDINGS):
        return "lower"
    if any(part in name for part in HIGHER_IS_BETTER_PARTS):
        return "higher"
    return None


def optional_capability(method: Method, capability: str) -> Any | None:
    """``method.<capability>()`` for a probe, or None where the method has none (it inherits the refusal, or it is a
    stand-in with only ``agent()``): the probe then adds nothing."""
    if not hasattr(method, capability):
        return None
    try:
        return getattr(method, capability)()
    except CapabilityMissing:
        return None


def rollout_strips(rollouts: list[dict[str, np.ndarray]]) -> np.ndarray | None:
    """Goal image and evenly spaced frames of the first ``STRIP_EPISODES`` image rollouts (None for state tasks)."""
    images = [rollout for rollout in rollouts[:STRIP_EPISODES] if "goal_image" in rollout]
    if not images:
        return None
    strips = []
    for rollout in images:
        frames = rollout["observation"]
        steps = np.linspace(0, len(frames) - 1, STRIP_FRAMES).round().astype(int)
        strips.append(np.concatenate([rollout["goal_image"][None], frames[steps]]))
    return np.stack(strips).astype(np.uint8)


def record_per_episode(result: EvaluationResult, named: Mapping[str, Any]) -> None:
    """An ``extra_metrics`` hook's metrics: each as its mean over the episodes, the per-episode values kept as the
    artifact ``per_episode/<name>``."""
    for name, values in named.items():
        result.metrics[name] = float(np.mean(values))
        result.artifacts[f"per_episode/{name}"] = np.asarray(values, dtype=np.float64)


class DrawnTask(Protocol):
    """A state task that draws any of its states under a goal (or the goal alone, for ``state`` None)."""

    def draw(self, state: np.ndarray | None, goal: np.ndarray) -> np.ndarray: ...


def drawn_rollout_strips(protocol: GoalReachingProtocol, method: Method, result: EvaluationResult) -> None:
    """An ``extra_metrics`` hook for state tasks that draw themselves (Flat World, IKEA): ``rollout_strips`` as image
    tasks keep them, each picture drawn by the task's ``draw(state, goal)``, the goal's cell with no state
    (``draw(None, goal)``), so the report shows the learned behaviour."""
    env = gym.make(protocol.task_id)
    task = cast(DrawnTask, env.unwrapped)
    try:
        strips = []
        for rollout in result.rollouts[:STRIP_EPISODES]:
            states, goal = rollout["observation"], rollout["desired_goal"]
            steps = np.linspace(0, len(states) - 1, STRIP_FRAMES).round().astype(int)
            strips.append([task.draw(None, goal), *(task.draw(states[step], goal) for step in steps)])
        result.artifacts["rollout_strips"] = np.asarray(strips, dtype=np.uint8)
    finally:
        env.close()


class ProtocolHashMismatch(RuntimeError):
    pass


class EvaluationProtocol(ABC):
    """One task's fixed evaluator. Subclasses define ``task_id``, ``version``, ``seed`` and ``evaluate``.

    ``capabilities`` are the :class:`Method` capabilities every evaluation asks for; ``probes`` the optional ones,
    each with the metrics and artifacts it adds when the method has it (a result that reads those needs it too).
    The harness checks both against every method before it trains anything."""

    task_id: str
    version: int
    seed: int
    capabilities: ClassVar[tuple[str, ...]] = ("agent",)
    probes: ClassVar[dict[str, tuple[str, ...]]] = {}

    @abstractmethod
    def __init__(self, task_id: str) -> None:
        """The evaluator of ``task_id``, one of the tasks it serves (the registry builds it so)."""

    @property
    def protocol_id(self) -> str:
        return f"{self.task_id}/eval-v{self.version}"

    @staticmethod
    def cases_for(task_id: str, per_task: Mapping[str, int], kind: str) -> int:
        """The number of cases (episodes, samples) a protocol uses on ``task_id``; other tasks are an error."""
        if task_id not in per_task:
            raise ValueError(f"no {kind} protocol for {task_id!r}; valid task ids: {sorted(per_task)}")
        return per_task[task_id]

    def _set_episodic_task(self, task_id: str, per_task: Mapping[str, int], kind: str) -> None:
        """Keep an episodic protocol's task id, episodes and horizon (from the registry: no MuJoCo model is built)."""
        self.episodes = self.cases_for(task_id, per_task, kind)
        self.task_id = task_id
        horizon = gym.spec(task_id).max_episode_steps
        assert horizon is not None, f"{task_id} is registered with a horizon (goalbench.envs.TASKS)"
        self.horizon = horizon

    def parameters(self) -> dict[str, Any]:
        """Every number that defines the protocol besides its cases (episodes, horizon, thresholds...)."""
        return {}

    def cases(self) -> dict[str, np.ndarray]:
        """Test goals, start states and per-episode seeds, generated from ``self.seed`` alone."""
        return {}

    def content_hash(self) -> str:
        digest = hashlib.sha256()
        header = {"protocol": self.protocol_id, "seed": self.seed, "parameters": self.parameters()}
        digest.update(json.dumps(header, sort_keys=True, default=float).encode())
        for name, array in sorted(self.cases().items()):
            array = np.ascontiguousarray(array)
            digest.update(f"{name}:{array.dtype.str}:{array.shape}".encode())
            digest.update(array.tobytes())
        return digest.hexdigest()

    def stored_hash(self) -> str | None:
        name = self.protocol_id.replace("goalbench/", "").replace("/", "_") + ".json"
        path = resources.files("goalbench.benchmark").joinpath("frozen", name)
        if not path.is_file():
            return None
        return json.loads(path.read_text())["content_hash"]

    def verify(self) -> None:
        """Refuse to evaluate when the cases drifted from the stored, versioned ones."""
        stored, current = self.stored_hash(), self.content_hash()
        if stored is None:
            raise ProtocolHashMismatch(
                f"no stored hash for {self.protocol_id}; run `python -m goalbench.benchmark.freeze`"
            )
        if stored != current:
            raise ProtocolHashMismatch(
                f"{self.protocol_id}: cases hash {current[:12]} differs from the stored {stored[:12]}; "
                "a changed protocol needs a new version number"
            )

    @abstractmethod
    def evaluate(self, method: Method) -> EvaluationResult:
        """Evaluate ``method`` through one of its capabilities; must not consume the method's RNG."""


def rollout_goal_reaching(
    env: gym.Env,
    agent: Agent,
    *,
    goals: np.ndarray,
    start_states: np.ndarray | None,
    episode_seeds: np.ndarray,
    horizon: int,
    success_threshold: float,
    normalise: bool,
    reset_options: dict[str, np.ndarray] | None = None,
    record: tuple[str, ...] = (),
) -> EvaluationResult:
    """Run one episode per test goal and summarise with the shared metric schema. ``reset_options`` are further
    per-episode reset options, one row per goal (e.g. which objects a scene has); ``record`` names further
    ``evaluation_state()`` entries kept in each rollout, one row per step from the reset on (ground truth the
    metrics need beyond the achieved goal, e.g. the Fetch gripper)."""
    task = cast("GoalTask", env.unwrapped)  # every goalbench task is a GoalTask
    per_episode: dict[str, list[float]] = {}
    rollouts = []
    for index, goal in enumerate(goals):
        options: dict[str, Any] = {"goal": goal, **{key: rows[index] for key, rows in (reset_options or {}).items()}}
        if start_states is not None:
            options["start_state"] = start_states[index]
        observation, _ = env.reset(seed=int(episode_seeds[index]), options=options)
        agent.reset(observation, horizon)
        goal_seen = observation["desired_goal"]  # the goal as the agent gets it (an image on image tasks)
        state = task.evaluation_state()
        achieved = [state["achieved_goal"]]
        recorded = {key: [state[key]] for key in record}
        observations, actions = [observation["observation"]], []
        total_reward = 0.0
        for _ in range(horizon):
            actions.append(agent.act(observation))
            observation, reward, terminated, truncated, _ = env.step(actions[-1])
            total_reward += float(reward)
            state = task.evaluation_state()
            achieved.append(state["achieved_goal"])
            for key in record:
                recorded[key].append(state[key])
            observations.append(observation["observation"])
            if terminated or truncated:
                break
        trajectory = np.asarray(achieved, dtype=np.float64)
        desired = np.broadcast_to(task.evaluation_state()["desired_goal"], trajectory.shape)
        components = task.goal_distance(trajectory, desired)
        distance = components["distance"]
        values = {
            f"{name}_distance" if name != "distance" else "final_distance": float(d[-1])
            for name, d in components.items()
        }
        values["min_distance"] = float(distance.min())
        values["success_final"] = float(distance[-1] < success_threshold)
        values["success_any"] = float((distance < success_threshold).any())
        values["return"] = total_reward
        if normalise:
            values["normalised_final_distance"] = float(distance[-1] / max(distance[0], 1e-12))
        for name, value in values.items():
            per_episode.setdefault(name, []).append(value)
        rollout = {
            "achieved_goal": trajectory,
            "desired_goal": np.asarray(goal, dtype=np.float64),
            "observation": np.asarray(observations),  # its own dtype: images stay uint8
            "action": np.asarray(actions, dtype=np.float64),
            **{key: np.asarray(values) for key, values in recorded.items()},
        }
        if np.ndim(goal_seen) == 3:
            rollout["goal_image"] = np.asarray(goal_seen)
        rollouts.append(rollout)
    metrics = {name: float(np.mean(values)) for name, values in per_episode.items()}
    artifacts = {f"per_episode/{name}": np.asarray(values) for name, values in per_episode.items()}
    strips = rollout_strips(rollouts)
    if strips is not None:
        artifacts["rollout_strips"] = strips
    return EvaluationResult(metrics=metrics, artifacts=artifacts, rollouts=rollouts)


def fixed_start_and_goal_cases(seed: int, episodes: int, start: np.ndarray, goal: np.ndarray) -> dict[str, np.ndarray]:
    """Cases of a task with one commanded start and goal (the thesis's Box 2D tasks): the same pair in every
    episode, and per-episode env seeds from ``seed``, so episodes differ only in the task's noise."""
    rng = np.random.default_rng(seed)
    return {
        "goals": np.tile(np.asarray(goal, dtype=np.float64), (episodes, 1)),
        "start_states": np.tile(np.asarray(start, dtype=np.float64), (episodes, 1)),
        "episode_seeds": rng.integers(0, 2**31 - 1, size=episodes, dtype=np.int64),
    }


def sampled_goal_cases(rng: np.random.Generator, goals: np.ndarray, start: np.ndarray) -> dict[str, np.ndarray]:
    """Cases of a task with test goals drawn from its distribution (RIG's tasks): each goal from the one fixed
    start, and per-episode env seeds drawn after the goals from the same protocol generator."""
    episodes = len(goals)
    return {
        "goals": np.asarray(goals, dtype=np.float64),
        "start_states": np.tile(np.asarray(start, dtype=np.float64), (episodes, 1)),
        "episode_seeds": rng.integers(0, 2**31 - 1, size=episodes, dtype=np.int64),
    }


CaseDrawer = Callable[["GoalReachingProtocol"], dict[str, np.ndarray]]
ResultHook = Callable[["GoalReachingProtocol", Method, EvaluationResult], None]


@dataclass(frozen=True)
class GoalReaching:
    """A goal-reaching evaluator as data: one episode per test case from a start to a goal, scored with the shared
    metric schema (module docstring) by :class:`GoalReachingProtocol`.

    * ``episodes``: task id -> test episodes (the task ids the evaluator accepts);
    * ``cases``: the hashed cases from the protocol's seed; every case set holds ``episode_seeds``;
    * ``goals``: where each episode's goal comes from: ``"goals"`` (a case array), ``"goal_offsets"`` (case offsets
      placed by the task's ``goals_from_offsets``, so the cases do not depend on MuJoCo's setup), or
      ``"task.<attribute>"``, the task's one commanded goal in every episode;
    * ``starts``: ``"start_states"`` (a case array), ``"start_offsets"`` (placed by ``starts_from_offsets``) or None
      (the task's own seeded reset);
    * ``parameters``: the task's numbers hashed beside the shared ones (episodes, horizon, threshold, normalise);
    * ``record``: further ``evaluation_state()`` entries each rollout keeps per step;
    * ``extra_metrics``: what is added to the result after the rollouts (a diagnostic, a probe of the method);
    * ``seeds``: task id -> protocol seed, for the evaluators whose tasks have seeds of their own.
    """

    episodes: Mapping[str, int]
    success_threshold: float
    normalise: bool
    cases: CaseDrawer
    parameters: Callable[[GoalReachingProtocol], dict[str, Any]]
    goals: str = "goals"
    starts: str | None = "start_states"
    record: tuple[str, ...] = ()
    extra_metrics: tuple[ResultHook, ...] = ()
    seeds: Mapping[str, int] | None = None

    def episode_goals(self, task: Any, cases: dict[str, np.ndarray], episodes: int) -> np.ndarray:
        if self.goals.startswith("task."):
            return np.tile(getattr(task, self.goals.removeprefix("task.")), (episodes, 1))
        if self.goals == "goal_offsets":
            return task.goals_from_offsets(cases["goal_offsets"])
        return cases[self.goals]

    def episode_starts(self, task: Any, cases: dict[str, np.ndarray]) -> np.ndarray | None:
        if self.starts == "start_offsets":
            return task.starts_from_offsets(cases["start_offsets"])
        return None if self.starts is None else cases[self.starts]


class GoalReachingProtocol(EvaluationProtocol):
    """The evaluator a :class:`GoalReaching` declares. A task's protocol class holds data only: ``version``, ``seed``
    (unless the declaration's ``seeds`` gives one per task), ``capabilities``, ``probes`` and ``declaration``."""

    declaration: ClassVar[GoalReaching]

    def __init__(self, task_id: str) -> None:
        self._set_episodic_task(task_id, self.declaration.episodes, type(self).__name__.removesuffix("Protocol"))
        if self.declaration.seeds is not None:
            self.seed = self.declaration.seeds[task_id]

    def parameters(self) -> dict[str, Any]:
        return {
            "episodes": self.episodes,
            "horizon": self.horizon,
            "success_threshold": self.declaration.success_threshold,
            "normalise": self.declaration.normalise,
            **self.declaration.parameters(self),
        }

    def cases(self) -> dict[str, np.ndarray]:
        return self.declaration.cases(self)

    def evaluate(self, method: Method) -> EvaluationResult:
        result = self.run_episodes(method, self.cases())
        for add_metrics in self.declaration.extra_metrics:
            add_metrics(self, method, result)
        return result

    def run_episodes(
        self, method: Method, cases: dict[str, np.ndarray], reset_options: tuple[str, ...] = ()
    ) -> EvaluationResult:
        """:func:`rollout_goal_reaching` of the method's agent over ``cases`` on a fresh env, goals and starts placed as
        declared; ``reset_options`` names further case arrays passed to each reset under their own names (a further
        test of an ``extra_metrics`` hook, e.g. which objects a scene holds)."""
        declaration = self.declaration
        env = gym.make(self.task_id)
        try:
            task = env.unwrapped
            return rollout_goal_reaching(
                env,
                method.agent(),
                goals=declaration.episode_goals(task, cases, self.episodes),
                start_states=declaration.episode_starts(task, cases),
                episode_seeds=cases["episode_seeds"],
                horizon=self.horizon,
                success_threshold=declaration.success_threshold,
                normalise=declaration.normalise,
                reset_options={key: cases[key] for key in reset_options},
                record=declaration.record,
            )
        finally:
            env.close()


def goal_offset_cases(sample_goal_offsets: Callable[[int, np.random.Generator], np.ndarray]) -> CaseDrawer:
    """Cases of goal offsets drawn with the task's own sampler, then the per-episode env seeds, from the protocol's
    seed (the Fetch tasks: the offsets become goals with the env's own centre at evaluation time)."""

    def cases(protocol: GoalReachingProtocol) -> dict[str, np.ndarray]:
        rng = np.random.default_rng(protocol.seed)
        return {
            "goal_offsets": sample_goal_offsets(protocol.episodes, rng),
            "episode_seeds": rng.integers(0, 2**31 - 1, size=protocol.episodes, dtype=np.int64),
        }

    return cases
