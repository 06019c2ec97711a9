"""Write the stored content hash of every protocol: ``python -m goalbench.benchmark.freeze``.

Run it only when adding a protocol or a new protocol version: a stored hash is what lets an evaluator
refuse cases that drifted. An existing file is never changed unless ``--force`` is given.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from .registry import PROTOCOLS, protocol_for

FROZEN = Path(__file__).resolve().parent / "frozen"


def frozen_record(task_id: str) -> tuple[Path, dict]:
    protocol = protocol_for(task_id)
    name = protocol.protocol_id.replace("goalbench/", "").replace("/", "_") + ".json"
    record = {
        "protocol": protocol.protocol_id,
        "seed": protocol.seed,
        "parameters": protocol.parameters(),
        "content_hash": protocol.content_hash(),
    }
    return FROZEN / name, record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--force", action="store_true", help="overwrite hashes that differ (breaks comparability)")
    args = parser.parse_args()
    FROZEN.mkdir(exist_ok=True)
    for task_id in sorted(PROTOCOLS):
        path, record = frozen_record(task_id)
        if path.exists() and json.loads(path.read_text())["content_hash"] != record["content_hash"] and not args.force:
            raise SystemExit(f"{path.name}: the cases changed; bump the protocol version instead (or --force)")
        path.write_text(json.dumps(record, indent=2, sort_keys=True, default=float) + "\n")
        print(f"{path.name}: {record['content_hash'][:16]}")


if __name__ == "__main__":
    main()
