"""Compare two curve exports (``replicate export --format csv``) point by point.

    python tests/baselines/compare_curves.py tests/baselines/smoke-curves-8066570.csv.gz NEW.csv[.gz] [--spec fig-2.4 ...]

Points are matched by (spec, variant, task, seed, metric, step), not by run id (a config change changes the id).
Prints, per (spec, variant), how many points are equal bit for bit, differ, or exist on one side only, and exits
non-zero when any differ or are missing. ``--spec`` limits the comparison to some results (a partial rerun).
Shares of wall-clock time (``train/*_time_share``) are measurements of the machine, not of the method: they are
counted apart and never fail the comparison.
"""

import argparse
import csv
import gzip
import sys
from collections import Counter
from pathlib import Path

KEY = ("spec", "variant", "task", "seed", "metric", "step")
WALL_CLOCK_METRICS = ("train/skew_time_share", "train/vae_time_share")


def read_points(path: Path, specs: set[str] | None) -> dict[tuple[str, ...], str]:
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", newline="") as stream:
        return {
            tuple(row[column] for column in KEY): row["value"]
            for row in csv.DictReader(stream)
            if specs is None or row["spec"] in specs
        }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--spec", action="append", help="compare only this result (repeatable)")
    args = parser.parse_args(argv)
    specs = set(args.spec) if args.spec else None
    before, after = read_points(args.before, specs), read_points(args.after, specs)
    tally: dict[tuple[str, str], Counter] = {}
    for key in before.keys() | after.keys():
        group = tally.setdefault((key[0], key[1]), Counter())
        if key not in after:
            group["only before"] += 1
        elif key not in before:
            group["only after"] += 1
        elif key[4] in WALL_CLOCK_METRICS:
            group["wall-clock share (not compared)"] += 1
        else:
            group["equal" if before[key] == after[key] else "differ"] += 1
    failures = 0
    for (spec, variant), counts in sorted(tally.items()):
        bad = counts["differ"] + counts["only before"] + counts["only after"]
        failures += bad
        detail = ", ".join(f"{name} {count}" for name, count in sorted(counts.items()))
        print(f"{'DIFF' if bad else 'same'}  {spec} / {variant}: {detail}")
    print(f"{len(tally)} (result, variant) groups, {failures} points differ or are missing")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
