#!/usr/bin/env python3
"""Other novelty detectors than Regolith's, ranked on the same models (README, "Novel terrain"):
does a detector from the literature flag terrain the model never saw better than the novelty
score? For every leave-one-class-out model of an uncertainty study (scripts/uncertainty_study.py
--parts novel), `regolith eval --prediction-vectors` writes the network's features and the
terrain signature of the training, validation and test windows; each detector is fitted on the
training windows of the known classes and scored on the test windows, OOD AUROC unseen against
known. Nothing here feeds back into Regolith: it is the check that the novelty score is not
beaten by a detector it could have used.

    /usr/bin/python3 bench/python/novelty_detectors.py STUDY [--method ensemble-3]
        [--regolith build/clients/regolith] [--json FILE]

Detectors: entropy; Regolith's novelty score and its two densities; k nearest neighbours (k-th
distance) over the L2-normalised features (Sun et al. 2022), over the raw features and over the
standardised signature; relative Mahalanobis over the features (Ren et al. 2021); and the novelty
score averaged over 5 and 10 consecutive windows of a stretch (what a map cell crossed at walking
pace fuses). Needs numpy (scripts/setup.sh --python-bench installs it).
"""
import argparse
import json
import os
import re
import subprocess
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
VULPI = os.path.join(ROOT, "data", "specs", "vulpi.yaml")
CASES = ["CONCRETE", "DIRT_ROAD", "PLOUGHED", "UNPLOUGHED", "gravel"]


def auroc(known, unseen):
    """P(unseen scores above known), ties counted half (Mann-Whitney)."""
    s = np.concatenate([known, unseen])
    order = np.argsort(s, kind="mergesort")
    ranks = np.empty(len(s))
    ranks[order] = np.arange(1, len(s) + 1)
    sorted_s = s[order]
    # Average ranks over ties.
    _, first, counts = np.unique(sorted_s, return_index=True, return_counts=True)
    for f, c in zip(first, counts):
        if c > 1:
            ranks[order[f:f + c]] = f + (c + 1) / 2
    n1, n0 = len(unseen), len(known)
    return (ranks[n0:].sum() - n1 * (n1 + 1) / 2) / (n1 * n0)


def read_part(path):
    rows = [json.loads(line) for line in open(path)]
    classes = [k[2:] for k in rows[0] if k.startswith("p_")]
    feat = [k for k in rows[0] if k.startswith("feature_") and k[8:].isdigit()]
    sig = [k for k in rows[0] if k.startswith("signature_")]
    return {
        "label": np.array([r["label"] for r in rows]),
        "known": np.array([r["label"] in classes for r in rows]),
        "classes": classes,
        "recording": np.array([r["recording"] for r in rows]),
        "start_ns": np.array([r["start_ns"] for r in rows], dtype=np.int64),
        "entropy": np.array([r["predictive_entropy_nats"] for r in rows]),
        "novelty": np.array([r["novelty_score"] for r in rows]),
        "terrain": np.array([r["terrain_density_nll"] for r in rows]),
        "feature": np.array([r["feature_density_nll"] for r in rows]),
        "f": np.array([[r[k] for k in feat] for r in rows]),
        "s": np.array([[r[k] for k in sig] for r in rows]),
    }


def split_by(model):
    """`blocks` or `recording`: how MODEL's split was cut (bundle.yaml, provenance.split.by)."""
    found = re.search(r"^  split:\n    by: (\w+)", open(os.path.join(model, "bundle.yaml")).read(),
                      re.M)
    return found.group(1) if found else "blocks"


def prediction_vectors(regolith, model, data, folder, part):
    """read_part of `eval --part PART --prediction-vectors` of the case's model, kept in
    FOLDER/vectors-PART.jsonl and run only when that file is missing. No split flags: eval
    re-creates the split the bundle records. The test part of a model split by recording also
    gets the unseen classes' windows of untrained logs, as uncertainty_study.py's
    predictions.jsonl does (a class with one recording has no test windows otherwise)."""
    path = os.path.join(folder, f"vectors-{part}.jsonl")
    if not os.path.exists(path):
        print(f"{folder}: eval --part {part} --prediction-vectors", file=sys.stderr, flush=True)
        unseen = (["--unseen-from-untrained-logs"]
                  if part == "test" and split_by(model) == "recording" else [])
        subprocess.run([regolith, "eval", "--model", model, "--data", data, "--part", part,
                        "--prediction-vectors", "--predictions", path] + unseen,
                       check=True, stdout=subprocess.DEVNULL)
    return read_part(path)


