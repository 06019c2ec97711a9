"""IKEA shelves + pole: DisCo RL's furniture-assembly task, re-implemented in numpy (thesis §5.1.4, App. E.1.2; Fig 5.5).

The thesis adapts Lee et al.'s furniture environment (its cursor version): 3 shelves and a pole, two end effectors in
a 1 × 1 × 1 area, one always attached to the pole, the other free to grasp and release shelves; 3-D position control,
at most 0.05 per dimension per step; a grasp succeeds inside a shelf's bounding box; a shelf whose connection point
comes within 0.2 of the pole's is attached and welded; objects have 3 translational degrees of freedom; a colliding
action is ignored and the state does not change; a free (non-grasping) effector passes through objects. Lee et al.'s
environment does not run on today's stack, so this is a re-implementation from those numbers. Choices ([NS]):

* **Geometry**: the area is [−0.5, 0.5]³ (the effector's and the shelves' centres are clipped to it, the pole's to
  the part of it where its connection points stay inside, 0.3 of the middle in Z); the pole is an upright box of
  half-extents ``POLE_HALF``, each shelf a flat box of half-extents ``SHELF_HALF``; shelf i's connection point is its
  centre, the pole's for shelf i is the pole's centre plus ``SITE_OFFSETS[i]`` (three heights along the pole, so the
  assembled shelves are threaded on it, a welded shelf never collides with the pole).
* **Grasping, Markov in the state**: with grasp > 0 the free effector holds the unwelded shelf closest to it whose
  box contains it, and the held shelf's centre moves to the effector's new position (a shelf is grasped by its
  centre); with grasp ≤ 0 it holds nothing. The state's ``grasping`` flag says whether a shelf is held.
* **Welding**: after a move, every unwelded shelf within 0.2 of its site snaps onto it and is welded (released if
  held); welded shelves move with the pole. A move is a collision when, at its end (welds included) or at any fifth of
  the way there, two boxes that are not welded together overlap; then the whole action is ignored (checking the path
  keeps a 0.05 step from passing through a 0.02-thick shelf).
* **Starts** ("objects in random positions", Table E.1): effector, pole and shelves uniform over the area, drawn
  again until no boxes overlap and no shelf is within the weld distance of its site. **Goal states s_f** (Table E.1's
  exploration distribution, "shelves assembled, pole in random position"): the pole uniform, every shelf welded, the
  free effector uniform.

**Example sets** (Table E.2: K = 50 per subtask, noise std 0.1 added when a distribution is fitted), stored with
their SHA-256 by ``envs/goal_sets.py``: ``ikea_shelves``, per subtask (the pole and shelf i) 50 pairs (s, s_f), s_f
an assembled goal state and s a random state with the pole at s_f's place and shelf i welded onto it ([NS]: each
other shelf welded or anywhere, the effector anywhere or holding one, so p(s | s_f) constrains the pole and shelf i).

State (19-D): the free effector's XYZ, ``grasping``, the pole's XYZ (its effector's), each shelf's XYZ, each shelf's
welded flag. Action (7-D, in [−1, 1]): the pole's move, the free effector's move (each × 0.05), grasp. Observations:
``observation`` = ``achieved_goal`` = the state, ``desired_goal`` a goal state s_f, and ``subtask``, the subtask in
focus (one per shelf: the pole and shelf i to their places in s_f), each in turn for a third of the horizon, as on
Flat World. The evaluator's count (App. E.1.3): the shelves welded plus 1 when the pole is within 0.10 of its place
in s_f. ``render()`` draws a front view (X right, Z up): the pole grey, the shelves red, green, blue, the effector
black, the goal's boxes as outlines.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .core import StateRuleTask, euclidean_goal_distance
from .flat_world import subtask_in_focus

HALF_EXTENT = 0.5  # §5.1.4: a 1 × 1 × 1 area
MAX_STEP = 0.05  # §5.1.4: at most 0.05 per dimension per step
WELD_DISTANCE = 0.2  # §5.1.4: connection points within 0.2 are welded
POLE_AT_GOAL = 0.10  # App. E.1.3: the pole within 0.10 of its goal counts
NUM_SHELVES = 3
POLE_HALF = np.array([0.025, 0.025, 0.3])  # [NS] an upright pole, 0.6 tall
SHELF_HALF = np.array([0.1, 0.1, 0.01])  # [NS] flat shelves, 0.2 × 0.2
SITE_OFFSETS = np.array([[0.0, 0.0, -0.2], [0.0, 0.0, 0.0], [0.0, 0.0, 0.2]])  # [NS] the pole's connection points
POLE_LOW = np.array([-HALF_EXTENT, -HALF_EXTENT, -HALF_EXTENT - SITE_OFFSETS[0, 2]])  # its sites stay in the area
POLE_HIGH = -POLE_LOW
SWEEP_FRACTIONS = np.linspace(0.2, 1.0, 5)  # collisions are checked every 0.01 of a full step, half a shelf's thickness
STATE_DIM = 3 + 1 + 3 + 3 * NUM_SHELVES + NUM_SHELVES  # 19
EFFECTOR, GRASPING, POLE = slice(0, 3), 3, slice(4, 7)
SHELVES, WELDED = slice(7, 7 + 3 * NUM_SHELVES), slice(7 + 3 * NUM_SHELVES, STATE_DIM)
SHELF_COLOURS = np.array([(220, 40, 40), (40, 160, 40), (40, 80, 220)], dtype=np.uint8)
POLE_COLOUR, EFFECTOR_COLOUR = np.array((120, 120, 120), np.uint8), np.array((20, 20, 20), np.uint8)
FLOOR = np.array((250, 250, 245), dtype=np.uint8)


def shelf_positions(states: np.ndarray) -> np.ndarray:
    """Each shelf's XYZ, shape (..., 3, 3)."""
    states = np.asarray(states)
    return states[..., SHELVES].reshape(*states.shape[:-1], NUM_SHELVES, 3)


