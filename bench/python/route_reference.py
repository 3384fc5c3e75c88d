#!/usr/bin/python3
"""An independent optimum for Regolith's routes (issue 16, README "Route quality").

Reads the planner's cost-per-metre raster (band "planner_cost_per_m" of a GeoTIFF, NaN on
obstacles) and the routes `build/bench/bench_routes` planned on it, then for every route:
  - the reference: scikit-image's MCP_Geometric (8-connected Dijkstra) from the start's cell to
    the goal's, the cell path from the start point to the goal point shortened greedily by
    straight chords that cost no more than the path they replace, every segment priced by the
    exact line integral over the cells it crosses (this file's own traversal, not Regolith's);
  - Regolith's route priced the same way: its reported cost must match to 1e-6 relative;
  - ratio = Regolith's exact cost / the reference's.
Prints one line per route and a summary (worst ratio, how many within 1.02 and 1.05, worst
wall time); --json writes it all.

Needs python3-skimage and python3-gdal (scripts/setup.sh --python-bench).
Usage: bench/python/route_reference.py RASTER.tif ROUTES.json [--json OUT.json]
"""
import argparse
import json
import math
import sys

import numpy as np
from osgeo import gdal
from skimage.graph import MCP_Geometric


def load_raster(path):
    ds = gdal.Open(path)
    band = None
    for i in range(1, ds.RasterCount + 1):
        if ds.GetRasterBand(i).GetDescription() == "planner_cost_per_m":
            band = ds.GetRasterBand(i)
    if band is None:
        sys.exit(f"{path}: no band 'planner_cost_per_m'")
    cost = band.ReadAsArray().astype(np.float64)  # north-up: row 0 is the northern edge
    gt = ds.GetGeoTransform()
    if abs(abs(gt[1]) - abs(gt[5])) > 1e-12 or gt[2] or gt[4]:
        sys.exit("cells must be square and north-up")
    return cost, gt


class Field:
    def __init__(self, cost, gt):
        self.cost = np.where(np.isnan(cost), np.inf, cost)
        self.gt = gt
        self.res = gt[1]

    def to_cell(self, p):  # continuous (column, row) in cell units
        return np.array([(p[0] - self.gt[0]) / self.gt[1], (p[1] - self.gt[3]) / self.gt[5]])

    def centre(self, row, col):
        return (self.gt[0] + (col + 0.5) * self.gt[1], self.gt[3] + (row + 0.5) * self.gt[5])

    def segment(self, p, q):
        """Exact integral of cost-per-metre along p -> q (map metres)."""
        a, b = self.to_cell(p), self.to_cell(q)
        d = b - a
        length = math.hypot(*d) * self.res
        if length == 0:
            return 0.0
        ts = [np.array([0.0, 1.0])]
        for axis in (0, 1):
            if d[axis] != 0:
                lo, hi = sorted((a[axis], b[axis]))
                ks = np.arange(math.floor(lo) + 1, math.ceil(hi))
                ts.append((ks - a[axis]) / d[axis])
        t = np.unique(np.concatenate(ts))
        t = t[(t >= 0) & (t <= 1)]
        mid = (t[:-1] + t[1:]) / 2
        cols = np.floor(a[0] + mid * d[0]).astype(int)
        rows = np.floor(a[1] + mid * d[1]).astype(int)
        rows_n, cols_n = self.cost.shape
        inside = (rows >= 0) & (cols >= 0) & (rows < rows_n) & (cols < cols_n)
        if not inside.all():
            return math.inf
        w = self.cost[rows, cols]
        pieces = np.diff(t) * length
        keep = pieces > 1e-9 * self.res
        return float(np.sum(w[keep] * pieces[keep])) if np.all(np.isfinite(w[keep])) else math.inf

    def route(self, points):
        return sum(self.segment(points[k - 1], points[k]) for k in range(1, len(points)))


def reference(field, start, goal, mcp):
    cs, cg = field.to_cell(start), field.to_cell(goal)
    s = (int(math.floor(cs[1])), int(math.floor(cs[0])))
    g = (int(math.floor(cg[1])), int(math.floor(cg[0])))
    mcp.find_costs([s], [g])
    cells = mcp.traceback(g)
    path = [tuple(start)] + [field.centre(r, c) for r, c in cells] + [tuple(goal)]
    # Greedy chord smoothing: from each kept point, the farthest later one whose chord costs
    # no more than the path to it; a scan gives up after 40 chords in a row that do not pay.
    seg = [field.segment(path[k - 1], path[k]) for k in range(1, len(path))]
    out, i = [path[0]], 0
    while i < len(path) - 1:
        best, along, misses = i + 1, seg[i], 0
        for j in range(i + 2, len(path)):
            along += seg[j - 1]
            if field.segment(path[i], path[j]) <= along * (1 + 1e-12):
                best, misses = j, 0
            else:
                misses += 1
                if misses > 40:
                    break
        out.append(path[best])
        i = best
    return field.route(out), field.route(path)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("raster")
    ap.add_argument("routes")
    ap.add_argument("--json")
    a = ap.parse_args()
    cost, gt = load_raster(a.raster)
    field = Field(cost, gt)
    mcp = MCP_Geometric(field.cost * field.res, fully_connected=True)
    runs = json.load(open(a.routes))
    rows, worst_report = [], 0.0
    for k, r in enumerate(runs["routes"]):
        ref, raw = reference(field, r["start"], r["goal"], mcp)
        row = {"start": r["start"], "goal": r["goal"], "reference": ref, "mcp_path": raw,
               "wall_s": r["wall_s"]}
        if "waypoints" in r:
            exact = field.route(r["waypoints"])
            row.update(regolith=exact, reported=r["cost"], ratio=exact / ref if ref > 0 else 1.0,
                       stage=r.get("stage"))
            report_error = abs(r["cost"] - exact) / max(exact, 1e-12)
            worst_report = max(worst_report, report_error)
            print(f"{k + 1:2d} ratio {row['ratio']:.4f}  regolith {exact:10.3f}  reference "
                  f"{ref:10.3f}  (mcp {raw:10.3f})  reported-vs-exact {report_error:.1e}  "
                  f"{r['wall_s']:.2f} s  {r.get('stage')}")
        else:
            row["error"] = r["error"]
            print(f"{k + 1:2d} no route: {r['error']}")
        rows.append(row)
    ratios = [x["ratio"] for x in rows if "ratio" in x]
    summary = {
        "planner": runs["planner"], "risk_weight": runs["risk_weight"],
        "cvar_alpha": runs["cvar_alpha"], "budget_s": runs["budget_s"],
        "grid_seed": runs["grid_seed"], "routes": len(rows), "planned": len(ratios),
        "worst_ratio": max(ratios) if ratios else None,
        "mean_ratio": sum(ratios) / len(ratios) if ratios else None,
        "within_1_02": sum(x <= 1.02 for x in ratios), "within_1_05": sum(x <= 1.05 for x in ratios),
        "worst_wall_s": max(x["wall_s"] for x in rows),
        "worst_reported_vs_exact": worst_report,
    }
    print(json.dumps(summary))
    if a.json:
        json.dump({"summary": summary, "routes": rows}, open(a.json, "w"), indent=1)


if __name__ == "__main__":
    main()
