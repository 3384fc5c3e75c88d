#!/usr/bin/env python3
"""Each novelty signal on its own, from `scripts/uncertainty_study.py --parts novel` (README,
"Uncertainty per method"). Standard library only.

For every case of the study (a class left out of training; the simulator's gravel), reads the
`eval --predictions` rows and prints the OOD AUROC (unseen-class windows against known ones) of
the predictive entropy, the mutual information, the terrain density, the feature density, the
waveform residual (bundles since session 23) and the bundle's novelty score. Then the two rules
a bundle combines its signals' ranks by (Novelty.h), the largest rank and Fisher's method, with
the ranks taken among the *known test* windows instead of the validation windows: the ceiling of
what better-estimated validation quantiles could give each rule (it peeks at the test part, so
it is a diagnostic, never a detector).

Usage: scripts/novelty_signals.py STUDY_DIR [--method ensemble-3] [--json FILE]
"""
import argparse
import bisect
import json
import math
import os
import sys

SIGNALS = [("entropy", "predictive_entropy_nats"), ("MI", "mutual_information_nats"),
           ("terrain density", "terrain_density_nll"), ("feature density", "feature_density_nll"),
           ("waveform residual", "waveform_residual"), ("novelty score", "novelty_score")]
# The signals a bundle ranks (the mutual information and the score itself are not among them).
RANKED = ["predictive_entropy_nats", "terrain_density_nll", "feature_density_nll",
          "waveform_residual"]


def auroc(positive, negative):
    """P(a positive scores above a negative), ties counted half (the Mann-Whitney U)."""
    scored = sorted([(v, 1) for v in positive] + [(v, 0) for v in negative])
    rank_sum, i = 0.0, 0
    while i < len(scored):
        j = i
        while j < len(scored) and scored[j][0] == scored[i][0]:
            j += 1
        mid = (i + j + 1) / 2  # ranks i+1..j share their mean
        rank_sum += mid * sum(1 for k in range(i, j) if scored[k][1])
        i = j
    n, m = len(positive), len(negative)
    return (rank_sum - n * (n + 1) / 2) / (n * m)


def case_figures(path):
    rows = [json.loads(line) for line in open(path)]
    known_classes = {k[2:] for k in rows[0] if k.startswith("p_")}
    unseen = [r["label"] not in known_classes for r in rows]
    out = {"unseen_windows": sum(unseen), "known_windows": len(rows) - sum(unseen)}
    for name, key in SIGNALS:
        if key not in rows[0]:
            continue
        values = [r[key] for r in rows]
        out[name] = auroc([v for v, u in zip(values, unseen) if u],
                          [v for v, u in zip(values, unseen) if not u])
    present = [key for key in RANKED if key in rows[0]]
    references = {key: sorted(r[key] for r, u in zip(rows, unseen) if not u) for key in present}
    ranks = [[bisect.bisect_left(references[key], r[key]) / len(references[key])
              for key in present] for r in rows]
    edge = 0.5 / out["known_windows"]  # keeps -log(1 - rank) finite
    for rule, combine in (("largest rank", max),
                          ("Fisher", lambda rs: -sum(math.log(max(1 - x, edge)) for x in rs))):
        combined = [combine(rs) for rs in ranks]
        out[f"{rule}, test-referenced"] = auroc([v for v, u in zip(combined, unseen) if u],
                                                [v for v, u in zip(combined, unseen) if not u])
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("study")
    ap.add_argument("--method", default="ensemble-3")
    ap.add_argument("--json", default="")
    a = ap.parse_args()
    base = os.path.join(a.study, "novel", a.method)
    if not os.path.isdir(base):
        sys.exit(f"{base}: no such folder (run scripts/uncertainty_study.py --parts novel first)")
    cases = sorted(c for c in os.listdir(base)
                   if os.path.exists(os.path.join(base, c, "predictions.jsonl")))
    if not cases:
        sys.exit(f"{base}: no case has a predictions.jsonl")
    figures = {c: case_figures(os.path.join(base, c, "predictions.jsonl")) for c in cases}
    names = [n for n, _ in SIGNALS] + ["largest rank, test-referenced", "Fisher, test-referenced"]
    print(f"| OOD AUROC ({a.method}) | " + " | ".join(f"without {c}" for c in cases) + " | mean |")
    print("|---|" + "---|" * (len(cases) + 1))
    for n in names:
        values = [figures[c].get(n) for c in cases]
        if any(v is None for v in values):
            continue
        print(f"| {n} | " + " | ".join(f"{v:.3f}" for v in values) +
              f" | {sum(values) / len(values):.3f} |")
    if a.json:
        json.dump(figures, open(a.json, "w"), indent=2, sort_keys=True)


if __name__ == "__main__":
    main()
