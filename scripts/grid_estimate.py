#!/usr/bin/env python3
"""The paper grid's wall time from measured per-epoch costs (README, "Studies on a cluster").

Reads a grid of cost studies (bench/grid/epoch-costs.yaml run with `regolith tune --grid ...
--method random --min-budget 1 --max-budget 1`): for each architecture, UQ method and sequence
setting, the training seconds per epoch per training window of its runs. Scales them to the
paper's data (6 h at 100 Hz, windows every 100 samples, 70 % train of which 80 % fit) and to
the paper's schedule (BOHB, budgets 1..50, eta 3, 20 iterations: 3 750 epochs per study), sums
the 216 studies of data/specs/paper-grid.yaml and divides by the ranks of a cluster. Each input
set is priced as the fused one (the widest: an upper bound); each (architecture, sequence)
pair by the mean over the UQ methods measured for it (the methods differ in one layer's
weights, so a pair measured with fewer methods is still priced).

  scripts/grid_estimate.py --studies COSTS_DIR --log COSTS_LOG [--nodes 16 --cores 32]
Prints a table and writes --json (default bench/results/grid_estimate.json).
"""
import argparse
import json
import os
import re
import statistics

PAPER_HOURS, RATE_HZ, STEP = 6.0, 100.0, 100
TRAIN_SHARE = 0.7 * 0.8
EPOCHS_PER_STUDY = 3750  # `regolith tune --print-schedule --min-budget 1 --max-budget 50 --eta 3 --iterations 20`
# A study's longest chain: its brackets run one after another and each rung waits for the one
# before, so with ranks to spare it still takes the sum of one run per rung: (1.85 + 5.56 +
# 16.67 + 50) + (5.56 + 16.67 + 50) + (16.67 + 50) + 50 = 263 epochs per cycle of the four
# brackets, 5 cycles in 20 iterations.
CHAIN_EPOCHS = 5 * (1.85 + 5.56 + 16.67 + 50 + 5.56 + 16.67 + 50 + 16.67 + 50 + 50)
INPUT_SETS = 3  # imu, joints, fused
UQ_METHODS = ["mc-dropout", "dropconnect", "flipout"]
PAIRS = 6 * 4  # architectures x sequence settings in the paper grid


def pair_of(study):
    """(architecture, sequence) of a study folder named <inputs>-<uq>-<arch>-w<W>-s<S>[-f<F>]."""
    rest = study.split("-", 1)[1]
    for uq in UQ_METHODS:
        if rest.startswith(uq + "-"):
            arch, seq = re.match(r"(.+?)-(w\d+-s\d+(?:-f\d+)?)$", rest[len(uq) + 1:]).groups()
            return uq, arch, seq
    raise ValueError(f"{study}: no UQ method in its name")


def train_windows_by_study(log):
    """Each study's training windows, from the grid's log ("=== study k/N: name", then
    "tune: ... windows train T / ...")."""
    counts, study = {}, None
    for line in open(log):
        m = re.search(r"=== study \d+/\d+: (\S+)", line)
        if m:
            study = m.group(1)
        m = re.search(r"windows train (\d+) /", line)
        if m and study:
            counts[study] = int(m.group(1))
    return counts


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--studies", required=True)
    p.add_argument("--log", required=True)
    p.add_argument("--nodes", type=int, default=16)
    p.add_argument("--cores", type=int, default=32, help="ranks per node (one thread each)")
    p.add_argument("--efficiency", type=float, default=0.9,
                   help="share of rank time spent training (rung barriers, the grid's tail)")
    p.add_argument("--json", default="bench/results/grid_estimate.json")
    a = p.parse_args()

    windows = train_windows_by_study(a.log)
    paper_train = PAPER_HOURS * 3600 * RATE_HZ / STEP * TRAIN_SHARE
    rows, by_pair = [], {}
    for study in sorted(os.listdir(a.studies)):
        runs_path = os.path.join(a.studies, study, "runs.jsonl")
        if not os.path.exists(runs_path) or study not in windows:
            continue
        per_window = [r["metrics"]["train_seconds"] / r["metrics"]["epochs"] / windows[study]
                      for r in map(json.loads, open(runs_path)) if not r["failed"]]
        if not per_window:
            continue
        uq, arch, seq = pair_of(study)
        epoch_s = statistics.mean(per_window) * paper_train
        by_pair.setdefault((arch, seq), []).append(epoch_s)
        rows.append({"study": study, "runs": len(per_window), "paper_epoch_s": round(epoch_s, 2),
                     "study_core_hours": round(epoch_s * EPOCHS_PER_STUDY / 3600, 1)})
    if len(by_pair) != PAIRS:
        raise SystemExit(f"only {len(by_pair)} of the {PAIRS} (architecture, sequence) pairs measured")
    per_pair_h = {k: statistics.mean(v) * EPOCHS_PER_STUDY / 3600 for k, v in by_pair.items()}
    total = sum(per_pair_h.values()) * len(UQ_METHODS) * INPUT_SETS
    ranks = a.nodes * a.cores
    slowest = max(by_pair, key=lambda k: statistics.mean(by_pair[k]))
    chain_h = statistics.mean(by_pair[slowest]) * CHAIN_EPOCHS / 3600
    throughput_h = total / (ranks * a.efficiency)
    wall_h = max(throughput_h, chain_h)
    result = {"paper_train_windows": paper_train, "epochs_per_study": EPOCHS_PER_STUDY,
              "studies": PAIRS * len(UQ_METHODS) * INPUT_SETS, "measured_studies": len(rows),
              "core_hours": round(total, 1),
              "this_vm_2_cores_days": round(total / 2 / 24, 1),
              "cluster": {"nodes": a.nodes, "ranks_per_node": a.cores,
                          "efficiency": a.efficiency,
                          "throughput_bound_hours": round(throughput_h, 1),
                          "slowest_study": f"{slowest[0]} {slowest[1]}",
                          "slowest_study_chain_hours": round(chain_h, 1),
                          "wall_hours": round(wall_h, 1)},
              "per_study": rows,
              "per_pair_core_hours": {f"{k[0]} {k[1]}": round(v, 1) for k, v in per_pair_h.items()}}
    print(f"{'measured study (fused inputs)':44} {'epoch at paper scale':>21} {'study':>12}")
    for r in rows:
        print(f"{r['study']:44} {r['paper_epoch_s']:>19.1f} s {r['study_core_hours']:>9.1f} core-h")
    print(f"\n{result['studies']} studies x {EPOCHS_PER_STUDY} epochs: {total:.0f} core-hours; "
          f"this 2-core VM: {total / 48:.0f} days; {a.nodes} nodes x {a.cores} ranks at "
          f"{a.efficiency:.0%}: {throughput_h:.1f} h of throughput, but the slowest study "
          f"({slowest[0]} {slowest[1]}) is a chain of {CHAIN_EPOCHS:.0f} epochs, {chain_h:.0f} h: "
          f"wall time {wall_h:.0f} h")
    os.makedirs(os.path.dirname(a.json) or ".", exist_ok=True)
    with open(a.json, "w") as f:
        json.dump(result, f, indent=2)


if __name__ == "__main__":
    main()
