"""The Sawyer arm scene shared by goalbench's Sawyer tasks: arm, mocap control, table, settling reset.

The thesis's Sawyer tasks (ODAC's Sawyer Push; later RIG's and Skew-Fit's visual reacher, pusher, door and
pickup) all use the authors' multiworld control scheme (their released Sawyer base env), rebuilt here in MuJoCo:

* **Arm.** Meta-World's 7-DoF Sawyer model with its two-finger gripper (``xyz_base.xml`` and its mesh
  assets, an installed dependency), included at run time into an MJCF scene written here. The arm joints
  are unactuated: the arm is moved only through a **mocap body welded to the hand** (``solref 0.01 1``,
  multiworld's ``shared_config`` weld), with the weld's relative pose the identity (as multiworld's
  ``reset_mocap_welds`` sets it), so the mocap pose *is* the commanded hand pose. The hand points straight
  down (mocap quaternion (1, 0, 1, 0) normalised, multiworld's).
* **Gravity compensation** of every arm body. The soft weld alone lets the heavy, unactuated arm sag about
  1 cm and fall through its one redundant (null-space) degree of freedom; a real Sawyer compensates
  gravity too. With it the hand holds its commanded height to about 2 mm. The redundant degree of freedom
  still creeps slowly after large moves (joint speeds up to about 0.1 rad/s, decaying), which leaves the
  hand where it is. Meta-World's shoulder limit (``right_j1`` ≤ −0.5) is reached in much of a table-height
  workspace; at y ≈ 0.8 the hand then lags the mocap by 2-3 mm for a few steps.
* **Fingers** are held by two stiff position servos at a fixed opening (``finger_half_gap``: distance of
  each claw from the hand's centre line, symmetric, so the pads' midpoint is the hand's XY).
* **Control** (multiworld's ``SawyerXYZEnv``): an action in [−1, 1] per axis is clipped, multiplied by
  ``action_scale`` (metres), added to the *mocap's* current position and clipped into the mocap box
  ``[mocap_low, mocap_high]``; the control step then runs ``FRAME_SKIP`` = 50 physics steps of
  ``TIMESTEP`` = 0.002 s (0.1 s). A box whose low and high z are equal holds the hand at that height, which
  is how planar tasks fix the hand height (multiworld instead adds a scaled z correction to the action; an
  exact mocap height does the same without the slow creep).
* **Steady motion within a step** (a departure from multiworld, which sets the mocap once per step): the
  mocap moves to the step's target in ``MOCAP_INCREMENTS`` = 10 equal increments, one every 5 physics
  steps. With a single jump the stiff weld pulls the hand to its target within about 0.03 s, at about
  1 m/s, and it strikes a light object so that it bounces up to 8 cm ahead of the hand (measured with the
  0.1 kg puck); with increments the hand moves at the commanded speed (0.3 m/s for 3 cm per step) and
  pushes the object along. The hand trails the mocap by about one increment while moving: the first step
  of a motion covers about 0.8 of the commanded displacement, every later one all of it (to 1 mm), and
  the remaining 5 mm come in the step after the motion stops (measured; see tests/test_sawyer_push.py).
* **Table**: a box whose top is the plane z = 0 (multiworld's pusher table since Feb 2019), with no rim
  (a rim lets the hand squeeze an object into the table against it). The arm's base is at the origin,
  facing +y.
* **Reset** (deterministic, physical, not a qpos write of the final pose): the scene resets MuJoCo's data,
  puts the arm in its rest configuration, then *drives the mocap* from the rest hand position to the
  requested start in steps no larger than one full action, and lets the arm settle for ``ARM_SETTLE_STEPS``
  control steps. Contacts are off during that drive, so the hand's path never disturbs the objects;
  afterwards every object joint is put back at its model default (or the task's requested pose) with zero
  velocity, contacts are on again, and the whole scene settles for ``OBJECT_SETTLE_STEPS`` control steps.
  The rest configuration itself is found once, at construction, by driving the hand from the model's
  zero joint angles to ``rest_hand_position`` the same way (multiworld instead writes fixed joint angles
  ``init_angles``; settling into them from the model is the same idea without hand-copied numbers).

Rendering uses a fixed top-down camera ``top`` (image right = +x, image up = +y) over the table, or any
camera a task adds (headless backend: ``envs/headless_gl.py``).

Agent views (``render_view``, the images an image-based method sees) come from the authors' free cameras
(``CAMERAS``: lookat, distance, elevation and azimuth as multiworld's camera functions set them), never show
sites (goal markers; multiworld's ImageEnv hides them too) and are rendered fast: no multisampling, shadows,
reflections or skybox, and the arm's meshes decimated from 66k to about 6k faces (``simplify_view_meshes``: the
same poses, coarser outlines). MuJoCo's defaults draw the meshes' 66k faces again in the shadow and reflection
passes, which dominate a small frame's cost on a software renderer (``goalbench-bench render`` measures both). Images are stored top row first; the authors' mujoco-py images
were bottom-up (upside down), which changes nothing a method can learn.
"""

