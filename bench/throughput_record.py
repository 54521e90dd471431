"""Append training-throughput records from one device command's logs to a JSON list.

Reads the summary line of each ``examples/train.py`` log (``... compile C s; S env steps/s
excluding compile ...``) and the peer's ``PEER_TRAIN_SPS`` line from the same command, and
appends one record per run to ``bench/results/train_throughput.json``::

    {"date", "card", "run", "encoder", "num_envs", "env_steps_per_s", "compile_s",
     "peer_env_steps_per_s", "ratio"}

``ratio`` = ours / the peer's figure of the same command (``null`` when the peer did not finish).

    python bench/throughput_record.py --card "NVIDIA H100 80GB HBM3" --peer peer.log \
        --run paper:footmap_attention:4096:train_paper.log
"""

from __future__ import annotations

import argparse
import datetime
import json
import re
from pathlib import Path

SUMMARY = re.compile(r"compile ([\d.]+) s; ([\d,]+) env steps/s excluding compile")
PEER = re.compile(r"PEER_TRAIN_SPS \S+ n=\d+ (\d+)")


def parse_train_log(text: str) -> tuple[float, float] | None:
    """``(env_steps_per_s, compile_s)`` from a train.py log's summary line, or None."""
    m = SUMMARY.search(text)
    return (float(m.group(2).replace(",", "")), float(m.group(1))) if m else None


def parse_peer_log(text: str) -> float | None:
    """The peer's env steps/s (``PEER_TRAIN_SPS``), or None when it did not finish."""
    m = PEER.search(text)
    return float(m.group(1)) if m else None


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--card", required=True)
    p.add_argument("--date", default=datetime.date.today().isoformat())
    p.add_argument("--peer", type=Path, help="the peer's log of the same command")
    p.add_argument("--run", action="append", default=[], metavar="NAME:ENCODER:NUM_ENVS:LOG")
    p.add_argument("--out", type=Path, default=Path("bench/results/train_throughput.json"))
    args = p.parse_args(argv)
    peer = parse_peer_log(args.peer.read_text()) if args.peer and args.peer.exists() else None
    records = json.loads(args.out.read_text()) if args.out.exists() else []
    for spec in args.run:
        name, encoder, num_envs, log = spec.split(":", 3)
        got = parse_train_log(Path(log).read_text())
        if got is None:
            print(f"{log}: no summary line (the run did not finish); skipped")
            continue
        sps, compile_s = got
        records.append({"date": args.date, "card": args.card, "run": name, "encoder": encoder,
                        "num_envs": int(num_envs), "env_steps_per_s": sps,
                        "compile_s": compile_s, "peer_env_steps_per_s": peer,
                        "ratio": None if peer is None else round(sps / peer, 3)})
        print(records[-1])
    args.out.write_text(json.dumps(records, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
