#!/usr/bin/env bash
# Route quality against the independent reference (issue 16, README "Route quality"): every
# setting x planner below, 20 random pairs, 2-s budget, on the demo's map and on a 1000^2
# synthetic field, each route scored by bench/python/route_reference.py.
# Usage: bench/route_study.sh [OUT_DIR] [MAP.tif]   (MAP: the demo's export, demo-out/map.tif)
# Needs the build (make build) and scripts/setup.sh --python-bench. About 12 minutes.
set -euo pipefail
out=${1:-route-study}
demo=${2:-demo-out/map.tif}
mkdir -p "$out"
bench=build/bench/bench_routes
settings=("0 0" "2 0" "5 0" "2 0.2")
for map in "$demo" synthetic:1000; do
  tag=$( [ "$map" = "$demo" ] && echo demo || echo field1000 )
  for planner in informed-rrt* bit*; do
    for s in "${settings[@]}"; do
      read -r lambda cvar <<<"$s"
      name="$out/${tag}_${planner//\*/star}_l${lambda}_c${cvar}"
      [ -f "$name.score.json" ] && continue
      "$bench" --map "$map" --lambda "$lambda" --cvar "$cvar" --planner "$planner" --budget 2 \
        --pairs 20 --seed 7 --raster "$name.tif" --json "$name.json" > "$name.log"
      /usr/bin/python3 bench/python/route_reference.py "$name.tif" "$name.json" \
        --json "$name.score.json" | tail -1
    done
  done
done
/usr/bin/python3 - "$out" <<'PY'
import glob, json, os, sys
rows = []
for f in sorted(glob.glob(os.path.join(sys.argv[1], "*.score.json"))):
    s = json.load(open(f))["summary"]
    s["map"] = os.path.basename(f).split("_")[0]
    rows.append(s)
json.dump(rows, open(os.path.join(sys.argv[1], "route_study.json"), "w"), indent=1)
print("| map | planner | lambda | CVaR | worst ratio | <= 1.02 | <= 1.05 | worst wall s |")
print("|---|---|---|---|---|---|---|---|")
for s in rows:
    print(f"| {s['map']} | {s['planner']} | {s['risk_weight']:g} | {s['cvar_alpha']:g} | "
          f"{s['worst_ratio']:.3f} | {s['within_1_02']}/{s['planned']} | "
          f"{s['within_1_05']}/{s['planned']} | {s['worst_wall_s']:.2f} |")
PY
