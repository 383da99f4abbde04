"""How often each panel of ``haoi demo`` succeeds, and how long the demo takes.

Runs ``haoi demo`` (the shipped models, held-out instances) for one instruction per category over
several seeds and prints, per category, the success of each panel (the generated MANO-like
sequence under physics, the ShadowHand retargeted replay, the learned policy) with a 95% Wilson
interval, and the time per run. The baseline in the same run is the tracking expert's replay
(the "retargeted replay" panel) against which the learned policy compares.

    python benchmarks/bench_demo.py --seeds 5 --out out/bench_demo
"""

from __future__ import annotations

import argparse
import json
import os
import time

INSTRUCTIONS = {
    "laptop": "Open the laptop's screen to 90 degrees.",
    "box": "Open the box's lid to 100 degrees.",
    "stapler": "Open the stapler to 45 degrees.",
    "scissors": "Open the scissors fully.",
    "cabinet": "Open the cabinet door by 60 degrees.",
    "dishwasher": "Open the dishwasher door to 70 degrees.",
    "eyeglasses": "Open the left temple of the eyeglasses all the way.",
}


def main(argv: list[str] | None = None) -> int:
    from tqdm import tqdm

    from haoi_envs.cli.main import main as haoi
    from haoi_envs.stats import wilson

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--categories", nargs="+", default=list(INSTRUCTIONS))
    ap.add_argument("--size", type=int, default=96)
    ap.add_argument("--out", default="out/bench_demo")
    args = ap.parse_args(argv)
    rows = {}
    jobs = [(c, s) for c in args.categories for s in range(args.seeds)]
    for c, s in tqdm(jobs, desc="demo runs", unit="run"):
        out = os.path.join(args.out, f"{c}-{s}")
        t = time.perf_counter()
        rc = haoi(["demo", INSTRUCTIONS[c], "--seed", str(s), "--size", str(args.size),
                   "--out", out, "--overwrite", "--quiet"])  # fmt: skip
        dt = time.perf_counter() - t
        m = json.load(open(os.path.join(out, "metrics.json"))) if rc == 0 else None
        rows.setdefault(c, []).append((m, dt))
    print(f"\n{'category':<11}{'generated':>18}{'retargeted replay':>22}{'learned policy':>22}"
          f"{'s/run':>8}")  # fmt: skip
    total = {"propose": [0, 0], "transfer": [0, 0], "policy": [0, 0]}
    summary = {}
    for c, rs in rows.items():
        cells, summary[c] = [], {}
        for panel in ("propose", "transfer", "policy"):
            ok = [bool(m["panels"][panel]["success"]) for m, _ in rs if m is not None]
            k, n = sum(ok), len(rs)
            total[panel][0] += k
            total[panel][1] += n
            lo, hi = wilson(k, n)
            cells.append(f"{k}/{n} [{lo:.2f},{hi:.2f}]")
            summary[c][panel] = {"successes": k, "runs": n, "interval": [lo, hi]}
        sec = sum(dt for _, dt in rs) / len(rs)
        summary[c]["seconds_per_run"] = sec
        print(f"{c:<11}{cells[0]:>18}{cells[1]:>22}{cells[2]:>22}{sec:>8.1f}")
    cells = [f"{k}/{n} ({k / max(n, 1):.2f})" for k, n in total.values()]
    print(f"{'all':<11}{cells[0]:>18}{cells[1]:>22}{cells[2]:>22}")
    print("ratio learned policy / retargeted replay (the tracking expert on the same episode): "
          f"{total['policy'][0] / max(total['transfer'][0], 1):.2f}")  # fmt: skip
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
