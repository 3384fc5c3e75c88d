#!/usr/bin/env python3
"""How far novel-terrain detection could go on the same models (README, "Novel terrain").

For every leave-one-class-out case of an uncertainty study (scripts/uncertainty_study.py --parts
novel, with or without --site), detectors that are *told* which windows are unseen, so they are
diagnostics and never detectors:

  - over the per-window numbers the novelty score is made of (entropy, mutual information,
    terrain density, feature density, waveform residual and the class probabilities): the best
    of a linear and a quadratic logistic regression and a k-nearest-neighbour vote in their
    normal scores, cross-validated over 20-s stretches of the test part. A rule combining these
    numbers window by window, without being told, can hardly do better;
  - over the terrain signature and over the network's features (`eval --prediction-vectors`): a
    ridge logistic regression fitted on the *training* part's windows, the unseen class
    included (training never saw them), scored on the test part. High here and low above: the
    unseen class is in the window, but the signals do not keep what tells it apart.

Beside them, unsupervised: the bundle's novelty score, the best single signal, and the k-th
nearest training window in the standardised signature (bench/python/novelty_detectors.py). Needs
numpy (scripts/setup.sh --python-bench installs it).

    /usr/bin/python3 bench/python/novelty_ceiling.py STUDY [STUDY ...] [--method ensemble-3]
        [--regolith build/clients/regolith] [--json FILE]
"""
import argparse
import json
import os
import sys
from statistics import NormalDist

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from novelty_detectors import (ROOT, VULPI, auroc, kth_distance,  # noqa: E402
                                prediction_vectors, split_by)

VULPI_CLASSES = {"CONCRETE", "DIRT_ROAD", "PLOUGHED", "UNPLOUGHED"}
SIGNALS = ["predictive_entropy_nats", "mutual_information_nats", "terrain_density_nll",
           "feature_density_nll", "waveform_residual"]
STRETCH_NS = 20_000_000_000  # cross-validation groups: 20 s of one recording
NEIGHBOURS = 25


def full_spec(study, folder, case):
    """The spec holding every class of the case's study (uncertainty_study.py's layout)."""
    if case in VULPI_CLASSES:
        return VULPI
    site = os.path.join(study, "gravel-site", "logs", "dataset.yaml")
    if case == "gravel" and os.path.exists(site):
        return site
    # --site: the site's dataset.yaml in known.yaml's root, as scripts/defaults_study.py lays
    # its simulated sites out.
    for line in open(os.path.join(folder, "known.yaml")):
        if line.startswith("root:"):
            return os.path.join(line.split(":", 1)[1].strip(), "dataset.yaml")
    raise SystemExit(f"{folder}/known.yaml has no root")


def normal_scores(x):
    """Each column replaced by the normal quantiles of its ranks (ties broken by order)."""
    r = np.argsort(np.argsort(x, axis=0, kind="mergesort"), axis=0)
    inv = np.vectorize(NormalDist().inv_cdf)
    return inv((r + 0.5) / len(x))


def quadratic(z):
    """z, its squares and its pairwise products."""
    i, j = np.triu_indices(z.shape[1], 1)
    return np.hstack([z, z ** 2, z[:, i] * z[:, j]])


def signal_ceiling(rows, folds=5):
    """Three detectors told which windows are unseen, cross-validated over 20-s stretches, over
    the rows' signals and probabilities in normal scores: a ridge logistic regression, the same
    over a quadratic expansion, and a k-nearest-neighbour vote (each vote weighted by the
    inverse of its class's share). Each estimates, from below up to sampling noise, what a rule
    could reach; the largest is reported, with all three."""
    probs = sorted(k for k in rows[0] if k.startswith("p_"))
    z = normal_scores(np.array([[r.get(k, 0.0) for k in SIGNALS + probs] for r in rows],
                               dtype=float))
    classes = {k[2:] for k in probs}
    unseen = np.array([r["label"] not in classes for r in rows])
    groups = np.array([f"{r['recording']}@{r['start_ns'] // STRETCH_NS}" for r in rows])
    order = np.unique(groups)
    np.random.default_rng(0).shuffle(order)
    fold_of = {g: i % folds for i, g in enumerate(order)}
    fold = np.array([fold_of[g] for g in groups])
    scores = {name: np.zeros(len(rows)) for name in ("linear", "quadratic", "kNN")}
    zq = quadratic(z)
    for k in range(folds):
        ref, query = fold != k, fold == k
        for name, x in (("linear", z), ("quadratic", zq)):
            w = logistic(x[ref], unseen[ref])
            scores[name][query] = np.hstack([x[query], np.ones((query.sum(), 1))]) @ w
        distance = ((z[query][:, None, :] - z[ref][None, :, :]) ** 2).sum(2)
        votes = unseen[ref][np.argsort(distance, axis=1)[:, :NEIGHBOURS]]
        share = max(unseen[ref].mean(), 1e-9)
        scores["kNN"][query] = votes.mean(1) / share - (~votes).mean(1) / max(1 - share, 1e-9)
    return {name: auroc(s[~unseen], s[unseen]) for name, s in scores.items()}


