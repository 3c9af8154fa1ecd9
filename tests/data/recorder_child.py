"""Child process of the SIGKILL test: records complete synthetic episodes, then one that never ends.

Usage: python recorder_child.py DATASET --complete N [--flush-s S]

Prints "committed episode i" after each complete episode, "started episode N" when the endless one opens,
then "flushed episode N rows R" each time arm rows reach the store, and waits to be killed (it exits by
itself with status 3 after 60 s, without committing, so a broken test never leaves it running).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # repo root, when run as a plain script

from policies.data import DatasetWriter  # noqa: E402
from tests.data import synthetic  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset")
    ap.add_argument("--complete", type=int, required=True)
    ap.add_argument("--flush-s", type=float, default=0.25)
    args = ap.parse_args()
    writer = DatasetWriter(args.dataset, synthetic.SCHEMA, flush_every_s=args.flush_s, durable=False)
    for e in range(writer.next_index, writer.next_index + args.complete):
        with writer.episode(synthetic.meta(e)) as ep:
            synthetic.record_episode(ep, e)
        print(f"committed episode {e}", flush=True)
    e = writer.next_index
    deadline = time.monotonic() + 60.0
    with writer.episode(synthetic.meta(e)) as ep:
        print(f"started episode {e}", flush=True)
        k, reported = 0, 0
        while time.monotonic() < deadline:
            synthetic.record_tick(ep, e, k)
            k += 1
            if ep.written["arm"] > reported:
                reported = ep.written["arm"]
                print(f"flushed episode {e} rows {reported}", flush=True)
                time.sleep(0.01)
        os._exit(3)


if __name__ == "__main__":
    main()