from __future__ import annotations

import copy
import hashlib
from abc import abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from typing import Any

import mujoco
import numpy as np

from .core import GoalTask
from .goal_sets import load_goal_set
from .renderers import open_renderer

TIMESTEP = 0.002  # multiworld's pusher XMLs and shared_config
FRAME_SKIP = 50  # physics steps per control step: 0.1 s per step
MOCAP_INCREMENTS = 10  # the mocap reaches a step's target in 10 increments of 5 physics steps (see above)
WELD_SOLREF = "0.01 1"  # multiworld shared_config's mocap weld
HAND_DOWN_QUATERNION = np.array([1.0, 0.0, 1.0, 0.0]) / np.sqrt(2.0)  # gripper pointing down (multiworld's)
ARM_JOINTS = tuple(f"right_j{index}" for index in range(7))
FINGER_JOINTS = ("r_close", "l_close")  # Meta-World's claw slides; the right one closes along +y, the left along −y
CLAW_OFFSET = 0.05  # each claw's distance from the hand's centre line when open (xyz_base.xml)
FINGER_SERVO_GAIN = 400.0  # Meta-World's finger servos' kp
ARM_SETTLE_STEPS = 10  # control steps the arm settles at its start before the objects are placed
OBJECT_SETTLE_STEPS = 2  # control steps the placed objects settle on the table (contacts form)
REST_SETTLE_STEPS = 50  # control steps the rest configuration settles at construction (from zero angles)
_ARM_ROOT_BODY = "right_arm_base_link"  # every body below it is the moving arm (gravity compensated)
_CLAW_BODIES = ("rightclaw", "rightpad", "leftclaw", "leftpad")


@dataclass(frozen=True)
class HandBox:
    """A box geom fixed to the hand (the door task's hook), placed in a frame at the hand's centre with the
    world's axes when the hand points down: ``position`` and ``half_size`` in metres along world x, y, z."""

    name: str
    position: tuple[float, float, float]
    half_size: tuple[float, float, float]
    rgba: tuple[float, float, float, float] = (0.2, 0.2, 0.2, 1.0)


@dataclass(frozen=True)
class ViewCamera:
    """A free camera as multiworld's camera functions set it: the point looked at, the distance to it and the
    elevation and azimuth in degrees (MuJoCo's free-camera convention, the same as mujoco-py's)."""

    lookat: tuple[float, float, float]
    distance: float
    elevation: float
    azimuth: float

    def mjv_camera(self) -> mujoco.MjvCamera:
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.lookat[:] = self.lookat
        camera.distance, camera.elevation, camera.azimuth = self.distance, self.elevation, self.azimuth
        return camera


# The authors' cameras (their released multiworld pusher and reacher envs), by multiworld's names.
CAMERAS = {
    "sawyer_xyz_reacher_camera_v0": ViewCamera((0.0, 0.85, 0.3), 0.4, -35.0, 270.0),
    "sawyer_init_camera_zoomed_in": ViewCamera((0.0, 0.85, 0.2), 0.3, -45.0, 270.0),
}
# Render passes an agent view skips: they cost most of a frame on a software renderer and add nothing a
# method needs to see.
_SKIPPED_PASSES = (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION, mujoco.mjtRndFlag.mjRND_SKYBOX)
# Faces per arm mesh in agent views, the decimation's target (the full meshes have 2.4k-13.5k each, 66k in all:
# 90% of a frame's cost on a software renderer).
VIEW_MESH_FACES = 400


