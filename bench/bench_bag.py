"""Bag throughput: offline write, read (raw and decoded), verify, and the size on disk.

Writes a lockstep-shaped bag (clock, joint/motor states, ee pose, momentum, status:
6 messages per 1 ms step) with :class:`jem_msgs_py.bag.BagWriter`, then reads it back.
Prints messages per second of each stage; ``run()`` returns the figures as a dict.
A 40 s scenario is 240 k messages: divide by the rates to get its cost.

    python bench/bench_bag.py [--steps 5000] [--smoke]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))

from bag_fixtures import write_run_bag

from jem_msgs_py.bag import BagReader, verify

# ``run()`` arguments of a smoke run (``--smoke``, ``run_all.py --smoke``).
SMOKE = {"steps": 200}


def run(steps: int = 5000) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        bag = write_run_bag(Path(tmp), "bench", steps=steps)
        t_write = time.perf_counter() - t0
        with BagReader(bag) as reader:
            n = reader.message_count
            t0 = time.perf_counter()
            raw = sum(1 for _ in reader.messages())
            t_raw = time.perf_counter() - t0
            t0 = time.perf_counter()
            dec = sum(1 for _ in reader.decoded())
            t_dec = time.perf_counter() - t0
        t0 = time.perf_counter()
        assert verify(bag) is None
        t_verify = time.perf_counter() - t0
        size = (bag / "bench_0.mcap").stat().st_size
    assert raw == dec == n
    # The write figure includes building and serialising the messages (as the offline
    # runner does), not only BagWriter.write.
    return {
        "messages": float(n),
        "write_msgs_per_s": n / t_write,
        "read_raw_msgs_per_s": n / t_raw,
        "read_decoded_msgs_per_s": n / t_dec,
        "verify_msgs_per_s": n / t_verify,
        "bytes_per_message": size / n,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="1 ms steps to write")
    parser.add_argument(
        "--smoke", action="store_true", help="a short run that only checks the code"
    )
    args = parser.parse_args(argv)
    if args.smoke:
        args.steps = SMOKE["steps"]
    if args.steps < 1:
        print("bench_bag: --steps must be >= 1", file=sys.stderr)
        return 2
    figures = run(args.steps)
    for key, value in figures.items():
        print(f"{key:26s} {value:12.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
