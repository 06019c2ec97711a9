"""Sawyer Push: ODAC's state-based Sawyer pushing task (thesis App. B.4.1, Table B.2), rebuilt in MuJoCo.

The thesis: state and goal are 4-D (end-effector XY, then puck XY); the action is a 2-D change in position
of at most 3 cm per axis per step; the table is 40 cm × 50 cm; the puck starts 20 cm in front of the hand;
the fixed goal puts the puck 15 cm forward and 30 cm to the right of the hand's initial position and the hand
5 cm back and 20 cm to the right of it; horizon 100. The scene is the authors' multiworld pusher
(``SawyerPushAndReachXYEasyEnv``) on goalbench's shared Sawyer scene
(``goalbench.envs.sawyer_scene``: Meta-World's arm, mocap weld, frame skip 50 × 0.002 s, settling reset).

Choices where the thesis is silent or disagrees with the authors' code:

* **Directions.** The robot's base is at the origin facing +y. "Forward"/"in front" is +y (away from the
  base) and "back" is −y; "right" is **+x**, the robot's right as it faces the table, so all four words
  are read in the robot's own frame. (The authors' image camera faces the robot from across the table, so
  in their pictures +x appears on the left. The other reading is this task mirrored through x = 0, with
  the same distances; only the arm's kinematics differ.)
* **Table**: the thesis's 40 cm × 50 cm is the area the hand moves in (the mocap box, the role of the
  authors' ``hand_low``/``hand_high``) and where starts and goals lie: x ∈ [−0.25, 0.25] (50 cm side to
  side), y ∈ [0.4, 0.8] (40 cm deep), centred on the authors' puck start column (0, 0.6). The physical
  table top (z = 0) extends 15 cm beyond it on every side, so a puck pushed past the area's edge (at most
  the fingers' reach, about 6 cm) stays on it. No rim: against a rim the hand can squeeze the puck down
  into the table, which soft contacts allow.
* **Hand start** (−0.15, 0.50): the puck's path from its start (−0.15, 0.70) to its goal (0.15, 0.65), with
  its radius and room to get behind it, then spans x ∈ [−0.21, 0.19], centred on the table. Goals: puck
  (0.15, 0.65), hand (0.05, 0.45). The authors' goals are uniform in a box; the thesis fixes one.
* **Action scale 0.03 m** (the thesis's 3 cm; the authors' code uses 0.02). The mocap moves by 0.03·a per
  axis per step, steadily within the step (see sawyer_scene); the hand follows: measured, the first step of
  a motion moves it about 0.8 of that and every later one 3.0 cm for a full action, to 1 mm.
* **Hand height**: the mocap is held at z = 0.055 (the authors drive their claw body towards 0.06); the
  hand sits about 2 mm lower under the soft weld, so the closed fingers' lower ends are about 8 mm above
  the table and push the puck (3 cm tall) below its top. The fingers are held closed to a 5 cm wide pusher
  (claws 2.5 cm either side of the hand's centre; ±1.5 cm in x, ±2.8 cm in y), narrower than the puck, so
  the puck cannot slip between them. "End effector" is the hand body, whose XY is the fingers' midpoint.
  Pushing, the hand's centre stays about 5.5 cm behind the puck's (radius plus the fingers' half-width).
* **Puck**: a free-jointed cylinder of radius 0.04, half-height 0.015, mass 0.1 with a huge rotational
  inertia (1e5) so it cannot tip (all the authors'); table friction is MuJoCo's default 1.
* **Goal distribution** (``sample_goals``, for relabelling): the hand and the puck uniform over the table
  area, independently (the authors' Easy env also ignores overlap).
* **Success** ([NS]): the 4-D distance below 0.06 m, the authors' threshold (they apply it to the sum of
  the hand and puck distances; the shared schema thresholds the 4-D distance, which is at most that sum,
  so this is at most √2 looser).
* **Randomness**: none. The thesis fixes the start and the goal and the dynamics are deterministic, so the
  seed only seeds ``np_random`` (unused); episodes differ only by the agent's actions.

Observations (float64): ``observation`` = ``achieved_goal`` = (hand x, hand y, puck x, puck y);
``desired_goal`` = (hand-goal x, y, puck-goal x, y). Reward: −‖achieved − desired‖ over the 4-D state (the
authors' ``state_distance``; vectorised over leading axes). ``info``: ``is_success``, ``hand_distance``
and ``puck_distance`` (XY distances to their goals; the authors' are 3-D and include a height offset).
Truncation at the horizon only; no termination.

Layouts (``layout``): ``"odac"`` is all of the above. ``"rig"`` is RIG's Visual Pusher under its pixels (registered
as ``goalbench/SawyerPushRIG-v1``, and through ``goalbench.envs.image_goal`` as ``goalbench/VisualPusher-v1``):
the authors' ``SawyerPushNIPS-v0`` numbers (their released code): mocap box [−0.1, 0.1] × [0.5, 0.7], 2 cm per
unit action, hand start (0, 0.5) (where their reset clips to), puck start (0, 0.6), and a new goal each reset:
hand uniform in [−0.05, 0.05] × [0.55, 0.65], puck uniform in [−0.2, 0.2] × [0.5, 0.7]. Unlike the authors',
the two are drawn at least ``MIN_START_SEPARATION`` apart, so every goal can be shown in a goal image (the
authors' set_to_goal then lets the hand shove the puck). With the hand limited to |x| ≤ 0.1, pushing moves the
puck to |x| ≲ 0.16 at most (the hand pushes from 5.5 cm behind it): goals beyond are not reachable by pushing,
as in the authors' layout. ``"rig_easy"`` is the
"slightly easier" Visual Pusher of Fig C.3 (``goalbench/SawyerPushRIGEasy-v1``, ``goalbench/VisualPusherEasy-v1``):
``"rig"`` with its goal space cut to three quarters laterally (hand goals |x| ≤ 0.0375, puck goals |x| ≤ 0.15).
``"skewfit"`` is Skew-Fit's Visual Pusher (thesis App. C.2.4, Table C.4; ``goalbench/SawyerPushSkewFit-v1``, and
``goalbench/VisualPusherSkewFit-v1`` at 48 px, App. C.2.3.5; path length 50), the authors' ``SawyerPushNIPSEasy-v0``
(``SawyerPushNIPSEasyImage48-v0`` and its rlkit launcher). Where the thesis and the authors' code differ:

* **Action** ([INCONS]): the thesis's Skew-Fit appendix says the action "commands the x, y position" of the end
  effector in [−1, 1]², its RIG chapter says "EE velocity". The authors' code (the same class for both) adds
  0.02 × the clipped action to the mocap's current position: a position *change* of at most 2 cm per axis per
  step, i.e. a velocity command. We do the same (2 cm per unit action, as ``"rig"``); [−1, 1]² is the action
  box either way.
* **Goal boxes.** Hand goals uniform in the thesis's 10 × 10 cm box, x ∈ [−0.05, 0.05], y ∈ [0.55, 0.65]; the
  authors' registration overrides its class's 10 cm to 20 cm laterally (x ∈ [−0.1, 0.1]). Skew-Fit scores the
  puck alone, so this changes only the hand in training goals and goal images. Puck goals uniform in the
  30 × 20 cm box x ∈ [−0.15, 0.15], y ∈ [0.5, 0.7] (thesis and authors agree). "Centred on the origin" is read
  as the authors' code has it: centred on (0, 0.6), the puck's start and the middle of the workspace (the robot's
  base is at the world origin, so the literal origin is under the arm). Goals are drawn with hand and puck apart
  (``MIN_START_SEPARATION``), as in ``"rig"``, so each has a goal image (the authors' sampler does not check).
* **Hand box (state space).** The thesis says the hand's *state* space is its goal box, the authors' mocap box
  is 20 × 10 cm, x ∈ [−0.1, 0.1], y ∈ [0.55, 0.65]. Neither fits this scene's pusher: along y the fingers touch
  the puck with its centre 6.8 cm from the hand's (about 7 cm measured while pushing), so with |y − 0.6| ≤ 0.05
  the hand could neither start clear of the puck at (0, 0.6) nor get behind it in y (it would have to be at
  y ≤ 0.532 to push it forward). We keep RIG's mocap box x ∈ [−0.1, 0.1], y ∈ [0.5, 0.7] (the authors' 20 cm
  laterally, 5 cm more front and back) and RIG's start, hand (0, 0.5) and puck (0, 0.6) (the authors' puck
  start; their hand's reset clips to y = 0.55, touching the puck).
  From |x| ≤ 0.1 the hand pushes the puck to |x| ≲ 0.155 and over y ∈ [0.5, 0.7], so, unlike ``"rig"``'s, every
  puck goal is reachable by pushing (the far corners by a push along each axis in turn), as the authors' Easy
  layout intends.
``"rig_two_pucks"`` is RIG's Visual Multi-Object Pusher (``goalbench/SawyerPushTwoPucks-v1``,
``goalbench/VisualMultiObjectPusher-v1``; multiworld's SawyerMultiobjectEnv): hand, goals
and two pucks in [−0.2, 0.2] × [0.5, 0.7], "each puck and respective goal ... in half of the workspace" (puck 1
left of x = 0, puck 2 right of it), the pucks placed anew at every reset (uniform in their halves, at least 9 cm
apart and 7.5 cm from the hand at (0, 0.5)); state and goal are 6-D (hand, puck 1, puck 2). The authors' pucks
there are heavier (mass 1) with low friction; ours are the same pucks as in the other layouts. All layouts use
the same scene, hand height and fingers.
``"leap"`` is LEAP's Push and Reach (thesis §4.2.2, App. D.2.2; ``goalbench/SawyerPushAndReach-v1`` and, at the
thesis's 84 px, ``goalbench/VisualPushAndReach-v1``; the hard evaluation is ``benchmark/push_and_reach.py``): the
thesis's workspace "enlarged to 40 cm × 20 cm" is the hand box x ∈ [−0.2, 0.2], y ∈ [0.5, 0.7]; 2 cm per unit
action; training starts and goals random (hand uniform in its box, puck in its own, apart). Its "invisible wall around
the puck goal space so the puck cannot reach unreachable hand locations" is four invisible boxes touching only the
puck, keeping its centre in x ∈ [−0.145, 0.145], y ∈ [0.57, 0.63] ([NS]: the box in which the hand, limited to its
own box, can still get behind the puck in every direction: 5.5 cm behind it along x, about 7 cm along y). Pressed
against a wall, the puck stops within 2 cm past its box's edge and is pushed back to it; a hand that keeps pressing
squeezes past the pinned puck (soft contacts, as against a rim: see the table above). The top-down camera (+x right,
+y up, 0.7 m above the table centre) is [NS]: the authors' camera looks at the table obliquely.

Reset options (how an evaluator pins an episode):

* ``goal``: 4-D; the hand goal and the puck goal inside their goal regions (the table area for ``odac``).
  Default: the thesis's fixed goal (``odac``), a sampled one (``rig``).
* ``start_state``: 4-D (hand XY, puck XY), inside the table area, with the hand at least 7.5 cm (puck
  radius plus the fingers' half-diagonal) from the puck so they do not overlap. Default: the thesis's
  fixed start. The arm is driven to the hand start and settles, then the puck is placed and settles (see
  sawyer_scene).
* ``present_pucks``: one boolean per puck (default all true), for RIG's variable-object test (Fig 3.6): an
  absent puck is hidden from every view, touches nothing and stays at its start, and its goal is where it is,
  so it adds nothing to any distance. Training never uses it: the state keeps its fixed length.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import gymnasium as gym
import numpy as np

from .sawyer_scene import CAMERAS, PlanarHandTask, SawyerScene, ViewCamera

TABLE_CENTRE = (0.0, 0.6)
TABLE_HALF_SIZE = (0.25, 0.20)  # the thesis's table: 50 cm side to side (x) × 40 cm deep (y)
TABLE_TOP_MARGIN = 0.15  # the physical table top extends this far beyond the table area on every side
HAND_HEIGHT = 0.055  # mocap z held fixed: the fingers' lower ends about 8 mm above the table
FINGER_HALF_GAP = 0.025  # claws held 2.5 cm either side of the hand's centre line: a 5 cm wide pusher
ACTION_SCALE = 0.03  # thesis: at most 3 cm per direction per step
PUCK_RADIUS = 0.04
PUCK_HALF_HEIGHT = 0.015
PUCK_MASS = 0.1
PUCK_ROTATIONAL_INERTIA = 1e5  # the authors': the puck cannot tip
MIN_START_SEPARATION = 0.075  # hand-puck XY distance at a start: puck radius + the pusher's half-diagonal
MIN_PUCK_SEPARATION = 0.09  # puck-puck XY distance at a start: two radii and 1 cm ([NS]; the authors' spacing 0.06)
SUCCESS_DISTANCE = 0.06  # the authors' threshold (see the module docstring); [NS] in the thesis

HAND_START = np.array([-0.15, 0.50])
PUCK_START = HAND_START + np.array([0.0, 0.20])  # 20 cm in front of the hand
HAND_GOAL = HAND_START + np.array([0.20, -0.05])  # 5 cm back, 20 cm right
PUCK_GOAL = HAND_START + np.array([0.30, 0.15])  # 15 cm forward, 30 cm right
START_STATE = np.concatenate([HAND_START, PUCK_START])
DESIRED_GOAL = np.concatenate([HAND_GOAL, PUCK_GOAL])

TABLE_LOW = np.array(TABLE_CENTRE) - np.array(TABLE_HALF_SIZE)  # the mocap box in XY; starts and goals
TABLE_HIGH = np.array(TABLE_CENTRE) + np.array(TABLE_HALF_SIZE)
_TOLERANCE = 1e-9  # slack for region checks on points built from offsets in floating point


Box = tuple[np.ndarray, np.ndarray]


@dataclass(frozen=True)
class PushLayout:
    """Where the hand moves, where starts and goals may lie, and how the task picks its goal."""

    hand_box: Box  # the mocap box in XY: where the hand can go and start
    puck_boxes: tuple[Box, ...]  # where each puck may start (one box per puck)
    hand_goal_box: Box
    puck_goal_boxes: tuple[Box, ...]
    start_state: np.ndarray  # hand XY, then each puck's XY: the default start
    fixed_goal: np.ndarray | None  # the one commanded goal, or None: each reset samples one (sample_goals)
    action_scale: float
    # Goals whose objects overlap cannot be shown in a goal image: True samples only separated ones.
    separated_goals: bool
    view_camera: ViewCamera
    # True: each reset places the pucks anew, uniform in their boxes and apart (the hand at its start).
    random_puck_starts: bool = False
    # True (with random_puck_starts): the hand starts anew too, uniform in its box, apart from the pucks.
    random_hand_starts: bool = False
    # True: invisible walls, touching the pucks only, keep each puck's centre inside its box.
    puck_walls: bool = False

    @property
    def pucks(self) -> int:
        return len(self.puck_boxes)

    @property
    def state_dim(self) -> int:
        return 2 + 2 * self.pucks


_TABLE = (TABLE_LOW, TABLE_HIGH)
_RIG_AREA = (np.array([-0.2, 0.5]), np.array([0.2, 0.7]))
_LEFT_HALF, _RIGHT_HALF = (np.array([-0.2, 0.5]), np.array([0.0, 0.7])), (np.array([0.0, 0.5]), np.array([0.2, 0.7]))
_RIG = PushLayout(
    hand_box=(np.array([-0.1, 0.5]), np.array([0.1, 0.7])),
    puck_boxes=(_RIG_AREA,),
    hand_goal_box=(np.array([-0.05, 0.55]), np.array([0.05, 0.65])),
    puck_goal_boxes=(_RIG_AREA,),
    start_state=np.array([0.0, 0.5, 0.0, 0.6]),
    fixed_goal=None,
    action_scale=0.02,
    separated_goals=True,
    view_camera=CAMERAS["sawyer_init_camera_zoomed_in"],
)
LAYOUTS = {
    # ODAC's Sawyer Push (module docstring): the thesis's table, start and goal.
    "odac": PushLayout(
        hand_box=_TABLE,
        puck_boxes=(_TABLE,),
        hand_goal_box=_TABLE,
        puck_goal_boxes=(_TABLE,),
        start_state=START_STATE,
        fixed_goal=DESIRED_GOAL,
        action_scale=ACTION_SCALE,
        separated_goals=False,
        view_camera=CAMERAS["sawyer_init_camera_zoomed_in"],
    ),
    # RIG's Visual Pusher under the pixels (the authors' multiworld SawyerPushNIPS-v0): mocap box
    # [−0.1, 0.1] × [0.5, 0.7], hand goals [−0.05, 0.05] × [0.55, 0.65], puck goals [−0.2, 0.2] × [0.5, 0.7],
    # the hand starting where the authors' reset clips to, (0, 0.5), the puck always at (0, 0.6), 2 cm per step.
    "rig": _RIG,
    # Fig C.3's "slightly easier" Visual Pusher: RIG's, with the goal space cut to three quarters laterally (x),
    # hand goals |x| <= 0.0375 and puck goals |x| <= 0.15 (App. C.1.1.3).
    "rig_easy": replace(
        _RIG,
        hand_goal_box=(np.array([-0.0375, 0.55]), np.array([0.0375, 0.65])),
        puck_goal_boxes=((np.array([-0.15, 0.5]), np.array([0.15, 0.7])),),
    ),
    # Skew-Fit's Visual Pusher (thesis App. C.2.4; the authors' multiworld SawyerPushNIPSEasy-v0): the
    # thesis's 10 × 10 cm hand goals (RIG's) and 30 × 20 cm puck goals around the puck's start column, in RIG's
    # mocap box (module docstring: "skewfit"); the authors' start and 2 cm per unit action.
    "skewfit": replace(_RIG, puck_goal_boxes=((np.array([-0.15, 0.5]), np.array([0.15, 0.7])),)),
    # RIG's Visual Multi-Object Pusher (the authors' multiworld SawyerMultiobjectEnv): hand and pucks in
    # [−0.2, 0.2] × [0.5, 0.7], "each puck and respective goal ... in half of the workspace": puck 1 and its goal
    # in the left half (x ≤ 0), puck 2 and its goal in the right half; the pucks start anew at every reset.
    "rig_two_pucks": PushLayout(
        hand_box=_RIG_AREA,
        puck_boxes=(_LEFT_HALF, _RIGHT_HALF),
        hand_goal_box=_RIG_AREA,
        puck_goal_boxes=(_LEFT_HALF, _RIGHT_HALF),
        start_state=np.array([0.0, 0.5, -0.1, 0.65, 0.1, 0.65]),
        fixed_goal=None,
        action_scale=0.02,
        separated_goals=True,
        view_camera=CAMERAS["sawyer_init_camera_zoomed_in"],
        random_puck_starts=True,
    ),
}
# LEAP's Push and Reach (thesis §4.2.2, App. D.2.2; module docstring: "leap"): the hand in the 40 × 20 cm workspace,
# the puck kept by invisible walls where the hand can get behind it in every direction.
LEAP_HAND_BOX = (np.array([-0.2, 0.5]), np.array([0.2, 0.7]))
LEAP_PUCK_BOX = (np.array([-0.145, 0.57]), np.array([0.145, 0.63]))
LAYOUTS["leap"] = PushLayout(
    hand_box=LEAP_HAND_BOX,
    puck_boxes=(LEAP_PUCK_BOX,),
    hand_goal_box=LEAP_HAND_BOX,
    puck_goal_boxes=(LEAP_PUCK_BOX,),
    start_state=np.array([0.0, 0.5, 0.0, 0.6]),
    fixed_goal=None,
    action_scale=0.02,
    separated_goals=True,
    view_camera=ViewCamera((0.0, 0.6, 0.0), 0.7, -90.0, 90.0),  # top-down, +x right, +y up; [NS]
    random_puck_starts=True,
    random_hand_starts=True,
    puck_walls=True,
)
PUCK_COLOURS = (".15 .3 .85 1", ".9 .5 .1 1")  # blue, orange


def puck_names(pucks: int) -> list[str]:
    """Body and joint names of the pucks: ``puck`` when there is one (ODAC's), ``puck_1``... otherwise."""
    return ["puck"] if pucks == 1 else [f"puck_{index + 1}" for index in range(pucks)]


def _objects_xml(pucks: int, puck_walls: Box | None = None) -> str:
    """The pucks, their goal sites and the hand's; with ``puck_walls``, four invisible boxes whose inner faces keep
    a puck's centre in that box (contype/conaffinity bit 2: they touch the pucks, which then carry bit 2 as well,
    and nothing else)."""
    collision = ' contype="3" conaffinity="3"' if puck_walls is not None else ""
    bodies = "".join(
        f"""
<body name="{name}" pos="{TABLE_CENTRE[0] + 0.1 * index} {TABLE_CENTRE[1]} {PUCK_HALF_HEIGHT}">
  <freejoint name="{name}"/>
  <inertial pos="0 0 0" mass="{PUCK_MASS}" diaginertia="{PUCK_ROTATIONAL_INERTIA} {PUCK_ROTATIONAL_INERTIA} {PUCK_ROTATIONAL_INERTIA}"/>
  <geom name="{name}" type="cylinder" size="{PUCK_RADIUS} {PUCK_HALF_HEIGHT}" rgba="{PUCK_COLOURS[index]}"{collision}/>
</body>
<site name="{name}_goal" type="cylinder" pos="0 0 0.001" size="{PUCK_RADIUS} 0.001" rgba=".2 .8 .2 .6"/>"""
        for index, name in enumerate(puck_names(pucks))
    )
    hand_goal = f'\n<site name="hand_goal" pos="0 0 {HAND_HEIGHT}" size="0.015" rgba=".9 .2 .2 .6"/>\n'
    return bodies + hand_goal + ("" if puck_walls is None else _puck_walls_xml(puck_walls))


def _puck_walls_xml(box: Box) -> str:
    low, high = box[0] - PUCK_RADIUS, box[1] + PUCK_RADIUS  # the walls' inner faces
    centre, half, thickness = (low + high) / 2, (high - low) / 2, 0.03
    walls = (
        ((centre[0], low[1] - thickness), (half[0] + 2 * thickness, thickness)),
        ((centre[0], high[1] + thickness), (half[0] + 2 * thickness, thickness)),
        ((low[0] - thickness, centre[1]), (thickness, half[1])),
        ((high[0] + thickness, centre[1]), (thickness, half[1])),
    )
    return "".join(
        f'<geom name="puck_wall_{index}" type="box" pos="{x} {y} {PUCK_HALF_HEIGHT}" size="{hx} {hy} '
        f'{2 * PUCK_HALF_HEIGHT}" contype="2" conaffinity="2" rgba="0 0 0 0"/>\n'
        for index, ((x, y), (hx, hy)) in enumerate(walls)
    )


def separated(state: np.ndarray) -> np.ndarray:
    """Whether the hand is at least ``MIN_START_SEPARATION`` from every puck and the pucks at least
    ``MIN_PUCK_SEPARATION`` from each other, for states (..., 2 + 2k)."""
    points = np.asarray(state).reshape(*np.shape(state)[:-1], -1, 2)
    distance = np.linalg.norm(points[..., :, None, :] - points[..., None, :, :], axis=-1)
    pucks = points.shape[-2] - 1
    hand_ok = np.all(distance[..., 0, 1:] >= MIN_START_SEPARATION - _TOLERANCE, axis=-1)
    pair = distance[..., 1:, 1:] + np.eye(pucks) * 1e9  # a puck's distance to itself does not count
    return hand_ok & np.all(pair >= MIN_PUCK_SEPARATION - _TOLERANCE, axis=(-2, -1))


def _inside(points: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    return np.all((points >= low - _TOLERANCE) & (points <= high + _TOLERANCE), axis=-1)


class SawyerPushEnv(PlanarHandTask):
    """ODAC's Sawyer Push: push the puck to its goal, then bring the hand to its goal (module docstring)."""

    RESET_OPTIONS = ("goal", "start_state", "present_pucks")

    def __init__(
        self,
        max_episode_steps: int,
        render_mode: str | None = None,
        width: int = 128,
        height: int = 128,
        layout: str = "odac",
    ) -> None:
        self._set_view_settings(max_episode_steps, render_mode, width, height)
        if layout not in LAYOUTS:
            raise ValueError(f"unknown layout {layout!r}; layouts: {sorted(LAYOUTS)}")
        self.layout = LAYOUTS[layout]
        self.view_camera = self.layout.view_camera
        hand_low, hand_high = self.layout.hand_box
        self.scene = SawyerScene(
            _objects_xml(self.layout.pucks, self.layout.puck_boxes[0] if self.layout.puck_walls else None),
            mocap_low=np.r_[hand_low, HAND_HEIGHT],
            mocap_high=np.r_[hand_high, HAND_HEIGHT],
            rest_hand_position=np.r_[self.layout.start_state[:2], HAND_HEIGHT],
            action_scale=self.layout.action_scale,
            finger_half_gap=FINGER_HALF_GAP,
            table_centre=TABLE_CENTRE,
            table_half_size=tuple(np.array(TABLE_HALF_SIZE) + TABLE_TOP_MARGIN),
        )
        self.pucks = puck_names(self.layout.pucks)
        self.coverage_dims = tuple(range(2, 2 + 2 * len(self.pucks)))  # the pucks' XY (goal coverage, GoalTask)
        # Hand and pucks stay on the physical table top: the hand by the mocap box, the pucks by their size.
        top, points = np.array(TABLE_HALF_SIZE) + TABLE_TOP_MARGIN, 1 + self.layout.pucks
        state = gym.spaces.Box(
            np.tile(np.array(TABLE_CENTRE) - top, points),
            np.tile(np.array(TABLE_CENTRE) + top, points),
            dtype=np.float64,
        )
        self.observation_space = gym.spaces.Dict({"observation": state, "achieved_goal": state, "desired_goal": state})
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.start_state = self.layout.start_state.copy()
        fixed = self.layout.fixed_goal
        self.desired_goal = None if fixed is None else fixed.copy()
        self._steps = 0
        self.reset()

    # --- GoalTask contract ----------------------------------------------------------------------------

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        """The whole state's distance and, as the authors log them, the hand's and each puck's XY distances."""
        achieved, desired = np.broadcast_arrays(
            np.asarray(achieved_goal, dtype=np.float64), np.asarray(desired_goal, dtype=np.float64)
        )
        dim = self.layout.state_dim
        if achieved.shape[-1:] != (dim,):
            raise ValueError(
                f"goals must have a last axis of size {dim} (hand XY, then each puck's XY), got shape {achieved.shape}"
            )
        difference = achieved - desired
        parts = {"distance": np.linalg.norm(difference, axis=-1), "hand": np.linalg.norm(difference[..., :2], axis=-1)}
        for index, name in enumerate(self.pucks):
            parts[name] = np.linalg.norm(difference[..., 2 + 2 * index : 4 + 2 * index], axis=-1)
        return parts

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` goals of the layout's distribution (``sample_layout_goals``), shape (n, 2 + 2 × pucks)."""
        return sample_layout_goals(self.layout, n, rng)

    def evaluation_state(self) -> dict[str, np.ndarray]:
        return {
            "achieved_goal": self._state(),
            "desired_goal": self._goal.copy(),
            "hand_position": self.scene.hand_position(),
            **{f"{name}_position": self.scene.body_position(name) for name in self.pucks},
        }

    def view_start_for_goal(self, goal: np.ndarray) -> np.ndarray:
        """The start state that shows ``goal`` achieved: hand and pucks at their goals (how goal images are made);
        a goal whose objects overlap cannot be shown and is refused."""
        goal = self._checked_goal(goal)
        return self._checked_start(goal, "goal (as the state shown in its image)")

    # --- Gymnasium API --------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = self._reset_options(options)
        if "goal" in options:
            goal = self._checked_goal(options["goal"])
        elif self.desired_goal is not None:
            goal = self.desired_goal.copy()
        else:
            goal = self.sample_goals(1, self.np_random)[0]
        if "start_state" in options:
            start = self._checked_start(options["start_state"])
        elif self.layout.random_puck_starts:
            start = sample_puck_starts(self.layout, 1, self.np_random)[0]
        else:
            start = self.start_state.copy()
        present = self._checked_presence(options.get("present_pucks"))
        for index, name in enumerate(self.pucks):
            self.scene.set_object_shown(name, bool(present[index]))
            if not present[index]:  # an absent puck's goal is where it stays: no distance to cover
                goal = goal.copy()
                goal[2 + 2 * index : 4 + 2 * index] = start[2 + 2 * index : 4 + 2 * index]
        self._goal = goal
        self.scene.set_site_position("hand_goal", np.r_[goal[:2], HAND_HEIGHT])
        placed = {}
        for index, name in enumerate(self.pucks):
            self.scene.set_site_position(f"{name}_goal", np.r_[goal[2 + 2 * index : 4 + 2 * index], 0.001])
            placed[name] = np.r_[start[2 + 2 * index : 4 + 2 * index], PUCK_HALF_HEIGHT, 1.0, 0.0, 0.0, 0.0]
        self.scene.reset(np.r_[start[:2], HAND_HEIGHT], placed)
        self._steps = 0
        return self._observation(), self._info()

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        return self.scene.render(self.width, self.height)

    # --- internals -----------------------------------------------------------------------------------

    def _state(self) -> np.ndarray:
        return np.concatenate(
            [self.scene.hand_position()[:2], *(self.scene.body_position(name)[:2] for name in self.pucks)]
        )

    def _observation(self) -> dict[str, np.ndarray]:
        state = self._state()
        return {"observation": state, "achieved_goal": state.copy(), "desired_goal": self._goal.copy()}

    def _info(self) -> dict[str, Any]:
        components = self.goal_distance(self._state(), self._goal)
        return {
            "is_success": bool(components["distance"] < SUCCESS_DISTANCE),
            **{f"{name}_distance": float(components[name]) for name in ("hand", *self.pucks)},
        }

    def _checked_point(self, value: Any, name: str, hand_box: Box, puck_boxes: tuple[Box, ...]) -> np.ndarray:
        point = np.asarray(value, dtype=np.float64)
        dim = self.layout.state_dim
        if point.shape != (dim,) or not np.all(np.isfinite(point)):
            layout = "hand x, hand y, puck x, puck y" if dim == 4 else "hand XY, then each puck's XY"
            raise ValueError(f"reset option {name!r} must be a finite {dim}-D point ({layout}), got {value!r}")
        inside = _inside(point[:2], *hand_box) and all(
            _inside(point[2 + 2 * index : 4 + 2 * index], *box) for index, box in enumerate(puck_boxes)
        )
        if not inside:
            pucks = "; ".join(f"{puck} XY in {_box_text(box)}" for puck, box in zip(self.pucks, puck_boxes))
            raise ValueError(
                f"reset option {name!r} {point.tolist()} is outside its region: the hand XY must lie in "
                f"{_box_text(hand_box)} and the {pucks}"
            )
        return point.copy()

    def _checked_presence(self, value: Any) -> np.ndarray:
        if value is None:
            return np.ones(len(self.pucks), dtype=bool)
        present = np.asarray(value)
        if present.shape != (len(self.pucks),) or present.dtype != bool:
            raise ValueError(
                f"reset option 'present_pucks' must be {len(self.pucks)} booleans (one per puck: "
                f"{self.pucks}), got {value!r}"
            )
        return present

    def _checked_goal(self, value: Any) -> np.ndarray:
        return self._checked_point(value, "goal", self.layout.hand_goal_box, self.layout.puck_goal_boxes)

    def _checked_start(self, value: Any, name: str = "start_state") -> np.ndarray:
        boxes = (
            (self.layout.hand_goal_box, self.layout.puck_goal_boxes)
            if name != "start_state"
            else (self.layout.hand_box, self.layout.puck_boxes)
        )
        start = self._checked_point(value, name, *boxes)
        if not separated(start):
            gaps = np.linalg.norm(start[2:].reshape(-1, 2) - start[:2], axis=1)
            raise ValueError(
                f"reset option {name!r} {start.tolist()} puts the hand {gaps.min():.3f} m from a puck; it "
                f"needs at least {MIN_START_SEPARATION} m so the fingers do not overlap it (and pucks "
                f"{MIN_PUCK_SEPARATION} m from each other)"
            )
        return start


def _uniform_separated(lows: np.ndarray, highs: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` states uniform in the box [lows, highs] whose objects are apart (``separated``), by rejection."""
    kept = np.zeros((0, len(lows)))
    while len(kept) < n:
        drawn = rng.uniform(lows, highs, size=(2 * (n - len(kept)) + 8, len(lows)))
        kept = np.concatenate([kept, drawn[separated(drawn)]])
    return kept[:n]


def sample_layout_goals(layout: PushLayout, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` goals, shape (n, 2 + 2k): the hand uniform over its goal box and each puck over its own, independently;
    with ``separated_goals``, only goals whose objects are apart (``separated``; rejection sampling)."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"n must be a non-negative integer, got {n!r}")
    boxes = (layout.hand_goal_box, *layout.puck_goal_boxes)
    low, high = np.concatenate([box[0] for box in boxes]), np.concatenate([box[1] for box in boxes])
    if not layout.separated_goals:
        return rng.uniform(low, high, size=(int(n), len(low)))
    return _uniform_separated(low, high, int(n), rng)


def sample_puck_starts(layout: PushLayout, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` starts: the hand at the layout's start, each puck uniform in its box, all apart, shape (n, 2 + 2k)."""
    hand_low, hand_high = layout.hand_box if layout.random_hand_starts else (layout.start_state[:2],) * 2
    low = np.concatenate([hand_low, *(box[0] for box in layout.puck_boxes)])
    high = np.concatenate([hand_high, *(box[1] for box in layout.puck_boxes)])
    return _uniform_separated(low, high, n, rng)


def _box_text(box: Box) -> str:
    low, high = box
    return f"x ∈ [{low[0]:.2f}, {high[0]:.2f}], y ∈ [{low[1]:.2f}, {high[1]:.2f}]"
