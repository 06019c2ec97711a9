"""Flat World: DisCo RL's agent and four objects on an enclosed plane (thesis §5.1.4, App. E.1.2; Figs 5.4, 5.5).

The thesis: an enclosed 8 × 8 area, an agent and 4 objects, each an XY point, so the state is 10-D (the agent's XY,
then each object's XY). The action is 3-D: a relative move of up to 1 unit per dimension, and a grab in [−1, 1]:
grab > 0 picks up the closest object within 1 unit (or none), grab ≤ 0 drops the held object; one object at a time,
ties broken by a fixed order, a held object moving rigidly with the agent. Training horizon H = 100 (Table E.3); an
object is "at its goal" within 1 unit (App. E.1.3). Choices where the thesis is silent ([NS]):

* **Area and starts**: the square [−4, 4]²; resets draw the agent and every object uniformly over it ("objects in
  random positions", Table E.1), as does ``sample_goals`` for goal states.
* **Grabbing, made Markov in the 10-D state**: a held object sits at the agent's position, so holding is what the
  grab says each step: with grab > 0 the closest object within 1 unit of the agent (ties: the lowest index) is
  carried, to the agent's new position; with grab ≤ 0 nothing is. Keeping grab > 0 carries the same object (it is
  at distance 0), so this is the thesis's pick-up / hold / drop rule without a hidden "held" flag in the state.
* **Moves**: the action clipped to [−1, 1]³; the agent moves by the first two components, clipped to the area; no
  noise. Objects do not collide with each other or the agent (points).

Observations: ``observation`` = ``achieved_goal`` = the 10-D state, ``desired_goal`` a 10-D goal state (Fig 5.5's
s_f; HER's oracle reward −‖s − s_g‖), and ``subtask``, a one-hot of the object in focus: Fig 5.5's evaluation
conditions a policy on each subtask's p_i(s | s_f) in turn for H/M steps (App. E.1.3), so the task announces the
subtask of each step, object i for steps i·H/M .. (i + 1)·H/M − 1 ([NS]: the order; here the objects' own order).
A method that reaches s_f directly (HER) ignores it; Conditional DisCo's agent conditions on it.

**Example sets** (Table E.2: K = 30 per subtask; stored with their SHA-256 by ``envs/goal_sets.py``; the noise of
Table E.2, std 0.01, is added when a distribution is fitted, App. E.1.4.2): states drawn as resets are, with the
subtask's objects put where the subtask wants them. A subtask is a set of objects; its examples are pairs
(s, s_f), s_f a random final state and s a random state whose subtask objects sit at their places in s_f ([NS]: the
other objects and the agent anywhere, so p(s | s_f) constrains only the subtask's objects):

* ``flat_world_gmm`` (Fig 5.4's GMM task, "a specific object goes to any of 4 locations"): 30 states with object 0 at
  one of ``GMM_LOCATIONS`` in turn ([NS]: the centres of the four quadrants), as s alone (10 columns);
* ``flat_world_objects`` (Fig 5.5's 4-object task): one subtask per object, 30 pairs each (20 columns, s then s_f);
* ``flat_world_off_policy`` (App. E.1.3's 10 subtasks): the 4 single objects, then the 6 pairs, 30 pairs each.

**The GMM task** (``FlatWorldGMMEnv``, Fig 5.4's middle panel): one fixed task, object 0 to any of the four
``GMM_LOCATIONS``. ``desired_goal`` is the four locations (8-D, the same in every episode: a constant input) and
``achieved_goal`` object 0's XY once per location (8-D, the same space); the task's reward, the SAC oracle's, is
−(distance from object 0 to the nearest location) ([NS]: the thesis names an oracle reward, not its form).

**The pair task** (``FlatWorldPairEnv``, App. E.1.3's off-policy distributions experiment): Flat World with the
pair ``EVALUATION_PAIR`` in focus for the whole episode (a one-hot over the 10 subtasks of ``OFF_POLICY_SUBTASKS``).

``render()`` draws the area top-down (agent black, objects red, green, blue, orange; their goals as rings).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .core import StateRuleTask, euclidean_goal_distance
from .goal_distributions import split_example_pairs

HALF_EXTENT = 4.0  # App. E.1.2: an enclosed 8 × 8 area
NUM_OBJECTS = 4
STATE_DIM = 2 + 2 * NUM_OBJECTS  # the agent's XY, then each object's
MAX_STEP = 1.0  # App. E.1.2: up to 1 unit per dimension per step
GRAB_RADIUS = 1.0  # App. E.1.2: grab picks up the closest object within 1 unit
AT_GOAL_DISTANCE = 1.0  # App. E.1.3: an object within 1 unit of its goal counts
GMM_LOCATIONS = np.array([[-2.0, -2.0], [2.0, -2.0], [-2.0, 2.0], [2.0, 2.0]])  # [NS] the 4 modes of Fig 5.4's task
EXAMPLES_PER_SUBTASK = 30  # Table E.2, Flat World: K = 30
EXAMPLE_NOISE_STD = 0.01  # Table E.2, Flat World
OBJECT_SUBTASKS = ((0,), (1,), (2,), (3,))  # Fig 5.5: one subtask per object
OFF_POLICY_SUBTASKS = OBJECT_SUBTASKS + ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))  # App. E.1.3: 4 + 6
EVALUATION_PAIR = (0, 1)  # App. E.1.3 evaluates "one pairwise subtask", [NS] which: the first
COLOURS = np.array([(220, 40, 40), (40, 160, 40), (40, 80, 220), (240, 150, 20)], dtype=np.uint8)
AGENT_COLOUR = np.array((20, 20, 20), dtype=np.uint8)
FLOOR = np.array((250, 250, 245), dtype=np.uint8)


def random_states(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` states with the agent and every object uniform over the area (resets and goal states)."""
    return rng.uniform(-HALF_EXTENT, HALF_EXTENT, size=(n, STATE_DIM))