def simplify_view_meshes(model: mujoco.MjModel, max_faces: int) -> None:
    """Replace, in place, every mesh of ``model`` that has more than ``max_faces`` faces by a quadric-error
    decimation of it (``fast_simplification``) aiming at ``max_faces`` (meshes with open borders keep more: the
    arm's 66k faces become about 6k), with smooth vertex normals.

    The decimated mesh is written into the start of the mesh's own rows of ``mesh_vert``/``mesh_face``/
    ``mesh_normal`` in the compiled mesh frame, so every geom keeps its pose and the model can still render the
    states of the full model's ``MjData``. Only for a model that is rendered, never simulated (collision data
    is left as it was). Call before a renderer is made from it: renderers upload meshes once."""
    for mesh in range(model.nmesh):
        faces = int(model.mesh_facenum[mesh])
        if faces <= max_faces:
            continue
        vertex_start, face_start = model.mesh_vertadr[mesh], model.mesh_faceadr[mesh]
        vertices = model.mesh_vert[vertex_start : vertex_start + model.mesh_vertnum[mesh]]
        triangles = model.mesh_face[face_start : face_start + faces]
        vertices, normals, triangles = _decimated(vertices, triangles, max_faces)
        normal_start = model.mesh_normaladr[mesh]
        model.mesh_vert[vertex_start : vertex_start + len(vertices)] = vertices
        model.mesh_normal[normal_start : normal_start + len(vertices)] = normals
        model.mesh_face[face_start : face_start + len(triangles)] = triangles
        model.mesh_facenormal[face_start : face_start + len(triangles)] = triangles
        model.mesh_vertnum[mesh] = model.mesh_normalnum[mesh] = len(vertices)
        model.mesh_facenum[mesh] = len(triangles)