def sites(poles: np.ndarray) -> np.ndarray:
    """The pole's connection point for each shelf, shape (..., 3, 3), for poles (..., 3)."""
    return np.asarray(poles)[..., None, :] + SITE_OFFSETS


def _collides(poles: np.ndarray, shelves: np.ndarray, welded: np.ndarray) -> np.ndarray:
    """(n,) True where two boxes not welded together overlap: a shelf and the pole (unless the shelf is welded) or
    two shelves (unless both are)."""
    centres = np.concatenate([poles[:, None], shelves], axis=1)  # (n, 4, 3)
    halves = np.concatenate([POLE_HALF[None], np.tile(SHELF_HALF, (NUM_SHELVES, 1))])  # (4, 3)
    gaps = np.abs(centres[:, :, None] - centres[:, None, :])  # (n, 4, 4, 3)
    overlap = np.all(gaps < halves[:, None] + halves[None, :] - 1e-9, axis=-1)
    attached = np.concatenate([np.ones((len(poles), 1), bool), welded > 0.5], axis=1)
    exempt = attached[:, :, None] & attached[:, None, :]  # welded together (the pole counts as attached)
    exempt |= np.eye(1 + NUM_SHELVES, dtype=bool)
    return np.any(overlap & ~exempt, axis=(1, 2))


