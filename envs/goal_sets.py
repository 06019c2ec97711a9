"""Presampled goal sets: goal states reached by driving a task's simulator there, stored with a content hash.

The authors' door and pickup tasks take their goals from files (multiworld's ``door_goals.npy`` and the 500
"corrected" pickup goals of the authors' released code): a goal of these tasks is not just any point of the goal
box (the hand may be inside the door; an object in the air must be held), so each goal is made by running the
simulator to it and recording the state it actually reached. goalbench does the same with its own scenes and
its own scripted drives (the generator functions named below), and stores the states as versioned package data
(``envs/goal_sets/<name>-v<version>.npz``) whose SHA-256 is written here: a task refuses a file that does not
match, so a changed generator needs a new version and old results stay tied to the goals they used.

``python -m goalbench.envs.goal_sets list`` lists the sets; ``generate NAME`` writes a set's file (never over an
existing one); ``check NAME`` regenerates a set and compares it with the stored file.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import sys
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class GoalSetSpec:
    """A presampled goal set: ``size`` states from ``generator(size, seed)`` (an import path
    ``module:function`` returning a float64 array (size, state_dim)), with the stored file's SHA-256."""

    name: str
    version: int
    size: int
    seed: int
    generator: str
    sha256: str

    @property
    def filename(self) -> str:
        return f"{self.name}-v{self.version}.npz"


GOAL_SETS = {
    spec.name: spec
    for spec in (
        GoalSetSpec(
            "sawyer_door_train",
            1,
            1000,
            3301,
            "goalbench.envs.sawyer_door:drive_to_goals",
            "7d5730191506b9e5db213634aca41effd2575e89a4caa6be3323477c57b3ea85",
        ),
        GoalSetSpec(
            "sawyer_door_test",
            1,
            100,
            3302,
            "goalbench.envs.sawyer_door:drive_to_goals",
            "1a3f22aa50555271553043c978ac9f5bcb4b22a37c11fdaed2ec93c890e39ef5",
        ),
        GoalSetSpec(
            "sawyer_pickup_train",
            1,
            1000,
            3311,
            "goalbench.envs.sawyer_pickup:drive_to_goals",
            "0c29c62c14b8f3899fd7e4e185aa43789d3ecd69d00ecd65566151d7d834b3c2",
        ),
        GoalSetSpec(
            "sawyer_pickup_test",
            1,
            100,
            3312,
            "goalbench.envs.sawyer_pickup:drive_to_test_goals",
            "eada574b181e77bf9222799fa2ff076e06447c9f9e185721d848a3ace5a3c781",
        ),
    )
}


def states_hash(states: np.ndarray) -> str:
    """SHA-256 of a goal set's states (float64, C order, shape included)."""
    states = np.ascontiguousarray(states, dtype=np.float64)
    digest = hashlib.sha256(f"{states.shape}".encode())
    digest.update(states.tobytes())
    return digest.hexdigest()


def _spec(name: str) -> GoalSetSpec:
    if name not in GOAL_SETS:
        raise ValueError(f"unknown goal set {name!r}; goal sets: {sorted(GOAL_SETS)}")
    return GOAL_SETS[name]


def _stored_path(spec: GoalSetSpec) -> Path:
    return Path(str(resources.files("goalbench.envs").joinpath("goal_sets", spec.filename)))


def load_goal_set(name: str) -> np.ndarray:
    """The stored states of goal set ``name``, checked against the hash written in ``GOAL_SETS``."""
    spec = _spec(name)
    path = _stored_path(spec)
    if not path.is_file():
        raise FileNotFoundError(
            f"goal set {name!r} has no stored file {path}; make it with "
            f"`python -m goalbench.envs.goal_sets generate {name}`"
        )
    with np.load(path) as stored:
        states = stored["states"]
    if states.shape[0] != spec.size or states_hash(states) != spec.sha256:
        raise ValueError(
            f"{path} does not match goal set {name!r} v{spec.version} (size {spec.size}, sha256 "
            f"{spec.sha256[:12]}); a changed goal set needs a new version"
        )
    return states


def generate_goal_set(name: str) -> np.ndarray:
    """Run the set's generator (the simulator drives) and return the states it reached."""
    spec = _spec(name)
    module, _, function = spec.generator.partition(":")
    states = np.asarray(getattr(importlib.import_module(module), function)(spec.size, spec.seed), dtype=np.float64)
    if states.ndim != 2 or states.shape[0] != spec.size:
        raise RuntimeError(f"generator {spec.generator} returned shape {states.shape}, expected ({spec.size}, d)")
    return states


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m goalbench.envs.goal_sets", description=(__doc__ or "").split("\n\n")[0]
    )
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser("list", help="the goal sets, their sizes and hashes")
    for command, text in (
        ("generate", "write a set's file (refuses to overwrite one)"),
        ("check", "regenerate a set and compare it with its stored file"),
    ):
        commands.add_parser(command, help=text).add_argument("name", choices=sorted(GOAL_SETS))
    args = parser.parse_args(argv)
    if args.command == "list":
        for spec in GOAL_SETS.values():
            print(
                f"{spec.name} v{spec.version}: {spec.size} states, seed {spec.seed}, {spec.generator}, "
                f"sha256 {spec.sha256}"
            )
        return 0
    spec = _spec(args.name)
    states = generate_goal_set(args.name)
    digest = states_hash(states)
    if args.command == "check":
        stored = load_goal_set(args.name)
        difference = float(np.max(np.abs(stored - states)))
        print(f"{args.name}: regenerated sha256 {digest}, stored {spec.sha256}; largest difference {difference:.3g}")
        return 0 if digest == spec.sha256 else 1
    path = _stored_path(spec)
    if path.exists():
        print(f"{path} exists; a changed goal set needs a new version number in GOAL_SETS", file=sys.stderr)
        return 2
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, states=states)
    print(f"wrote {path}: {states.shape[0]} states, sha256 {digest} (write it into GOAL_SETS)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