# Scenes already built and settled in this process (model, settled data, agent-view model), by what builds them.
_SETTLED_SCENES: dict[tuple[Any, ...], tuple[mujoco.MjModel, mujoco.MjData, mujoco.MjModel]] = {}
# Decimations already made in this process, by the mesh's bytes and the face target: every scene (a run builds
# several, for training and evaluation) has the same arm, and decimating it is most of a scene's construction.
_DECIMATIONS: dict[bytes, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def _decimated(
    vertices: np.ndarray, triangles: np.ndarray, max_faces: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The decimated mesh's vertices, smooth vertex normals and triangles (read-only arrays, shared between
    the scenes that use the same mesh)."""
    key = hashlib.sha256(vertices.tobytes() + triangles.tobytes() + str(max_faces).encode()).digest()
    if key not in _DECIMATIONS:
        import fast_simplification  # only agent views need it

        faces = len(triangles)
        # a 2-tuple: the third entry (the collapses) comes only with return_collapses=True
        decimated, kept = fast_simplification.simplify(vertices.astype(np.float64), triangles, 1.0 - max_faces / faces)  # pyright: ignore[reportAssignmentType]
        corners = decimated[kept]
        face_normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])  # area-weighted
        normals = np.zeros_like(decimated)
        for corner in range(3):
            np.add.at(normals, kept[:, corner], face_normals)
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
        for array in (decimated, normals, kept):
            array.setflags(write=False)
        _DECIMATIONS[key] = (decimated, normals, kept)
    return _DECIMATIONS[key]


def _metaworld_assets() -> str:
    return str(resources.files("metaworld") / "assets")


def scene_xml(
    objects_xml: str,
    *,
    table_centre: tuple[float, float],
    table_half_size: tuple[float, float],
    table_top: float = 0.0,
    timestep: float = TIMESTEP,
    weld_solref: str = WELD_SOLREF,
) -> str:
    """The MJCF of the shared scene with ``objects_xml`` (worldbody elements of the task) added."""
    assets = _metaworld_assets()
    cx, cy = table_centre
    hx, hy = table_half_size
    return f"""
<mujoco model="goalbench_sawyer">
  <compiler angle="radian" meshdir="{assets}/sawyer_xyz"/>
  <option timestep="{timestep}"/>
  <include file="{assets}/objects/assets/xyz_base_dependencies.xml"/>
  <visual><headlight ambient="0.5 0.5 0.5"/></visual>
  <worldbody>
    <light directional="true" pos="0 0 2" dir="0 0 -1" diffuse=".5 .5 .5"/>
    <camera name="top" pos="{cx} {cy} 1.1" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <include file="{assets}/objects/assets/xyz_base.xml"/>
    <geom name="table" type="box" pos="{cx} {cy} {table_top - 0.02}" size="{hx} {hy} 0.02" rgba=".75 .72 .62 1"/>
    {objects_xml}
  </worldbody>
  <equality>
    <weld name="mocap_weld" body1="mocap" body2="hand" relpose="0 0 0 1 0 0 0" solref="{weld_solref}"/>
  </equality>
  <actuator>
    <position name="right_finger" joint="r_close" kp="{FINGER_SERVO_GAIN}" ctrlrange="-1 1"/>
    <position name="left_finger" joint="l_close" kp="{FINGER_SERVO_GAIN}" ctrlrange="-1 1"/>
  </actuator>
</mujoco>"""


def _finger_positions(finger_half_gap: float) -> np.ndarray:
    """The claw slides' positions (right, left) that put each claw ``finger_half_gap`` from the hand's centre
    line, the gap clipped to what the claws reach ([CLAW_OFFSET − 0.03, CLAW_OFFSET])."""
    gap = float(np.clip(finger_half_gap, CLAW_OFFSET - 0.03, CLAW_OFFSET))
    return np.array([CLAW_OFFSET - gap, gap - CLAW_OFFSET])


def _compiled_with_hand_boxes(xml: str, hand_boxes: tuple[HandBox, ...]) -> mujoco.MjModel:
    """The scene ``xml`` compiled with ``hand_boxes`` fixed to the hand, in a frame that has the world's axes
    when the hand points down (``HAND_DOWN_QUATERNION``), so the boxes are given as a task sees them."""
    spec = mujoco.MjSpec.from_string(xml)
    w, x, y, z = HAND_DOWN_QUATERNION
    frame = spec.body("hand").add_body(name="hand_attachment", quat=[w, -x, -y, -z])
    for box in hand_boxes:
        frame.add_geom(
            name=box.name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=list(box.position),
            size=list(box.half_size),
            rgba=list(box.rgba),
            mass=0.01,
            contype=1,
            conaffinity=1,
        )
    return spec.compile()


class SawyerScene:
    """Meta-World's Sawyer arm moved through a welded mocap body over a table, with a deterministic settling
    reset (see the module docstring). Tasks add their objects as MJCF and read positions from ``data``."""

    def __init__(
        self,
        objects_xml: str,
        *,
        mocap_low: np.ndarray,
        mocap_high: np.ndarray,
        rest_hand_position: np.ndarray,
        action_scale: float,
        finger_half_gap: float,
        table_centre: tuple[float, float],
        table_half_size: tuple[float, float],
        table_top: float = 0.0,
        timestep: float = TIMESTEP,
        weld_solref: str = WELD_SOLREF,
        hand_boxes: tuple[HandBox, ...] = (),
        claws: bool = True,
    ) -> None:
        self.mocap_low = np.asarray(mocap_low, dtype=np.float64)
        self.mocap_high = np.asarray(mocap_high, dtype=np.float64)
        if self.mocap_low.shape != (3,) or self.mocap_high.shape != (3,) or np.any(self.mocap_low > self.mocap_high):
            raise ValueError(
                f"mocap_low and mocap_high must be 3-D with low <= high, got {mocap_low!r}, {mocap_high!r}"
            )
        if action_scale <= 0:
            raise ValueError(f"action_scale must be positive (metres per full action), got {action_scale}")
        if not CLAW_OFFSET - 0.03 <= finger_half_gap <= CLAW_OFFSET:  # the left claw closes by at most 3 cm
            raise ValueError(
                f"finger_half_gap must be in [{CLAW_OFFSET - 0.03}, {CLAW_OFFSET}] m, got {finger_half_gap}"
            )
        if timestep <= 0:
            raise ValueError(f"timestep must be positive (seconds per physics step), got {timestep}")
        self.action_scale = float(action_scale)
        self.timestep = float(timestep)
        xml = scene_xml(
            objects_xml,
            table_centre=table_centre,
            table_half_size=table_half_size,
            table_top=table_top,
            timestep=timestep,
            weld_solref=weld_solref,
        )
        self._finger_positions = _finger_positions(finger_half_gap)
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self._view_renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        # Sites (goal markers) are never drawn in an agent's view: the goal is given as an image of its own.
        self._view_option = mujoco.MjvOption()
        self._view_option.sitegroup[:] = 0
        self._shown_defaults: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, float]] = {}
        self.rest_hand_position = self._checked_hand_position(rest_hand_position, "rest_hand_position")

        # Built and settled once per process for each scene; later instances start from copies, the same
        # states bit for bit (a run builds about ten scenes for training and evaluation).
        key = (xml, hand_boxes, claws, float(finger_half_gap), self.action_scale, self.rest_hand_position.tobytes())
        if key not in _SETTLED_SCENES:
            self._build_and_settle(xml, hand_boxes, claws)
            _SETTLED_SCENES[key] = (copy.copy(self.model), copy.copy(self.data), copy.copy(self._view_model))
        model, data, view_model = _SETTLED_SCENES[key]
        self._use_model(copy.copy(model))
        self.data, self._view_model = copy.copy(data), copy.copy(view_model)
        self._rest_qpos = self.data.qpos[self._arm_qpos].copy()

    def _use_model(self, model: mujoco.MjModel) -> None:
        self.model = model
        self._hand_body = model.body("hand").id
        self._arm_qpos = np.array([model.joint(name).qposadr[0] for name in ARM_JOINTS + FINGER_JOINTS])
        self._arm_dofs = np.array([model.joint(name).dofadr[0] for name in ARM_JOINTS + FINGER_JOINTS])

    def _build_and_settle(self, xml: str, hand_boxes: tuple[HandBox, ...], claws: bool) -> None:
        """Compile the scene, make its agent-view model, and settle the arm at its rest configuration."""
        self._use_model(
            _compiled_with_hand_boxes(xml, hand_boxes) if hand_boxes else mujoco.MjModel.from_xml_string(xml)
        )
        if not claws:
            self._remove_claws()
        self.data = mujoco.MjData(self.model)
        self._compensate_arm_gravity()
        # Agent views render without multisampling, a model-level setting: a copy of the model keeps the
        # ``render()`` images as they were (the copy shares nothing with the simulated model's state).
        self._view_model = copy.copy(self.model)
        self._view_model.vis.quality.offsamples = 0
        simplify_view_meshes(self._view_model, VIEW_MESH_FACES)
        mujoco.mj_resetData(self.model, self.data)
        self._hold_fingers()
        mujoco.mj_forward(self.model, self.data)
        self.data.mocap_pos[0] = self.hand_position()  # start the drive where the hand is at zero angles
        self._drive_without_contacts(self.rest_hand_position, REST_SETTLE_STEPS)

    # --- state ---------------------------------------------------------------------------------------

    def hand_position(self) -> np.ndarray:
        """World position of the hand body (the mocap's weld partner; the pads' midpoint in XY)."""
        return self.data.xpos[self._hand_body].copy()

    def mocap_position(self) -> np.ndarray:
        return self.data.mocap_pos[0].copy()

    def body_position(self, name: str) -> np.ndarray:
        return self.data.xpos[self.model.body(name).id].copy()

    def set_object_shown(self, body: str, shown: bool) -> None:
        """Show or hide a free object (RIG's variable-object test): hidden, its geoms are invisible in every view
        and touch nothing, and gravity is compensated so it stays where it was placed. Shown is the model's own."""
        body_id = self.model.body(body).id
        geoms = np.flatnonzero(self.model.geom_bodyid == body_id)
        if body not in self._shown_defaults:
            self._shown_defaults[body] = (
                self.model.geom_rgba[geoms, 3].copy(),
                self.model.geom_contype[geoms].copy(),
                self.model.geom_conaffinity[geoms].copy(),
                float(self.model.body_gravcomp[body_id]),
            )
        alpha, contype, conaffinity, gravcomp = self._shown_defaults[body]
        for model in (self.model, self._view_model):
            model.geom_rgba[geoms, 3] = alpha if shown else 0.0
        self.model.geom_contype[geoms] = contype if shown else 0
        self.model.geom_conaffinity[geoms] = conaffinity if shown else 0
        self.model.body_gravcomp[body_id] = gravcomp if shown else 1.0

    def set_finger_half_gap(self, finger_half_gap: float) -> None:
        """Command the claws to ``finger_half_gap`` (each claw's distance from the hand's centre line, in
        [CLAW_OFFSET − 0.03, CLAW_OFFSET]); the servos move them there during the following physics steps."""
        self.data.ctrl[:] = _finger_positions(finger_half_gap)

    def set_grip(self, command: float) -> None:
        """Meta-World's gripper control: the claw servos get targets ``command`` metres past open (clipped to
        [−1, 1]), far beyond the claws' 3-4 cm of travel, so ``command`` acts as a squeezing force of about
        ``FINGER_SERVO_GAIN × command`` newtons per claw (−1 opens). Position targets within the travel
        (``set_finger_half_gap``) move the heavily damped claws at only about a millimetre per step."""
        command = float(np.clip(command, -1.0, 1.0))
        self.data.ctrl[:] = [command, -command]

    def finger_half_gap(self) -> float:
        """The claws' mean distance from the hand's centre line now (the gripper's opening, halved)."""
        right, left = self.data.qpos[self._arm_qpos[len(ARM_JOINTS) :]]
        return float(CLAW_OFFSET - (right - left) / 2.0)

    def snapshot(self) -> mujoco.MjData:
        """A copy of the whole simulator state (positions, velocities, mocap, controls, solver warm start)."""
        return copy.copy(self.data)

    def restore(self, snapshot: mujoco.MjData) -> None:
        """Go back to a ``snapshot``'s state exactly (the snapshot itself stays untouched for later restores)."""
        self.data = copy.copy(snapshot)

    def set_site_position(self, name: str, position: np.ndarray) -> None:
        """Move a (visual) site, e.g. a goal marker; sites of the world body never affect the physics."""
        self.model.site_pos[self.model.site(name).id] = position
        mujoco.mj_forward(self.model, self.data)

    # --- control -------------------------------------------------------------------------------------

    def step(self, action: np.ndarray) -> None:
        """One control step: mocap += action_scale × clip(action, −1, 1), clipped into the mocap box, then
        ``FRAME_SKIP`` physics steps. ``action`` is 3-D (x, y, z); the z of a planar task's box is fixed."""
        target = self.data.mocap_pos[0] + self.action_scale * np.clip(action, -1.0, 1.0)
        self._move_mocap_to(np.clip(target, self.mocap_low, self.mocap_high))

    def reset(
        self,
        hand_position: np.ndarray,
        object_qpos: Mapping[str, np.ndarray],
        finger_half_gap: float | None = None,
        grip: float | None = None,
    ) -> None:
        """Drive the arm from its rest configuration to ``hand_position`` and settle, then place the objects:
        joint name -> qpos for the joints given, the model default for every other non-arm joint. The claws
        are held at ``finger_half_gap`` (default: the scene's) throughout; with ``grip`` they squeeze (``set_grip``)
        from when the objects are placed, so an object placed between them is held as the scene settles."""
        hand_position = self._checked_hand_position(hand_position, "hand_position")
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self._arm_qpos] = self._rest_qpos
        self._hold_fingers(finger_half_gap)
        self.data.mocap_pos[0] = self.rest_hand_position
        mujoco.mj_forward(self.model, self.data)
        self._drive_without_contacts(hand_position, ARM_SETTLE_STEPS)

        arm_qpos, arm_qvel = self.data.qpos[self._arm_qpos].copy(), self.data.qvel[self._arm_dofs].copy()
        self.data.qpos[:] = self.model.qpos0
        self.data.qvel[:] = 0.0
        self.data.qpos[self._arm_qpos], self.data.qvel[self._arm_dofs] = arm_qpos, arm_qvel
        for joint, qpos in object_qpos.items():
            address = self.model.joint(joint).qposadr[0]
            self.data.qpos[address : address + len(qpos)] = qpos
        mujoco.mj_forward(self.model, self.data)
        if grip is not None:
            self.set_grip(grip)
        for _ in range(OBJECT_SETTLE_STEPS):
            mujoco.mj_step(self.model, self.data, nstep=FRAME_SKIP)

    # --- rendering -----------------------------------------------------------------------------------

    def render(self, width: int, height: int, camera: str = "top") -> np.ndarray:
        """An RGB image (height, width, 3) of the current state from a named camera."""
        renderer = self._renderers.get((width, height))
        if renderer is None:
            renderer = self._renderers[(width, height)] = open_renderer(self.model, height, width)
        renderer.update_scene(self.data, camera=camera)
        return renderer.render()

    def render_view(self, width: int, height: int, camera: ViewCamera) -> np.ndarray:
        """An agent's RGB image (height, width, 3) uint8 from a free camera, rendered fast (module docstring)."""
        renderer = self._view_renderers.get((width, height))
        if renderer is None:
            renderer = self._view_renderers[(width, height)] = open_renderer(self._view_model, height, width)
        renderer.update_scene(self.data, camera=camera.mjv_camera(), scene_option=self._view_option)
        for render_pass in _SKIPPED_PASSES:
            renderer.scene.flags[render_pass] = 0
        return renderer.render()

    def close(self) -> None:
        for renderer in (*self._renderers.values(), *self._view_renderers.values()):
            renderer.close()
        self._renderers.clear()
        self._view_renderers.clear()

    # --- internals -----------------------------------------------------------------------------------

    def _checked_hand_position(self, value: np.ndarray, name: str) -> np.ndarray:
        position = np.asarray(value, dtype=np.float64)
        if position.shape != (3,) or not np.all(np.isfinite(position)):
            raise ValueError(f"{name} must be a finite 3-D hand position, got {value!r}")
        if np.any(position < self.mocap_low - 1e-9) or np.any(position > self.mocap_high + 1e-9):
            raise ValueError(
                f"{name} {position.tolist()} is outside the mocap box "
                f"[{self.mocap_low.tolist()}, {self.mocap_high.tolist()}]"
            )
        return position

    def _remove_claws(self) -> None:
        """A hand without its gripper (the door task's, which carries a hook instead, as the authors' door arm):
        the claws are invisible and touch nothing."""
        for body in _CLAW_BODIES:
            geoms = np.flatnonzero(self.model.geom_bodyid == self.model.body(body).id)
            self.model.geom_rgba[geoms, 3] = 0.0
            self.model.geom_contype[geoms] = self.model.geom_conaffinity[geoms] = 0

    def _compensate_arm_gravity(self) -> None:
        root = self.model.body(_ARM_ROOT_BODY).id
        for body in range(self.model.nbody):
            ancestor = body
            while ancestor not in (0, root):
                ancestor = self.model.body_parentid[ancestor]
            if ancestor == root:
                self.model.body_gravcomp[body] = 1.0

    def _hold_fingers(self, finger_half_gap: float | None = None) -> None:
        positions = self._finger_positions if finger_half_gap is None else _finger_positions(finger_half_gap)
        self.data.qpos[self._arm_qpos[len(ARM_JOINTS) :]] = positions
        self.data.ctrl[:] = positions

    def _drive_without_contacts(self, target: np.ndarray, settle_steps: int) -> None:
        """Move the mocap to ``target`` in steps of at most one full action per axis, then hold it for
        ``settle_steps`` control steps, all with contacts disabled (objects are placed afterwards)."""
        start = self.data.mocap_pos[0].copy()
        steps = int(np.ceil(np.max(np.abs(target - start)) / self.action_scale))
        waypoints = [start + (target - start) * (index + 1) / steps for index in range(steps)]
        self.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        try:
            for waypoint in waypoints + [target] * settle_steps:
                self._move_mocap_to(waypoint)
        finally:
            self.model.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT)

    def _move_mocap_to(self, target: np.ndarray) -> None:
        """One control step: the mocap moves to ``target`` in ``MOCAP_INCREMENTS`` equal increments, one per
        ``FRAME_SKIP / MOCAP_INCREMENTS`` physics steps, so the hand moves at a steady speed (see above)."""
        start = self.data.mocap_pos[0].copy()
        self.data.mocap_quat[0] = HAND_DOWN_QUATERNION
        for index in range(1, MOCAP_INCREMENTS + 1):
            self.data.mocap_pos[0] = start + (target - start) * index / MOCAP_INCREMENTS
            mujoco.mj_step(self.model, self.data, nstep=FRAME_SKIP // MOCAP_INCREMENTS)


class SawyerTask(GoalTask):
    """What every task on the shared scene has: a ``SawyerScene``, a size for ``render()`` images, the reward
    −distance (the ``distance`` of the task's ``goal_distance``, the authors' reward on every Sawyer task)."""

    scene: SawyerScene
    view_camera: ViewCamera  # the agent's view (the authors' camera), what goalbench.envs.image_goal shows

    def view_start_for_goal(self, goal: np.ndarray) -> np.ndarray:
        """The state the scene is put in to photograph ``goal`` achieved (goalbench.envs.image_goal)."""
        raise NotImplementedError

    def _set_view_settings(self, max_episode_steps: int, render_mode: str | None, width: int, height: int) -> None:
        """The episode settings and the size of ``render()`` images."""
        self._set_episode_settings(max_episode_steps, render_mode)
        if width < 8 or height < 8:
            raise ValueError(f"width and height must be at least 8 pixels, got {width} x {height}")
        self.width, self.height = int(width), int(height)

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return -self.goal_distance(achieved_goal, desired_goal)["distance"]

    def close(self) -> None:
        self.scene.close()


class PlanarHandTask(SawyerTask):
    """A Sawyer task whose action moves the hand in XY at the fixed height of its mocap box (Sawyer Push, Sawyer
    Reach XY): the action is a displacement of ``scene.action_scale`` metres per unit, clipped to [−1, 1]."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": round(1 / (FRAME_SKIP * TIMESTEP))}

    def step(self, action: Any):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (2,) or not np.all(np.isfinite(action)):
            raise ValueError(
                f"action must be a finite hand XY displacement of shape (2,) in [-1, 1] "
                f"(units of {self.scene.action_scale} m), got {action!r}"
            )
        self.scene.step(np.r_[action, 0.0])
        return self._step_result()


class PresampledGoalTask(SawyerTask):
    """A Sawyer task whose goals are presampled states (the door, the pickup; ``goalbench.envs.goal_sets``):
    ``sample_goals`` draws from the training set, a goal image shows the goal state itself, and the reset options
    ``goal`` and ``start_state`` are states of the task (``_checked_state``), the start put in place by ``_place``.
    ``render()`` shows the agent's view."""

    training_goal_set: str
    start_state: np.ndarray
    view_camera: ViewCamera
    _goal: np.ndarray
    _training_goals: np.ndarray | None = None  # loaded on first use: the goal sets' drives run without them

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` goals drawn uniformly (with replacement) from the presampled training set."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n must be a non-negative integer, got {n!r}")
        if self._training_goals is None:
            self._training_goals = load_goal_set(self.training_goal_set)
        return self._training_goals[rng.integers(len(self._training_goals), size=int(n))].copy()

    def view_start_for_goal(self, goal: np.ndarray) -> np.ndarray:
        """The start state that shows ``goal`` achieved: the goal state itself (goals are reached states)."""
        return self._checked_state(goal, "goal")

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = self._reset_options(options)
        if "goal" in options:
            self._goal = self._checked_state(options["goal"], "goal")
        else:
            self._goal = self.sample_goals(1, self.np_random)[0]
        start = (
            self._checked_state(options["start_state"], "start_state") if "start_state" in options else self.start_state
        )
        self._place(start)
        self._steps = 0
        return self._observation(), self._info()

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        return self.scene.render_view(self.width, self.height, self.view_camera)

    @abstractmethod
    def _checked_state(self, value: Any, name: str) -> np.ndarray:
        """A reset option's state, checked: a clear error says what is wrong and what is valid."""

    @abstractmethod
    def _place(self, start: np.ndarray) -> None:
        """Reset the scene to ``start`` (goal markers at ``self._goal``)."""

    @abstractmethod
    def _state(self) -> np.ndarray:
        """The achieved goal now."""

    def _observation(self) -> dict[str, np.ndarray]:
        state = self._state()
        return {"observation": state, "achieved_goal": state.copy(), "desired_goal": self._goal.copy()}