def object_positions(states: np.ndarray) -> np.ndarray:
    """The objects' XY, shape (..., NUM_OBJECTS, 2), of states (..., STATE_DIM)."""
    states = np.asarray(states, dtype=np.float64)
    return states[..., 2:].reshape(*states.shape[:-1], NUM_OBJECTS, 2)


def step_states(states: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """One step of a batch of states (n, STATE_DIM) under actions (n, 3), by the rules of the module docstring."""
    states = np.array(states, dtype=np.float64)
    actions = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)
    if states.ndim != 2 or states.shape[1] != STATE_DIM or actions.shape != (len(states), 3):
        raise ValueError(
            f"need states of shape (n, {STATE_DIM}) and actions of shape (n, 3), got {states.shape} and {actions.shape}"
        )
    agents = states[:, :2]
    objects = object_positions(states)
    distances = np.linalg.norm(objects - agents[:, None, :], axis=-1)
    carried = np.argmin(distances, axis=1)  # argmin takes the first of equals: the lowest index breaks ties
    grabbing = (actions[:, 2] > 0) & (distances[np.arange(len(states)), carried] <= GRAB_RADIUS)
    moved = np.clip(agents + MAX_STEP * actions[:, :2], -HALF_EXTENT, HALF_EXTENT)
    objects[grabbing, carried[grabbing]] = moved[grabbing]
    return np.concatenate([moved, objects.reshape(len(states), -1)], axis=1)


