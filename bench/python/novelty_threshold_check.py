#!/usr/bin/env python3
"""The novelty threshold on held-out data (README, "Training measures the false alarms too"):
the bundle's rule (Fisher's sum over the four signals' shares among validation windows, the
threshold exceeded by 5 % of validation windows) against an out-of-block threshold, where each
validation block's windows are ranked against the quantiles of the *other* blocks only, as a new
block's windows are. Prints, for each, the share of known test windows flagged (false alarms)
and, for leave-one-class-out cases, the share of unseen windows flagged.

    /usr/bin/python3 bench/python/novelty_threshold_check.py cv CV_DIR SPEC
        every fold-K of `regolith train --cross-validate --out CV_DIR` (5-s blocks); predicts
        each fold's validation and test parts with `regolith eval --predictions` (kept beside
        the bundle as validation.jsonl / test.jsonl)
    /usr/bin/python3 bench/python/novelty_threshold_check.py cases CASE_DIR ...
        cases of `scripts/uncertainty_study.py --parts novel`: each CASE_DIR's validation.jsonl
        and predictions.jsonl (known and unseen test windows)
    /usr/bin/python3 bench/python/novelty_threshold_check.py shares STUDY_DIR ...
        studies of `scripts/uncertainty_study.py --parts novel`, each trained at its own
        `--novelty-false-alarm` (read from the bundles): per study, the validation share the
        threshold was set to, the known test windows flagged (mean and worst case) and the
        unseen windows flagged per case, from each case's eval.json

A block is a run of a recording's windows whose starts are one step apart (a gap starts the
next). The rule is recomputed from the rows as Novelty.cpp computes it (quantiles of the
validation rows, the waveform ranked per predicted class with >= 20 windows); the figures move
from training's by the MC passes that eval draws afresh. Needs numpy.
"""
import json
import math
import os
import subprocess
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "scripts"))
from novelty_signals import knots_of, share, tail_surprise  # noqa: E402

SIGNALS = ["predictive_entropy_nats", "terrain_density_nll", "feature_density_nll",
           "waveform_residual"]
MIN_CLASS_WINDOWS = 20  # NoveltyModel::kMinClassWindows
REGOLITH = os.environ.get("REGOLITH", os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                                   "..", "..", "build", "clients", "regolith"))


def read_rows(path):
    return [json.loads(line) for line in open(path)]


def blocks(rows, gap_ns=0.25e9):
    """A block id per row: a new one where the recording changes or the start jumps."""
    out, block, previous = [], -1, None
    for r in rows:
        if previous is None or r["recording"] != previous[0] or r["start_ns"] - previous[1] > gap_ns:
            block += 1
        previous = (r["recording"], r["start_ns"])
        out.append(block)
    return np.array(out)


def statistics(rows, reference):
    """Fisher's sum for each row, its shares among the reference rows."""
    pooled = {key: knots_of([r[key] for r in reference]) for key in SIGNALS}
    by_class = {}
    for r in reference:
        by_class.setdefault(r["predicted"], []).append(r["waveform_residual"])
    per_class = {c: knots_of(v) for c, v in by_class.items() if len(v) >= MIN_CLASS_WINDOWS}
    out = []
    for r in rows:
        total = sum(tail_surprise(share(pooled[key], r[key])) for key in SIGNALS[:3])
        knots = per_class.get(r["predicted"]) or pooled["waveform_residual"]
        out.append(total + tail_surprise(share(knots, r["waveform_residual"])))
    return np.array(out)


def upper_quantile(values, false_alarm=0.05):
    """Novelty.cpp's upperQuantile: the value that `false_alarm` of the values exceed."""
    v = np.sort(values)
    keep = math.ceil((1 - false_alarm) * len(v))
    return v[min(len(v) - 1, max(keep - 1, 0))]


def thresholds(validation):
    """(the bundle's rule, the out-of-block rule) and the number of validation blocks."""
    in_sample = statistics(validation, validation)
    ids = blocks(validation)
    out_of_block = np.empty(len(validation))
    for b in np.unique(ids):
        own = ids == b
        out_of_block[own] = statistics([r for r, o in zip(validation, own) if o],
                                       [r for r, o in zip(validation, own) if not o])
    return upper_quantile(in_sample), upper_quantile(out_of_block), len(np.unique(ids))


def predictions(bundle, spec, part):
    path = os.path.join(bundle, f"{part}.jsonl")
    if not os.path.exists(path):
        subprocess.run([REGOLITH, "eval", "--model", bundle, "--data", spec, "--part", part,
                        "--predictions", path], check=True, capture_output=True)
    return read_rows(path)


