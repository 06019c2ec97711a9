"""``replicate check STORE``: read a results store, change nothing, and say whether it is sound.

It reports SQLite's ``PRAGMA integrity_check``, the store's schema version, how many runs have each status,
the runs not finished (pending, running, failed with their error) and whether a live process holds each now,
checkpoints that belong to no run, and finished runs without curves. Problems (exit status 1): an integrity
failure, failed runs, checkpoints without a run, finished runs without curves and memberships without a run.
Runs still pending, in progress, or interrupted (running, with no process holding them: the next
``replicate run`` resumes them) are listed but are no problem, and so are stale runs (made under an older behaviour
version than their method declares now: left out of verdicts, :func:`goalbench.replication.claims.is_stale`).
"""

from __future__ import annotations

import os

from .claims import declared_behaviour_version, is_stale
from .store import DATABASE_NAME, SCHEMA_VERSION, Store

SHOWN = 20  # entries listed per section; the rest are counted
# The sections that are problems, as the summary line counts them: (noun, what is wrong).
PROBLEMS = {
    "failed": ("failed run", ""),
    "checkpoints without a run": ("checkpoint", " without a run"),
    "finished runs without curves": ("finished run", " without curves"),
    "memberships without a run": ("membership", " without a run"),
}


def _listed(title: str, entries: list[str]) -> list[str]:
    if not entries:
        return []
    more = [f"  ... and {len(entries) - SHOWN} more"] if len(entries) > SHOWN else []
    return [f"{title}: {len(entries)}"] + [f"  {entry}" for entry in entries[:SHOWN]] + more


def check_store(store: Store) -> tuple[list[str], list[str]]:
    """(the report's lines, one line per kind of problem found)."""
    lines = [f"store: {store.root} ({DATABASE_NAME}, store schema version {SCHEMA_VERSION})"]
    problems = []
    integrity = store.integrity_problems()
    lines += _listed("SQLite integrity check: FAILED", integrity) if integrity else ["SQLite integrity check: ok"]
    if integrity:
        problems.append("the SQLite integrity check failed")
    counts = store.status_counts()
    lines.append("runs: " + (", ".join(f"{count} {status}" for status, count in counts.items()) or "none"))
    ids = {status: store.run_ids(status) for status in ("pending", "running", "failed", "finished")}
    held = set(store.runs_in_progress())

    def described(run_id: str, held_as: str, free_as: str) -> str:
        run = store.run(run_id)
        return (
            f"{run_id} ({run.spec_id} {run.variant}, {run.task}, seed {run.seed}, {run.scale}; step "
            f"{run.progress} of {run.budget}): {held_as if run_id in held else free_as}"
        )

    resumes = {True: "from its checkpoint", False: "from the start (it has no checkpoint)"}
    sections = {
        "pending": [
            described(run_id, "held by a live process now, about to start", "not started") for run_id in ids["pending"]
        ],
        "running": [
            described(
                run_id,
                "being trained by a live process now",
                "interrupted: no process holds it; "
                f"the next 'replicate run' resumes it {resumes[store.checkpoint_path(run_id).exists()]}",
            )
            for run_id in ids["running"]
        ],
        "failed": [
            described(run_id, "being retried by a live process now", store.run(run_id).error or "")
            for run_id in ids["failed"]
        ],
    }
    folder = store.root / "checkpoints"
    checkpoints = sorted(folder.glob("*.pkl")) if folder.is_dir() else []
    known = {run_id for group in ids.values() for run_id in group}
    sections["checkpoints without a run"] = [
        os.path.relpath(path, store.root) for path in checkpoints if path.stem not in known
    ]
    sections["checkpoints of finished runs (no longer needed: safe to delete)"] = [
        os.path.relpath(path, store.root) for path in checkpoints if path.stem in set(ids["finished"])
    ]
    sections["finished runs without curves"] = store.finished_runs_without_curves()
    sections["memberships without a run"] = [
        f"{spec} {variant}: {run_id}" for spec, variant, run_id in store.members_without_run()
    ]
    sections["stale (an older behaviour version of the method: left out of verdicts)"] = [
        f"{run.run_id} ({run.spec_id} {run.variant}, {run.task}, seed {run.seed}, {run.scale}, {run.status}): made "
        f"under behaviour version {run.behaviour_version}, {run.method} declares {declared_behaviour_version(run.method)}"
        for run in (store.run(run_id) for run_id in ids["finished"] + ids["failed"])
        if is_stale(run)
    ]
    for title, entries in sections.items():
        lines += _listed(title, entries)
    problems += [
        f"{len(sections[title])} {noun}{'s' * (len(sections[title]) != 1)}{rest}"
        for title, (noun, rest) in PROBLEMS.items()
        if sections[title]
    ]
    lines.append("check: " + ("; ".join(problems) if problems else "clean"))
    return lines, problems


def command_check(store_root: str) -> int:
    """Print the check of ``store_root``; 0 when clean, 1 when it found problems."""
    store = Store(store_root, read_only=True)
    try:
        lines, problems = check_store(store)
    finally:
        store.close()
    print("\n".join(lines))
    return 1 if problems else 0


def in_progress_note(store_root: str) -> str | None:
    """The line that marks verdicts as partial while other processes still train runs of the store, else None."""
    store = Store(store_root, read_only=True)
    try:
        held = store.runs_in_progress()
    finally:
        store.close()
    if not held:
        return None
    runs = "1 run is" if len(held) == 1 else f"{len(held)} runs are"
    return f"PARTIAL: {runs} still running in another process; these verdicts will change"