def step_states(states: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """The task's rule (module docstring) on a batch of states (n, 19) and actions (n, 7)."""
    states, actions = np.asarray(states, dtype=np.float64), np.asarray(actions, dtype=np.float64)
    if states.ndim != 2 or states.shape[1] != STATE_DIM or actions.shape != (len(states), 7):
        raise ValueError(f"need states of shape (n, {STATE_DIM}) and actions of shape (n, 7), got {states.shape}, "
                         f"{actions.shape}")  # fmt: skip
    actions = np.clip(actions, -1.0, 1.0)
    n = len(states)
    effector, pole = states[:, EFFECTOR], states[:, POLE]
    shelves, welded = shelf_positions(states).copy(), states[:, WELDED].copy()
    inside = np.all(np.abs(shelves - effector[:, None]) <= SHELF_HALF, axis=-1) & (welded < 0.5)
    distance = np.where(inside, np.linalg.norm(shelves - effector[:, None], axis=-1), np.inf)
    holding = (actions[:, 6] > 0) & inside.any(axis=1)
    held = np.argmin(distance, axis=1)
    new_pole = np.clip(pole + MAX_STEP * actions[:, :3], POLE_LOW, POLE_HIGH)
    new_effector = np.clip(effector + MAX_STEP * actions[:, 3:6], -HALF_EXTENT, HALF_EXTENT)
    rows = np.flatnonzero(holding)
    shelves[rows, held[rows]] = new_effector[rows]
    shelves = np.where(welded[..., None] > 0.5, sites(new_pole), shelves)
    welding = (np.linalg.norm(shelves - sites(new_pole), axis=-1) <= WELD_DISTANCE) & (welded < 0.5)
    shelves = np.where(welding[..., None], sites(new_pole), shelves)
    welded = np.maximum(welded, welding.astype(np.float64))
    still_held = holding & ~welding[np.arange(n), held]
    candidate = np.concatenate(
        [new_effector, still_held[:, None].astype(np.float64), new_pole, shelves.reshape(n, 3 * NUM_SHELVES), welded],
        axis=1,
    )
    old_shelves = shelf_positions(states)
    swept = np.zeros(n, dtype=bool)
    for fraction in SWEEP_FRACTIONS:  # the move's path, not only its end: a 0.05 step would pass through a shelf
        swept |= _collides(
            pole + fraction * (new_pole - pole), old_shelves + fraction * (shelves - old_shelves), welded
        )
    return np.where(swept[:, None], states, candidate)


def random_states(n: int, rng: np.random.Generator) -> np.ndarray:
    """Starts (module docstring): everything uniform, no overlap, no shelf within the weld distance of its site."""
    found: list[np.ndarray] = []
    while len(found) < n:
        states = np.zeros((2 * (n - len(found)) + 8, STATE_DIM))
        states[:, EFFECTOR] = rng.uniform(-HALF_EXTENT, HALF_EXTENT, size=(len(states), 3))
        states[:, POLE] = rng.uniform(POLE_LOW, POLE_HIGH, size=(len(states), 3))
        states[:, SHELVES] = rng.uniform(-HALF_EXTENT, HALF_EXTENT, size=(len(states), 3 * NUM_SHELVES))
        near = np.linalg.norm(shelf_positions(states) - sites(states[:, POLE]), axis=-1) <= WELD_DISTANCE
        free = ~_collides(states[:, POLE], shelf_positions(states), states[:, WELDED]) & ~near.any(axis=1)
        found.extend(states[free])
    return np.asarray(found[:n]).reshape(n, STATE_DIM)


def assembled_states(n: int, rng: np.random.Generator) -> np.ndarray:
    """Goal states s_f (module docstring): the pole and the effector uniform, every shelf welded onto the pole."""
    states = np.zeros((n, STATE_DIM))
    states[:, EFFECTOR] = rng.uniform(-HALF_EXTENT, HALF_EXTENT, size=(n, 3))
    states[:, POLE] = rng.uniform(POLE_LOW, POLE_HIGH, size=(n, 3))
    states[:, SHELVES] = sites(states[:, POLE]).reshape(n, 3 * NUM_SHELVES)
    states[:, WELDED] = 1.0
    return states


def _example_state(final: np.ndarray, shelf: int, rng: np.random.Generator) -> np.ndarray:
    """A random state of subtask ``shelf``'s examples: the pole at ``final``'s place with that shelf welded; each other
    shelf welded too or anywhere (even odds), and half the time the effector holding an unwelded one, so that the
    examples leave the other shelves and the grasp free (constant columns would be constrained by the fit)."""
    state = random_states(1, rng)[0]
    state[POLE] = final[POLE]
    welded = rng.random(NUM_SHELVES) < 0.5
    welded[shelf] = True
    placed = shelf_positions(state)
    placed[welded] = sites(final[POLE])[welded]
    state[SHELVES], state[WELDED] = placed.reshape(-1), welded.astype(np.float64)
    free = np.flatnonzero(~welded)
    if free.size and rng.random() < 0.5:
        state[EFFECTOR], state[GRASPING] = placed[rng.choice(free)], 1.0
    return state


def subtask_examples(size: int, seed: int) -> np.ndarray:
    """The ``ikea_shelves`` example set (module docstring): per subtask i in turn, ``size`` / 3 pairs (s, s_f), s_f an
    assembled goal state and s a random start with the pole where s_f has it and shelf i welded onto it (the other
    shelves welded or anywhere, the effector anywhere or holding one: :func:`_example_state`), shape
    (size, 2 · STATE_DIM)."""
    per_subtask, remainder = divmod(size, NUM_SHELVES)
    if remainder or per_subtask < 2:
        raise ValueError(f"{size} examples do not split into {NUM_SHELVES} subtasks of at least 2")
    rng = np.random.default_rng(seed)
    finals = assembled_states(size, rng)
    states = np.empty_like(finals)
    for row, final in enumerate(finals):
        while True:
            candidate = _example_state(final, row // per_subtask, rng)
            unwelded = candidate[WELDED] < 0.5
            near = np.linalg.norm(shelf_positions(candidate) - sites(candidate[POLE]), axis=-1) <= WELD_DISTANCE
            collides = _collides(candidate[None, POLE], shelf_positions(candidate)[None], candidate[None, WELDED])[0]
            if not collides and not np.any(near & unwelded):
                states[row] = candidate
                break
    return np.concatenate([states, finals], axis=1)


def assembly_counts(states: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """The evaluator's count (module docstring), batched over leading axes: shelves welded + pole at its goal."""
    states, goals = np.asarray(states), np.asarray(goals)
    pole_placed = np.linalg.norm(states[..., POLE] - goals[..., POLE], axis=-1) <= POLE_AT_GOAL
    return states[..., WELDED].sum(axis=-1) + pole_placed


class IkeaShelvesEnv(StateRuleTask):
    """The IKEA shelves + pole task with a goal state (module docstring)."""

    action_description = "an IKEA action is 7 finite numbers (the pole's move, the effector's move, grasp)"

    subtask_count = NUM_SHELVES

    def __init__(self, max_episode_steps: int = 100, render_mode: str | None = None, width: int = 64, height: int = 64):
        self._set_episode_settings(max_episode_steps, render_mode)
        self._set_frame_size(width, height)
        low = np.full(STATE_DIM, -HALF_EXTENT)
        low[GRASPING], low[WELDED] = 0.0, 0.0
        high = np.full(STATE_DIM, HALF_EXTENT)
        high[GRASPING], high[WELDED] = 1.0, 1.0
        self._state_space = box = gym.spaces.Box(low, high, dtype=np.float64)
        self.observation_space = gym.spaces.Dict(
            {
                "observation": box,
                "achieved_goal": box,
                "desired_goal": box,
                "subtask": gym.spaces.Box(0.0, 1.0, shape=(NUM_SHELVES,), dtype=np.float64),
            }
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(7,), dtype=np.float32)
        self.observation_names = (
            ("effector_x", "effector_y", "effector_z", "grasping", "pole_x", "pole_y", "pole_z")
            + tuple(f"shelf{index}_{axis}" for index in range(NUM_SHELVES) for axis in "xyz")
            + tuple(f"shelf{index}_welded" for index in range(NUM_SHELVES))
        )
        self.goal_names = self.observation_names
        self._state = np.zeros(STATE_DIM)
        self._goal = np.zeros(STATE_DIM)
        self._steps = 0

    def _checked_state(self, state: Any, what: str) -> np.ndarray:
        state = np.asarray(state, dtype=np.float64)
        if state.shape != (STATE_DIM,) or not np.all(np.isfinite(state)) or not self._state_space.contains(state):
            raise ValueError(
                f"an IKEA {what} is {STATE_DIM} finite numbers ({', '.join(self.observation_names)}), positions in "
                f"[−{HALF_EXTENT}, {HALF_EXTENT}] and flags in [0, 1], got "
                f"{state.tolist() if state.size < 40 else state.shape}"
            )
        return state.copy()

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return assembled_states(n, rng)

    def random_starts(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return random_states(n, rng)

    def rule(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        return step_states(states, actions)

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        """The full state distance (HER's oracle reward) and the pole's distance to its goal."""
        pole = np.linalg.norm(np.asarray(achieved_goal)[..., POLE] - np.asarray(desired_goal)[..., POLE], axis=-1)
        return {**euclidean_goal_distance(achieved_goal, desired_goal), "pole": pole}

    def _observation(self) -> dict[str, np.ndarray]:
        return {
            "observation": self._state.copy(),
            "achieved_goal": self._state.copy(),
            "desired_goal": self._goal.copy(),
            "subtask": np.eye(NUM_SHELVES)[subtask_in_focus(self._steps, self.max_episode_steps, NUM_SHELVES)],
        }

    def _info(self) -> dict[str, Any]:
        return {"assembled": float(assembly_counts(self._state, self._goal))}

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        return self.draw(self._state, self._goal)

    def draw(self, state: np.ndarray | None, goal: np.ndarray) -> np.ndarray:
        """A front view (X right, Z up): the goal's pole and shelves as outlines, then, unless ``state`` is None, the
        state's boxes filled and the effector as a dot (the evaluator's strips of test episodes)."""
        image = np.broadcast_to(FLOOR, (self.height, self.width, 3)).copy()
        scale = np.array([self.width, self.height]) / (2 * HALF_EXTENT)

        def box(centre: np.ndarray, half: np.ndarray, colour: np.ndarray, outline: bool = False) -> None:
            left, right = ((centre[0] + HALF_EXTENT + np.array([-half[0], half[0]])) * scale[0]).round().astype(int)
            top, bottom = ((HALF_EXTENT - centre[2] + np.array([-half[2], half[2]])) * scale[1]).round().astype(int)
            top, left = min(max(top, 0), self.height - 1), min(max(left, 0), self.width - 1)
            bottom, right = min(max(bottom, top + 1), self.height), min(max(right, left + 1), self.width)
            if not outline:
                image[top:bottom, left:right] = colour
                return
            image[top:bottom, [left, right - 1]] = colour
            image[[top, bottom - 1], left:right] = colour

        for picture, outline in ((goal, True), (state, False)):
            if picture is None:
                continue
            box(picture[POLE], POLE_HALF, POLE_COLOUR, outline)
            for shelf, colour in zip(shelf_positions(picture), SHELF_COLOURS):
                box(shelf, SHELF_HALF, colour, outline)
        if state is not None:
            box(state[EFFECTOR], np.full(3, 0.02), EFFECTOR_COLOUR)
        return image