def kth_distance(ref, query, k):
    d2 = (query ** 2).sum(1)[:, None] + (ref ** 2).sum(1)[None] - 2 * query @ ref.T
    return np.sqrt(np.maximum(np.sort(d2, 1)[:, k - 1], 0))


def unit(x):
    return x / (np.linalg.norm(x, axis=1, keepdims=True) + 1e-12)


def relative_mahalanobis(ref, labels, query):
    """Smallest class Mahalanobis distance (shared covariance) minus the one to a single
    Gaussian over all known windows."""
    classes = np.unique(labels)
    means = np.stack([ref[labels == c].mean(0) for c in classes])
    resid = ref - means[np.searchsorted(classes, labels)]
    eye = 1e-6 * np.eye(ref.shape[1])
    within = np.linalg.inv(resid.T @ resid / len(ref) + eye)
    background = np.linalg.inv(np.cov(ref.T) + eye)
    d = np.min([np.einsum("ij,jk,ik->i", query - m, within, query - m) for m in means], 0)
    z = query - ref.mean(0)
    return d - np.einsum("ij,jk,ik->i", z, background, z)


def stretch_means(part, score, k):
    """Mean of `score` over each run of k consecutive windows of one stretch (same recording,
    starts at most 1.5 steps apart); a run's truth is its first window's."""
    order = np.lexsort((part["start_ns"], part["recording"]))
    rec, start = part["recording"][order], part["start_ns"][order]
    gaps = np.diff(start)
    step = np.median(gaps[(gaps > 0) & (rec[1:] == rec[:-1])])
    breaks = np.r_[True, (rec[1:] != rec[:-1]) | (gaps > 1.5 * step)]
    stretch = np.cumsum(breaks)
    means, unseen = [], []
    for s in np.unique(stretch):
        idx = order[stretch == s]
        for i in range(len(idx) - k + 1):
            means.append(score[idx[i:i + k]].mean())
            unseen.append(not part["known"][idx[i]])
    means, unseen = np.array(means), np.array(unseen)
    return means[~unseen], means[unseen]


def detectors(train, test):
    ref = train["known"]
    f_ref, s_ref = train["f"][ref], train["s"][ref]
    mu, sd = s_ref.mean(0), s_ref.std(0) + 1e-9
    s_std_ref, s_std = (s_ref - mu) / sd, (test["s"] - mu) / sd
    labels = train["label"][ref]
    out = {
        "entropy": test["entropy"],
        "novelty score": test["novelty"],
        "terrain density": test["terrain"],
        "feature density": test["feature"],
        "relative Mahalanobis (features)": relative_mahalanobis(f_ref, labels, test["f"]),
    }
    for k in (1, 5, 20):
        out[f"kNN k={k} (unit features)"] = kth_distance(unit(f_ref), unit(test["f"]), k)
    out["kNN k=5 (features)"] = kth_distance(f_ref, test["f"], 5)
    out["kNN k=5 (signature)"] = kth_distance(s_std_ref, s_std, 5)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("study", help="an uncertainty study folder (scripts/uncertainty_study.py)")
    ap.add_argument("--method", default="ensemble-3")
    ap.add_argument("--regolith", default=os.path.join(ROOT, "build", "clients", "regolith"))
    ap.add_argument("--json", help="write the table as JSON")
    a = ap.parse_args()
    table = {}
    for case in CASES:
        folder = os.path.join(a.study, "novel", a.method, case)
        model = os.path.join(folder, "model")
        if not os.path.isdir(model):
            print(f"skipping {case}: no {model}", file=sys.stderr)
            continue
        data = (os.path.join(a.study, "gravel-site", "logs", "dataset.yaml") if case == "gravel"
                else VULPI)
        parts = {part: prediction_vectors(a.regolith, model, data, folder, part)
                 for part in ("train", "test")}
        test = parts["test"]
        for name, score in detectors(parts["train"], test).items():
            table.setdefault(name, {})[case] = auroc(score[test["known"]], score[~test["known"]])
        for k in (5, 10):
            known, unseen = stretch_means(test, test["novelty"], k)
            table.setdefault(f"novelty score, mean of {k} windows", {})[case] = auroc(known, unseen)
    cases = [c for c in CASES if any(c in r for r in table.values())]
    print("| detector | " + " | ".join(f"without {c}" for c in cases) + " | mean |")
    print("|---|" + "---|" * (len(cases) + 1))
    for name, r in table.items():
        v = [r[c] for c in cases]
        print(f"| {name} | " + " | ".join(f"{x:.3f}" for x in v) + f" | {np.mean(v):.3f} |")
    if a.json:
        json.dump({"method": a.method, "ood_auroc": table}, open(a.json, "w"), indent=2)


if __name__ == "__main__":
    main()