def logistic(x, y, ridge=1.0, iterations=25):
    """Class-balanced ridge logistic regression by Newton's method; returns the weights."""
    x = np.hstack([x, np.ones((len(x), 1))])
    weight = np.where(y, 0.5 / max(y.mean(), 1e-9), 0.5 / max(1 - y.mean(), 1e-9))
    w = np.zeros(x.shape[1])
    for _ in range(iterations):
        p = 1 / (1 + np.exp(-np.clip(x @ w, -30, 30)))
        grad = x.T @ (weight * (p - y)) + ridge * w
        hess = (x * (weight * p * (1 - p))[:, None]).T @ x + ridge * np.eye(len(w))
        w -= np.linalg.solve(hess, grad)
    return w


def vector_ceiling(train, test, key):
    """Logistic regression unseen-vs-known on train[key], standardised on train, AUROC on test."""
    mu, sd = train[key].mean(0), train[key].std(0) + 1e-9
    w = logistic((train[key] - mu) / sd, ~train["known"])
    score = np.hstack([(test[key] - mu) / sd, np.ones((len(test[key]), 1))]) @ w
    return auroc(score[test["known"]], score[~test["known"]])


def case_figures(study, folder, case, regolith):
    rows = [json.loads(line) for line in open(os.path.join(folder, "predictions.jsonl"))]
    classes = {k[2:] for k in rows[0] if k.startswith("p_")}
    unseen = np.array([r["label"] not in classes for r in rows])
    single = {k: auroc(np.array([r[k] for r, u in zip(rows, unseen) if not u]),
                       np.array([r[k] for r, u in zip(rows, unseen) if u])) for k in SIGNALS}
    novelty = np.array([r["novelty_score"] for r in rows])
    out = {"novelty score": auroc(novelty[~unseen], novelty[unseen]),
           "best single signal": max(single.values()),
           }
    learners = signal_ceiling(rows)
    out["supervised, over the signals (best of three)"] = max(learners.values())
    out.update({f"supervised, over the signals, {k}": v for k, v in learners.items()})
    data = full_spec(study, folder, case)
    model = os.path.join(folder, "model")
    if split_by(model) == "recording":
        # The unseen class's windows of untrained logs are in the test rows and in the train
        # part's, so a detector told the answer on the train part would be scored on them.
        raise SystemExit(f"{folder}: a study by recording (--novel-split recording) has the "
                         "unseen windows in both parts; the ceiling reads block studies only")
    train, test = (prediction_vectors(regolith, model, data, folder, p)
                   for p in ("train", "test"))
    ref = train["known"]
    mu, sd = train["s"][ref].mean(0), train["s"][ref].std(0) + 1e-9
    knn = kth_distance((train["s"][ref] - mu) / sd, (test["s"] - mu) / sd, 5)
    out["kNN k=5 (signature), unsupervised"] = auroc(knn[test["known"]], knn[~test["known"]])
    out["supervised, over the signature"] = vector_ceiling(train, test, "s")
    out["supervised, over the network's features"] = vector_ceiling(train, test, "f")
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("studies", nargs="+", help="uncertainty study folders")
    ap.add_argument("--method", default="ensemble-3")
    ap.add_argument("--regolith", default=os.path.join(ROOT, "build", "clients", "regolith"))
    ap.add_argument("--json", help="write every figure as JSON")
    a = ap.parse_args()
    table = {}
    for study in a.studies:
        root = os.path.join(study, "novel", a.method)
        for case in sorted(os.listdir(root)):
            folder = os.path.join(root, case)
            if not os.path.exists(os.path.join(folder, "predictions.jsonl")):
                continue
            figures = case_figures(study, folder, case, a.regolith)
            table.setdefault(study, {})[case] = figures
            print(f"{study} without {case}: " +
                  "; ".join(f"{k} {v:.3f}" for k, v in figures.items()), flush=True)
    if a.json:
        json.dump({"method": a.method, "ood_auroc": table}, open(a.json, "w"), indent=2)


if __name__ == "__main__":
    main()
