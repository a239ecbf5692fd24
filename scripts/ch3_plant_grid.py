#!/usr/bin/env python3
"""The closed loop's view of two-robot contact placements: the mean RMS position error of
whole runs (`pushswarm run --transport none`) over a grid of contact angles, for a
two-robot team scenario, scored as `team-optimise --closed-loop` scores them: a run that
loses a contact, fails or is refused counts 1 m (100 cm).

    python3 scripts/ch3_plant_grid.py scenarios/thesis/ch3-poly-2-guess.toml \
        --seeds 101,102 --theta1 5.05 6.1 --theta2 3.35 4.4 --step 0.15

Prints a table in cm: rows θ₁, columns θ₂ (rad). Needs only the pushswarm binary
(BIN, default target/release/pushswarm).
"""
import argparse
import json
import os
import re
import subprocess
import tempfile


def frange(a, b, step):
    n = int(round((b - a) / step))
    return [a + k * step for k in range(n + 1)]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario")
    ap.add_argument("--seeds", default="101,102")
    ap.add_argument("--theta1", nargs=2, type=float, default=[5.05, 6.1])
    ap.add_argument("--theta2", nargs=2, type=float, default=[3.35, 4.4])
    ap.add_argument("--step", type=float, default=0.15)
    args = ap.parse_args()
    binary = os.environ.get("BIN", "target/release/pushswarm")
    base = open(args.scenario).read()
    seeds = [int(s) for s in args.seeds.split(",")]
    cols = frange(*args.theta2, args.step)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "grid.toml")
        print("theta1 \\ theta2: " + " ".join(f"{b:6.2f}" for b in cols))
        for a in frange(*args.theta1, args.step):
            row = []
            for b in cols:
                src = re.sub(r"^contacts = .*$", f"contacts = [{a:.4f}, {b:.4f}]", base, flags=re.M)
                open(path, "w").write(src)
                costs = []
                for seed in seeds:
                    # A fresh folder per run: a refused scenario writes no summary.
                    out = tempfile.mkdtemp(dir=tmp)
                    ran = subprocess.run([binary, "run", path, "--transport", "none", "--seed", str(seed),
                                          "--out", out], capture_output=True)
                    try:
                        summary = json.load(open(os.path.join(out, "summary.json")))
                        m = summary["metrics"]
                        ok = ran.returncode == 0 and summary["success"] and m["contact_losses"] == 0
                        # As team-optimise --closed-loop scores it: a failed run counts 1 m.
                        costs.append(100 * m["tracking_rms_m"] if ok else 100.0)
                    except (OSError, KeyError, TypeError, ValueError):
                        costs.append(100.0)  # refused (robots overlap) or no summary
                row.append(sum(costs) / len(costs))
            print(f"{a:6.2f}:          " + " ".join(f"{v:6.2f}" for v in row), flush=True)

if __name__ == "__main__":
    main()
