#!/usr/bin/env python3
"""Does the disagreement of models that read different sensors add to Regolith's novelty score?
(README, "Novel terrain"; session 22.) Leave-one-class-out on Vulpi with Regolith itself: for
each class c, three bundles trained without c at the defaults, 5-s blocks, on all inputs, on
`--inputs imu` and on `--inputs wheels`; each evaluated on the full spec (`eval --part test` and
`--part validation --predictions`), rows matched by recording and start time.

Signals per test window: the all-inputs bundle's novelty score and entropy, and the
Jensen-Shannon divergence between the imu and wheels bundles' probabilities (js; js3: the mean
over the three pairs). Fusion as the novelty score fuses its own three: each signal ranked among
the known validation windows, the largest rank taken. Prints the OOD AUROC of each (unseen test
windows against known ones) per left-out class and the means.

    /usr/bin/python3 bench/python/sensor_group_novelty.py [--out DIR] [--regolith PATH] [--jobs 2]

numpy only (and `regolith`).
"""
import argparse
import concurrent.futures as cf
import json
import os
import re
import subprocess

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
VULPI = os.path.join(ROOT, "data", "specs", "vulpi.yaml")
CLASSES = ["CONCRETE", "DIRT_ROAD", "PLOUGHED", "UNPLOUGHED"]
INPUTS = ["fused", "imu", "wheels"]


def prepare(regolith, out, left_out, inputs):
    """Trains the bundle without `left_out` on `inputs` and writes its two predictions files."""
    folder = os.path.join(out, left_out, inputs)
    os.makedirs(folder, exist_ok=True)
    spec = open(VULPI).read()
    known = [c for c in CLASSES if c != left_out]
    spec = re.sub(r"^classes:.*$", "classes: [" + ", ".join(known) + "]", spec, flags=re.M)
    spec = re.sub(r"^root:.*$", "root: " + os.path.join(ROOT, "..", "shared", "data", "vulpi"),
                  spec, flags=re.M)
    open(os.path.join(folder, "known.yaml"), "w").write(spec)
    model = os.path.join(folder, "model")
    log = open(os.path.join(folder, "run.log"), "w")
    if not os.path.exists(os.path.join(model, "bundle.yaml")):
        subprocess.run([regolith, "train", "--data", os.path.join(folder, "known.yaml"), "--out",
                        model, "--threads", "1", "--block-seconds", "5", "--inputs", inputs,
                        # the validation rows below must be held out from the network
                        "--no-retrain-on-validation"],
                       stdout=log, stderr=subprocess.STDOUT, check=True)
    for part in ("test", "validation"):
        rows = os.path.join(folder, part + ".jsonl")
        if not os.path.exists(rows):
            subprocess.run([regolith, "eval", "--model", model, "--data", VULPI, "--block-seconds",
                            "5", "--part", part, "--predictions", rows],
                           stdout=log, stderr=subprocess.STDOUT, check=True)


def load(path):
    rows = {}
    for line in open(path):
        r = json.loads(line)
        rows[(r["recording"], r["start_ns"])] = r
    return rows


def auroc(score, positive):
    score, positive = np.asarray(score, float), np.asarray(positive, bool)
    _, inverse = np.unique(score, return_inverse=True)
    order = np.argsort(score, kind="mergesort")
    ranks = np.empty(len(score))
    ranks[order] = np.arange(1, len(score) + 1)
    ranks = (np.bincount(inverse, ranks) / np.bincount(inverse))[inverse]  # ties share a rank
    n1 = positive.sum()
    return (ranks[positive].sum() - n1 * (n1 + 1) / 2) / (n1 * (len(score) - n1))


def js(p, q):
    m = (p + q) / 2
    kl = lambda a, b: np.sum(a * (np.log(a + 1e-12) - np.log(b + 1e-12)), -1)
    return (kl(p, m) + kl(q, m)) / 2


def signals(out, left_out, part):
    """Per window of `part` present in all three files: whether it is unseen, and each signal."""
    fused, imu, wheels = (load(os.path.join(out, left_out, i, part + ".jsonl")) for i in INPUTS)
    keys = [k for k in fused if k in imu and k in wheels]
    known = [c for c in CLASSES if c != left_out]
    p = [np.array([[rows[k].get("p_" + c, 0.0) for c in known] for k in keys])
         for rows in (fused, imu, wheels)]
    return {"unseen": np.array([fused[k]["label"] == left_out for k in keys]),
            "novelty": np.array([fused[k]["novelty_score"] for k in keys]),
            "entropy": np.array([fused[k]["predictive_entropy_nats"] for k in keys]),
            "js": js(p[1], p[2]), "js3": (js(p[0], p[1]) + js(p[0], p[2]) + js(p[1], p[2])) / 3}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", default="sensor-group-novelty")
    ap.add_argument("--regolith", default=os.path.join(ROOT, "build", "clients", "regolith"))
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    with cf.ThreadPoolExecutor(a.jobs) as pool:
        list(pool.map(lambda job: prepare(a.regolith, a.out, *job),
                      [(c, i) for c in CLASSES for i in INPUTS]))
    table = {}
    for c in CLASSES:
        v, t = signals(a.out, c, "validation"), signals(a.out, c, "test")
        rank = lambda name: (np.searchsorted(np.sort(v[name][~v["unseen"]]), t[name], "right")
                             / (~v["unseen"]).sum())
        row = {name: auroc(t[name], t["unseen"]) for name in ("novelty", "entropy", "js", "js3")}
        row["novelty+js"] = auroc(np.maximum(rank("novelty"), rank("js")), t["unseen"])
        row["novelty+js3"] = auroc(np.maximum(rank("novelty"), rank("js3")), t["unseen"])
        table[c] = row
        print(f"without {c}: " + "  ".join(f"{k} {x:.3f}" for k, x in row.items()))
    print("mean: " + "  ".join(f"{k} {np.mean([table[c][k] for c in CLASSES]):.3f}"
                               for k in table[CLASSES[0]]))
    json.dump(table, open(os.path.join(a.out, "sensor_group_novelty.json"), "w"), indent=2)


if __name__ == "__main__":
    main()
