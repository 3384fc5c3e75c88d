#!/usr/bin/env bash
# BOHB vs Hyperband vs random search on the same budget, over several seeds, on a small real
# task: the paper's CNN search space (1-3 conv blocks, filters, kernels, pool, batch size,
# dropout) plus the learning rate, on the Vulpi logs (IMU + wheels, 1.7-s windows every 0.2 s), budgets of
# 1-27 epochs (eta 3: four brackets), ITERATIONS Hyperband iterations. Prints the mean best
# validation loss against epochs spent and how many epochs BOHB needs to reach random search's
# final loss; writes $OUT/comparison.json. Studies run JOBS at a time, each single-threaded.
#   scripts/tune_benchmark.sh [OUT_DIR] [SEEDS] [ITERATIONS] [JOBS]
#   (defaults: /tmp/regolith-tune-bench, "1 2 3", 4, 2)
set -euo pipefail
OUT=${1:-/tmp/regolith-tune-bench}
SEEDS=${2:-"1 2 3"}
ITERATIONS=${3:-4}
JOBS=${4:-2}
BIN=${REGOLITH_BIN:-build/clients/regolith}
mkdir -p "$OUT"
cat > "$OUT/space.yaml" <<'YAML'
parameters:
  - {name: learning_rate, type: log-float, low: 1.0e-4, high: 0.1}
YAML
COMMON=(--data data/specs/vulpi.yaml --inputs fused --window 85 --step 10 --block-seconds 5
        --arch cnn --uq none --space "$OUT/space.yaml" --min-budget 1 --max-budget 27 --eta 3
        --iterations "$ITERATIONS" --workers 1)
study() {  # method seed
  "$BIN" tune "${COMMON[@]}" --method "$1" --seed "$2" --out "$OUT/$1-$2" > "$OUT/$1-$2.log" 2>&1
  echo "== $1, seed $2: $(grep -E '^study done' "$OUT/$1-$2.log")"
}
running=0
for seed in $SEEDS; do
  for method in bohb hyperband random; do
    study "$method" "$seed" &
    running=$((running + 1))
    if [ "$running" -ge "$JOBS" ]; then wait -n; running=$((running - 1)); fi
  done
done
wait
/usr/bin/env python3 - "$OUT" $SEEDS <<'PY'
import json, sys
out, seeds = sys.argv[1], sys.argv[2:]
def curve(method, seed):
    s = json.load(open(f"{out}/{method}-{seed}/summary.json"))
    return [(e, l) for e, l in s["best_loss_vs_epochs"] if l is not None], s["total_epochs"]
def best_at(c, epochs):
    v = [l for e, l in c if e <= epochs + 1e-9]
    return min(v) if v else None
result = {}
for m in ["bohb", "hyperband", "random"]:
    curves = [curve(m, s) for s in seeds]
    total = max(t for _, t in curves)
    points = []
    for f in [0.25, 0.5, 0.75, 1.0]:
        vals = [best_at(c, f * total) for c, _ in curves]
        vals = [v for v in vals if v is not None]
        points.append({"fraction": f, "epochs": f * total,
                       "mean_best_loss": sum(vals) / len(vals) if vals else None,
                       "seeds_with_a_full_budget_run": len(vals)})
    result[m] = {"total_epochs": total, "curve": points, "final": points[-1]["mean_best_loss"]}
# Epochs BOHB needs (per seed) to reach random search's final loss of the same seed.
ratios = []
for s in seeds:
    rc, rtotal = curve("random", s)
    target = min(l for _, l in rc)
    bc, _ = curve("bohb", s)
    reach = next((e for e, l in bc if l <= target), None)
    ratios.append(None if reach is None else reach / rtotal)
result["bohb_epochs_to_random_final_over_random_epochs"] = ratios
json.dump(result, open(f"{out}/comparison.json", "w"), indent=2)
print("method      epochs  mean best validation loss at 25/50/75/100 % of the epochs")
for m in ["bohb", "hyperband", "random"]:
    r = result[m]
    print(f"{m:10s} {r['total_epochs']:7.0f}  " + "  ".join(
        "   -  " if p["mean_best_loss"] is None else f"{p['mean_best_loss']:.4f}" for p in r["curve"]))
print("BOHB epochs to reach random search's final loss / random search's epochs, per seed:",
      ["not reached" if x is None else f"{x:.2f}" for x in ratios])
PY
