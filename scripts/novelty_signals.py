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
it is a diagnostic, never a detector). Where the case's model/bundle.yaml is there, also each rule
with the bundle's own validation quantiles, over the entropy and the two densities (the score
before session 23) and over all four signals: an ablation of the bundle's score, computed
exactly as Novelty.cpp does. Where the case also has validation.jsonl (`eval --part validation
--predictions`, which uncertainty_study.py writes since session 23), Fisher's sum with quantiles
taken from those rows instead, with the waveform ranked per predicted class (the bundle's rule,
up to the MC passes drawn afresh) and with every density ranked per predicted class too (a
candidate rule, README "Novel terrain").

Usage: scripts/novelty_signals.py STUDY_DIR [--method ensemble-3] [--json FILE]
"""
import argparse
import bisect
import json
import math
import os
import re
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
    if n == 0 or m == 0:
        return float("nan")  # a case without unseen (or known) windows ranks nothing
    return (rank_sum - n * (n + 1) / 2) / (n * m)


# bundle.yaml's novelty quantile keys, in RANKED's order.
QUANTILE_KEYS = ["entropy_quantiles", "density_quantiles", "feature_quantiles",
                 "waveform_quantiles"]


def share(knots, score):
    """ScoreQuantiles::share: the share of validation windows below, growing past 1 beyond."""
    top = knots[-1]
    if score >= top:
        spread = top - knots[len(knots) // 2]
        if not spread > 0:
            spread = max(abs(top), 1e-6)
        return 1 + (score - top) / spread
    if score < knots[0]:
        return 0.0
    j = bisect.bisect_right(knots, score) - 1
    width = knots[j + 1] - knots[j]
    return (j + ((score - knots[j]) / width if width > 0 else 0)) / (len(knots) - 1)


def tail_surprise(s, edge=0.01):
    """Novelty.cpp's -log(1 - share), continued past 1 - edge as an exponential tail."""
    if s <= 1 - edge:
        return -math.log(1 - max(s, 0.0))
    return -math.log(edge) + (s - (1 - edge)) / edge


def bundle_quantiles(path):
    """The novelty section's quantile lists of a bundle.yaml (flow sequences), by key, and the
    waveform's per-class lists (`waveform_class_quantiles`, a block sequence of flow sequences;
    an empty list where the class had too few validation windows)."""
    text = open(path).read()
    found = {}
    for key in QUANTILE_KEYS:
        m = re.search(rf"^\s*{key}:\s*\[([^\]]*)\]", text, flags=re.M)
        if m:
            found[key] = [float(v) for v in m.group(1).split(",")]
    m = re.search(r"^[ \t]*waveform_class_quantiles:[ \t]*\n((?:[ \t]*- \[[^\]]*\][ \t]*(?:\n|$))+)",
                  text, flags=re.M)
    if m:
        found["waveform_class_quantiles"] = [
            [float(v) for v in inner.split(",") if v.strip()]
            for inner in re.findall(r"- \[([^\]]*)\]", m.group(1))]
    return found


def waveform_share(quantiles, row, classes):
    """Novelty.cpp's waveformShare: among validation windows of the row's predicted class where
    the bundle has that class's quantiles, among all validation windows otherwise."""
    per_class = quantiles.get("waveform_class_quantiles", [])
    k = classes.index(row["predicted"]) if row.get("predicted") in classes else -1
    knots = per_class[k] if 0 <= k < len(per_class) and per_class[k] else None
    return share(knots or quantiles["waveform_quantiles"], row["waveform_residual"])


def bundle_rules(rows, unseen, quantiles):
    """OOD AUROC of both rules with the bundle's quantiles, over three and over four signals."""
    out = {}
    pairs = [(signal, QUANTILE_KEYS[i]) for i, signal in enumerate(RANKED)]
    classes = [k[2:] for k in rows[0] if k.startswith("p_")]  # the model's order
    for label, used in (("entropy + two densities", pairs[:3]), ("all four signals", pairs)):
        if any(q not in quantiles or s not in rows[0] for s, q in used):
            continue
        shares = [[waveform_share(quantiles, r, classes) if s == "waveform_residual"
                   else share(quantiles[q], r[s]) for s, q in used] for r in rows]
        for rule, combine in (("largest share", max),
                              ("Fisher", lambda v: sum(tail_surprise(x) for x in v))):
            combined = [combine(v) for v in shares]
            out[f"{rule}, {label}"] = auroc([v for v, u in zip(combined, unseen) if u],
                                            [v for v, u in zip(combined, unseen) if not u])
    return out


def knots_of(scores):
    """ScoreQuantiles::of: 101 quantiles, linearly interpolated."""
    v = sorted(scores)
    out = []
    for q in range(101):
        at = (len(v) - 1) * q / 100
        lo = int(at)
        hi = min(lo + 1, len(v) - 1)
        out.append(v[lo] + (at - lo) * (v[hi] - v[lo]))
    return out


def validation_rules(rows, unseen, validation, min_class_windows=20):
    """Fisher over the four signals with quantiles from validation rows: the waveform ranked
    per predicted class (the bundle's rule), and every density ranked per predicted class."""
    if any(key not in validation[0] or key not in rows[0] for key in RANKED):
        return {}
    pooled = {key: knots_of([r[key] for r in validation]) for key in RANKED}
    per_class = {}
    for key in RANKED:
        by = {}
        for r in validation:
            by.setdefault(r.get("predicted"), []).append(r[key])
        per_class[key] = {c: knots_of(v) for c, v in by.items() if len(v) >= min_class_windows}
    out = {}
    for label, ranked_per_class in (("waveform per class", RANKED[3:]),
                                    ("densities and waveform per class", RANKED[1:])):
        def knots(key, row):
            own = per_class[key].get(row.get("predicted")) if key in ranked_per_class else None
            return own or pooled[key]
        combined = [sum(tail_surprise(share(knots(key, r), r[key])) for key in RANKED)
                    for r in rows]
        out[f"Fisher, validation rows, {label}"] = auroc(
            [v for v, u in zip(combined, unseen) if u], [v for v, u in zip(combined, unseen) if not u])
    return out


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
    bundle = os.path.join(os.path.dirname(path), "model", "bundle.yaml")
    if os.path.exists(bundle):
        out.update(bundle_rules(rows, unseen, bundle_quantiles(bundle)))
    validation = os.path.join(os.path.dirname(path), "validation.jsonl")
    if os.path.exists(validation):
        out.update(validation_rules(rows, unseen, [json.loads(line) for line in open(validation)]))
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
    names += [f"{rule}, {label}" for label in ("entropy + two densities", "all four signals")
              for rule in ("largest share", "Fisher")]
    names += [f"Fisher, validation rows, {label}"
              for label in ("waveform per class", "densities and waveform per class")]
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
