"""Hardware in the loop: stepped speed through target and bridge, and the link figures.

Runs ``jem_sim run SCENARIO --plant hil --end-time T`` for a short and a long T in a
private ROS domain (the stepped target, as the runner uses it) and prints:

- the steps per second of the stepped loop, (steps_long - steps_short) /
  (wall_long - wall_short), so start-up and the bag's closing cancel out;
- from the bridge's last ``/diagnostics`` in the long run's bag: the bridge latency
  (state received -> command sent), the round trip the target measured (state sent ->
  command received), the interarrival jitter, resends and drops;
- the host's load average beside them (a loaded host slows every figure).

    python bench/bench_hil.py [--scenario params/scenarios/sim2.yaml] [--short 0.5] [--long 3]

``--smoke`` makes the runs 0.1 s and 0.3 s of sim (checks the bench works).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from jem_msgs_py.bag import BagReader
from jem_msgs_py.diagnostics import status_values

ROOT = Path(__file__).resolve().parents[1]
STATUS = "jem_hil_bridge: hil link"


def run(scenario: Path, end_s: float, out: Path, env: dict[str, str]) -> tuple[float, dict]:
    """One ``jem_sim --plant hil`` run: (wall [s], summary)."""
    jem_sim = str(Path(sys.executable).parent / "jem_sim")
    args = [jem_sim, "run", str(scenario), "--out", str(out), "--plant", "hil"]
    args += ["--end-time", str(end_s), "--quiet"]
    t0 = time.monotonic()
    r = subprocess.run(args, env=env, capture_output=True, text=True, timeout=600)
    wall = time.monotonic() - t0
    if r.returncode != 0:
        raise SystemExit(f"bench_hil: jem_sim exited {r.returncode}: {r.stderr.strip()}")
    return wall, json.loads((out / "summary.json").read_text())


def link_figures(bag: Path) -> dict[str, str]:
    last: dict[str, str] = {}
    with BagReader(bag) as reader:
        for m in reader.decoded(["/diagnostics"]):
            values = status_values(m.message, STATUS)
            if values is not None:
                last = values
    return last


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=str(ROOT / "params" / "scenarios" / "sim2.yaml"))
    parser.add_argument("--short", type=float, default=0.5, help="short run [s of sim time]")
    parser.add_argument("--long", type=float, default=3.0, help="long run [s of sim time]")
    parser.add_argument("--smoke", action="store_true", help="short runs that only check the code")
    args = parser.parse_args(argv)
    if args.smoke:
        args.short, args.long = 0.1, 0.3
    if not 0.0 < args.short < args.long:
        print("bench_hil: need 0 < --short < --long", file=sys.stderr)
        return 2
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(random.SystemRandom().randrange(1, 200)),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
    )
    with tempfile.TemporaryDirectory(prefix="bench_hil_") as tmp:
        w1, s1 = run(Path(args.scenario), args.short, Path(tmp) / "short", env)
        w2, s2 = run(Path(args.scenario), args.long, Path(tmp) / "long", env)
        d = link_figures(Path(tmp) / "long")
    steps_per_s = (s2["steps"] - s1["steps"]) / max(w2 - w1, 1e-9)
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    print(
        f"stepped HIL loop: {steps_per_s:.0f} steps/s "
        f"({s1['steps']} steps in {w1:.1f} s, {s2['steps']} in {w2:.1f} s wall)"
    )

    def ms(prefix: str) -> str:
        mean, peak = float(d[prefix + "_mean_ms"]), float(d[prefix + "_max_ms"])
        return f"mean {mean:.3f} ms, max {peak:.3f} ms"

    print(f"bridge latency (state in -> command out): {ms('latency_bridge')}")
    print(f"target round trip (state out -> command in): {ms('latency_target')}")
    print(
        f"state interarrival jitter (RFC 3550): {float(d['jitter_ms']):.3f} ms, "
        f"max |D| {float(d['jitter_max_ms']):.3f} ms"
    )
    drops = sum(int(v) for k, v in d.items() if k.startswith("dropped_"))
    print(
        f"states published {d['states_published']}, resent {d['states_resent']}, "
        f"lost {d['states_lost']}, dropped {drops}; commands sent {d['commands_sent']}, "
        f"target commands lost {d['target_commands_lost']}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
