"""Scripted gaits for TDM's locomotion tasks (``goalbench.envs.tdm_locomotion``), the reference policies their evaluator
tests compare with random actions. Both are open-loop sinusoids, one per joint (a_j = A_j sin(2π f t + φ_j) + c_j,
t in seconds), whose constants were found by a random search followed by a hill climb on the simulated task (the
search is not part of the suite; its results are the constants below)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from goalbench.envs.ant_full_state import FRAME_SKIP, TIMESTEP

STEP_SECONDS = TIMESTEP * FRAME_SKIP  # 0.05 s, the cheetah's and the ant's


@dataclass(frozen=True)
class Sinusoid:
    """a_j(t) = amplitude_j sin(2π frequency t + phase_j) + offset_j, clipped to [−1, 1]."""

    frequency: float  # Hz
    amplitude: tuple[float, ...]
    phase: tuple[float, ...]
    offset: tuple[float, ...]

    def __call__(self, step: int) -> np.ndarray:
        angle = 2.0 * np.pi * self.frequency * step * STEP_SECONDS + np.asarray(self.phase)
        return np.clip(np.asarray(self.amplitude) * np.sin(angle) + np.asarray(self.offset), -1.0, 1.0)


# Half-Cheetah: on seeds 0 and 1 these average 2.6 m/s forward / backward from step 30 to 99, peaking near 5 m/s.
CHEETAH_FORWARD = Sinusoid(3.418, (1.0,) * 6, (1.13, 2.19, 1.64, 2.58, 3.90, 3.11), (0.0,) * 6)
CHEETAH_BACKWARD = Sinusoid(3.786, (1.0,) * 6, (1.63, 0.16, 3.91, 5.82, 1.98, 2.98), (0.0,) * 6)


class CheetahGaitAgent:
    """Half-Cheetah goal velocity: the forward gait while the velocity is below v*, the backward gait while above. The
    episode ends when |v − v*| drops below the threshold, which the gaits' speed oscillation passes through for any
    |v*| up to about 4.5 m/s."""

    def reset(self, observation: dict[str, np.ndarray], horizon: int) -> None:
        self.step = 0

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        velocity, goal = observation["achieved_goal"][0], observation["desired_goal"][0]
        gait = CHEETAH_FORWARD if velocity < goal else CHEETAH_BACKWARD
        self.step += 1
        return gait(self.step)


# Ant (gear 30): per leg 1..4, the hip signals then the ankle signals, in leg-local terms (an ankle's sign as leg 1's);
# walks about 0.7 m in +x in 50 steps.
ANT_GAIT = Sinusoid(
    1.1222,
    (0.878, 0.167, 0.019, 0.943, 0.190, 0.929, 0.881, 0.538),
    (5.343, 1.100, 0.545, 5.503, 4.185, 2.454, 5.878, 2.130),
    (0.356, -0.006, -0.285, -0.268, -0.053, -0.346, 0.320, 0.183),
)
# Ctrl indices of legs 1..4's hips and ankles (the asset's actuator order: hip_4, ankle_4, hip_1, ankle_1, ...), and
# each ankle's axis sign relative to its leg turned by 90° (the legs point at 45°, 135°, 225°, 315°).
_HIPS, _ANKLES = (2, 4, 6, 0), (3, 5, 7, 1)
_ANKLE_SIGNS = (1.0, -1.0, -1.0, 1.0)


def turned_ant_command(signals: np.ndarray, quarter_turns: int) -> np.ndarray:
    """The ant's ctrl for leg-local ``signals`` (4 hips, 4 ankles) of a +x gait, turned by ``quarter_turns`` × 90°
    about the vertical: leg k + r does what leg k did (the ant is symmetric under quarter turns)."""
    ctrl = np.zeros(8)
    for leg in range(4):
        turned = (leg + quarter_turns) % 4
        ctrl[_HIPS[turned]] = signals[leg]
        ctrl[_ANKLES[turned]] = _ANKLE_SIGNS[turned] * signals[4 + leg]
    return ctrl


class AntGaitAgent:
    """Ant goal position (and the position part of position-and-velocity): at the reset, the quarter turn of the gait
    whose direction is nearest the target's bearing in the torso's frame, then that gait open-loop (heading feedback
    that re-chooses the turn every step did worse with this gait: it makes ~0.8 m of progress instead of ~1 m)."""

    def reset(self, observation: dict[str, np.ndarray], horizon: int) -> None:
        state, target = observation["observation"], observation["desired_goal"][:2]
        yaw = 2.0 * np.arctan2(state[6], state[3])  # the torso quaternion's turn about z (it starts upright)
        to_target = target - state[:2]
        bearing = np.arctan2(to_target[1], to_target[0]) - yaw
        self.quarter_turns = int(np.round(bearing / (np.pi / 2))) % 4
        self.step = 0

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        command = turned_ant_command(ANT_GAIT(self.step), self.quarter_turns)
        self.step += 1
        return command