def check(validation, test, classes):
    today, held_out, n_blocks = thresholds(validation)
    unseen = np.array([r["label"] not in classes for r in test])
    scores = statistics(test, validation)
    result = {"validation_blocks": n_blocks}
    for name, t in (("bundle", today), ("out_of_block", held_out)):
        result[name] = {"threshold": float(t),
                        "known_flagged": float(np.mean(scores[~unseen] > t))}
        if unseen.any():
            result[name]["unseen_flagged"] = float(np.mean(scores[unseen] > t))
    return result


def line(name, r):
    text = (f"{name}: {r['validation_blocks']} validation blocks; false alarms "
            f"{100 * r['bundle']['known_flagged']:.1f} % -> "
            f"{100 * r['out_of_block']['known_flagged']:.1f} %")
    if "unseen_flagged" in r["bundle"]:
        text += (f"; unseen flagged {100 * r['bundle']['unseen_flagged']:.1f} % -> "
                 f"{100 * r['out_of_block']['unseen_flagged']:.1f} %")
    return text


def bundle_false_alarm(bundle_yaml):
    """novelty.false_alarm of a bundle (0.05 for bundles written before it was recorded)."""
    for text in open(bundle_yaml):
        key, _, value = text.strip().partition(":")
        if key == "false_alarm":
            return float(value)
    return 0.05


def operating_point(study):
    """The operating point of one leave-one-class-out study, from its cases' eval.json."""
    root = os.path.join(study, "novel")
    cases = {}
    for method in sorted(os.listdir(root)):
        for case in sorted(os.listdir(os.path.join(root, method))):
            path = os.path.join(root, method, case)
            if not os.path.exists(os.path.join(path, "eval.json")):
                continue
            j = json.load(open(os.path.join(path, "eval.json")))
            cases[case] = {"false_alarm": bundle_false_alarm(os.path.join(path, "model",
                                                                          "bundle.yaml")),
                           "known_flagged": j["known_flagged_share"],
                           "unseen_flagged": j["unseen_terrain"]["flagged_share"],
                           "auroc_novelty": j["unseen_terrain"]["auroc_novelty"]}
    known = [c["known_flagged"] for c in cases.values()]
    unseen = [c["unseen_flagged"] for c in cases.values()]
    return {"false_alarm": sorted({c["false_alarm"] for c in cases.values()}),
            "known_flagged_mean": float(np.mean(known)), "known_flagged_worst": float(np.max(known)),
            "unseen_flagged_mean": float(np.mean(unseen)), "cases": cases}


def main():
    if len(sys.argv) < 3 or sys.argv[1] not in ("cv", "cases", "shares"):
        sys.exit(__doc__)
    results = {}
    if sys.argv[1] == "shares":
        for study in sys.argv[2:]:
            r = results[study] = operating_point(study)
            per_case = ", ".join(f"{name} {100 * c['unseen_flagged']:.0f} %"
                                 for name, c in r["cases"].items())
            print(f"{study}: validation {', '.join(f'{100 * f:g} %' for f in r['false_alarm'])}; "
                  f"known flagged {100 * r['known_flagged_mean']:.1f} % (worst "
                  f"{100 * r['known_flagged_worst']:.1f} %); unseen flagged "
                  f"{100 * r['unseen_flagged_mean']:.1f} % ({per_case})", flush=True)
        print(json.dumps(results, indent=1))
        return
    if sys.argv[1] == "cv":
        if len(sys.argv) != 4:
            sys.exit(__doc__)
        cv, spec = sys.argv[2], sys.argv[3]
        for fold in sorted(d for d in os.listdir(cv) if d.startswith("fold-")):
            bundle = os.path.join(cv, fold)
            validation = predictions(bundle, spec, "validation")
            classes = [k[2:] for k in validation[0] if k.startswith("p_")]
            results[fold] = check(validation, predictions(bundle, spec, "test"), classes)
            print(line(fold, results[fold]), flush=True)
        for rule in ("bundle", "out_of_block"):
            shares = [r[rule]["known_flagged"] for r in results.values()]
            print(f"{rule}: mean false alarms {100 * np.mean(shares):.1f} %, worst fold "
                  f"{100 * np.max(shares):.1f} %")
    else:
        for case in sys.argv[2:]:
            validation = read_rows(os.path.join(case, "validation.jsonl"))
            classes = [k[2:] for k in validation[0] if k.startswith("p_")]
            test = read_rows(os.path.join(case, "predictions.jsonl"))
            results[case] = check(validation, test, classes)
            print(line(case, results[case]), flush=True)
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