def subtask_in_focus(step: int | np.ndarray, horizon: int, subtasks: int = NUM_OBJECTS) -> np.ndarray:
    """The subtask of ``step`` when each of ``subtasks`` has H/M of the horizon H in turn (the last takes the rest)."""
    return np.minimum(np.asarray(step) * subtasks // horizon, subtasks - 1)


def objects_at_goal(states: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """Per object, whether it is within AT_GOAL_DISTANCE of the goal state's object: shape (..., NUM_OBJECTS)."""
    gaps = np.linalg.norm(object_positions(states) - object_positions(goals), axis=-1)
    return np.asarray(gaps <= AT_GOAL_DISTANCE)


def _disk(image: np.ndarray, centre: np.ndarray, radius: float, colour: np.ndarray, ring: bool = False) -> None:
    """Paint a disk (or a ring one pixel wide) of ``radius`` pixels at ``centre`` (pixel x, y) into ``image``."""
    rows, columns = np.ogrid[: image.shape[0], : image.shape[1]]
    distance = np.hypot(columns + 0.5 - centre[0], rows + 0.5 - centre[1])
    mask = (np.abs(distance - radius) <= 0.75) if ring else (distance <= radius)
    image[mask] = colour


class FlatWorldEnv(StateRuleTask):
    """The 10-D Flat World task with a goal state (module docstring)."""

    action_description = "a Flat World action is 3 finite numbers (dx, dy, grab)"

    subtask_count = NUM_OBJECTS  # the length of the ``subtask`` one-hot

    def __init__(self, max_episode_steps: int = 100, render_mode: str | None = None, width: int = 64, height: int = 64):
        self._set_episode_settings(max_episode_steps, render_mode)
        self._set_frame_size(width, height)
        box = gym.spaces.Box(-HALF_EXTENT, HALF_EXTENT, shape=(STATE_DIM,), dtype=np.float64)
        self.observation_space = gym.spaces.Dict(
            {
                "observation": box,
                "achieved_goal": box,
                "desired_goal": box,
                "subtask": gym.spaces.Box(0.0, 1.0, shape=(self.subtask_count,), dtype=np.float64),
            }
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.observation_names = ("agent_x", "agent_y") + tuple(
            f"object{index}_{axis}" for index in range(NUM_OBJECTS) for axis in "xy"
        )
        self.goal_names = self.observation_names
        self._state = np.zeros(STATE_DIM)
        self._goal = np.zeros(STATE_DIM)
        self._steps = 0

    def _checked_state(self, state: Any, what: str) -> np.ndarray:
        state = np.asarray(state, dtype=np.float64)
        if state.shape != (STATE_DIM,) or not np.all(np.isfinite(state)) or np.any(np.abs(state) > HALF_EXTENT):
            raise ValueError(
                f"a Flat World {what} is {STATE_DIM} finite coordinates (agent XY, then 4 objects' XY) in "
                f"[−{HALF_EXTENT}, {HALF_EXTENT}], got {state.tolist() if state.size < 40 else state.shape}"
            )
        return state.copy()

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return random_states(n, rng)

    def random_starts(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return random_states(n, rng)

    def rule(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        return step_states(states, actions)

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        """The full state distance (HER's oracle reward, Fig 5.5) and the mean distance of the objects alone."""
        gaps = np.linalg.norm(object_positions(achieved_goal) - object_positions(desired_goal), axis=-1)
        return {**euclidean_goal_distance(achieved_goal, desired_goal), "object": gaps.mean(axis=-1)}

    def _observation(self) -> dict[str, np.ndarray]:
        return {
            "observation": self._state.copy(),
            "achieved_goal": self._state.copy(),
            "desired_goal": self._goal.copy(),
            "subtask": self._subtask_one_hot(),
        }

    def _subtask_one_hot(self) -> np.ndarray:
        """The ``subtask`` observation: each object in turn for a quarter of the horizon (module docstring)."""
        return np.eye(NUM_OBJECTS)[subtask_in_focus(self._steps, self.max_episode_steps)]

    def _info(self) -> dict[str, Any]:
        return {"objects_at_goal": objects_at_goal(self._state, self._goal)}

    def _goal_rings(self, goal: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Where a picture draws goal rings, and in which colour: each object's place in the goal state."""
        return list(zip(object_positions(goal), COLOURS))

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        return self.draw(self._state, self._goal)

    def draw(self, state: np.ndarray | None, goal: np.ndarray) -> np.ndarray:
        """The picture ``render()`` shows, of any state under any of the task's goals (the evaluator's strips of test
        episodes): the goal's rings, then, unless ``state`` is None, the objects and the agent."""
        image = np.broadcast_to(FLOOR, (self.height, self.width, 3)).copy()
        scale = np.array([self.width, self.height]) / (2 * HALF_EXTENT)

        def pixel(point: np.ndarray) -> np.ndarray:  # y up: row 0 is y = +HALF_EXTENT
            return np.array([point[0] + HALF_EXTENT, HALF_EXTENT - point[1]]) * scale

        radius = 0.3 * float(scale.min())
        for place, colour in self._goal_rings(np.asarray(goal)):
            _disk(image, pixel(place), AT_GOAL_DISTANCE * float(scale.min()), colour, True)
        if state is None:
            return image
        for index, colour in enumerate(COLOURS):
            _disk(image, pixel(object_positions(state)[index]), radius, colour)
        _disk(image, pixel(state[:2]), 0.6 * radius, AGENT_COLOUR)
        return image


def _subtask_pairs(subtasks: tuple[tuple[int, ...], ...], size: int, seed: int) -> np.ndarray:
    """``size`` example pairs (s, s_f), shape (size, 2 · STATE_DIM), the subtasks' in turn in equal blocks."""
    per_subtask, remainder = divmod(size, len(subtasks))
    if remainder or per_subtask < 2:
        raise ValueError(f"{size} examples do not split into {len(subtasks)} subtasks of at least 2")
    rng = np.random.default_rng(seed)
    finals = rng.uniform(-HALF_EXTENT, HALF_EXTENT, size=(size, STATE_DIM))
    states = rng.uniform(-HALF_EXTENT, HALF_EXTENT, size=(size, STATE_DIM))
    for block, objects in enumerate(subtasks):
        rows = slice(block * per_subtask, (block + 1) * per_subtask)
        for index in objects:
            states[rows, 2 + 2 * index : 4 + 2 * index] = finals[rows, 2 + 2 * index : 4 + 2 * index]
    return np.concatenate([states, finals], axis=1)


def object_examples(size: int, seed: int) -> np.ndarray:
    """The ``flat_world_objects`` example set (module docstring): Fig 5.5's four single-object subtasks."""
    return _subtask_pairs(OBJECT_SUBTASKS, size, seed)


def off_policy_examples(size: int, seed: int) -> np.ndarray:
    """The ``flat_world_off_policy`` example set (module docstring): App. E.1.3's 10 subtasks."""
    return _subtask_pairs(OFF_POLICY_SUBTASKS, size, seed)


def gmm_examples(size: int, seed: int) -> np.ndarray:
    """The ``flat_world_gmm`` example set (module docstring): object 0 at the four locations in turn."""
    rng = np.random.default_rng(seed)
    states = rng.uniform(-HALF_EXTENT, HALF_EXTENT, size=(size, STATE_DIM))
    states[:, 2:4] = GMM_LOCATIONS[gmm_example_modes(size)]
    return states


def gmm_example_modes(size: int) -> np.ndarray:
    """Which of ``GMM_LOCATIONS`` each of the ``flat_world_gmm`` examples shows (:func:`gmm_examples`' order)."""
    return np.arange(size) % len(GMM_LOCATIONS)


def subtask_examples(pairs: np.ndarray, subtasks: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """A stored pair set split into its subtasks' (states, final states), each (K, STATE_DIM)."""
    return split_example_pairs(pairs, subtasks, STATE_DIM)


class FlatWorldGMMEnv(FlatWorldEnv):
    """Fig 5.4's GMM task (module docstring): object 0 to the nearest of the four locations."""

    fixed_goal = GMM_LOCATIONS.reshape(-1)

    def __init__(self, max_episode_steps: int = 100, render_mode: str | None = None, width: int = 64, height: int = 64):
        super().__init__(max_episode_steps, render_mode, width, height)
        state = gym.spaces.Box(-HALF_EXTENT, HALF_EXTENT, shape=(STATE_DIM,), dtype=np.float64)
        self.observation_space = gym.spaces.Dict(
            {
                "observation": state,
                "achieved_goal": gym.spaces.Box(
                    -HALF_EXTENT, HALF_EXTENT, shape=(self.fixed_goal.size,), dtype=np.float64
                ),
                "desired_goal": gym.spaces.Box(
                    -HALF_EXTENT, HALF_EXTENT, shape=(self.fixed_goal.size,), dtype=np.float64
                ),
            }
        )
        self.goal_names = ("object0_x", "object0_y") * len(GMM_LOCATIONS)

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return np.tile(self.fixed_goal, (n, 1))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        options = dict(options or {})
        goal = np.asarray(options.pop("goal", self.fixed_goal), dtype=np.float64)
        if goal.shape != self.fixed_goal.shape or not np.allclose(goal, self.fixed_goal):
            raise ValueError(
                f"the GMM task has one goal, the four locations {self.fixed_goal.tolist()}; got {goal.tolist()}"
            )
        observation, info = super().reset(seed=seed, options=options)
        return observation, info

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        """The distance from object 0 to the nearest of the goal's locations (place by place of the two 8-D goals)."""
        achieved, desired = np.asarray(achieved_goal, np.float64), np.asarray(desired_goal, np.float64)
        pairs = achieved.reshape(*achieved.shape[:-1], -1, 2) - desired.reshape(*desired.shape[:-1], -1, 2)
        return {"distance": np.linalg.norm(pairs, axis=-1).min(axis=-1)}

    def evaluation_state(self) -> dict[str, np.ndarray]:
        return {
            "achieved_goal": self._achieved(),
            "desired_goal": self.fixed_goal.copy(),
            "state": self._state.copy(),
        }

    def _observation(self) -> dict[str, np.ndarray]:
        return {
            "observation": self._state.copy(),
            "achieved_goal": self._achieved(),
            "desired_goal": self.fixed_goal.copy(),
        }

    def _info(self) -> dict[str, Any]:
        return {}

    def _achieved(self) -> np.ndarray:
        return np.tile(self._state[2:4], len(GMM_LOCATIONS))

    def _goal_rings(self, goal: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        return [(place, COLOURS[0]) for place in GMM_LOCATIONS]  # object 0's four places


class FlatWorldPairEnv(FlatWorldEnv):
    """The off-policy distributions experiment's evaluation task (App. E.1.3, module docstring): a goal state s_f as
    on Flat World, and one subtask in focus for the whole episode, the pair ``EVALUATION_PAIR`` (objects 0 and 1), as a
    one-hot over ``OFF_POLICY_SUBTASKS``."""

    subtask_count = len(OFF_POLICY_SUBTASKS)

    def _subtask_one_hot(self) -> np.ndarray:
        return np.eye(self.subtask_count)[OFF_POLICY_SUBTASKS.index(EVALUATION_PAIR)]
