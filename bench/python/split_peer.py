#!/usr/bin/env python3
"""Issue 15's PyTorch baseline on the split of a Regolith bundle: does `regolith fit` (or
`regolith train`) beat the 40-line CNN on the very windows it was tested on?

    /usr/bin/python3 bench/python/split_peer.py PREDICTIONS.csv [site=SPEC] [seeds=N]
                                                [json=OUT.json]

PREDICTIONS.csv is `regolith eval --model BUNDLE --data SPEC ... --predictions FILE` on the
bundle's test part (its split flags as fit or train was given them), or on a
cross-validation's folder (`train --cross-validate --out DIR`, eval with its `--folds K`): then
each fold is compared on its own test part and the means over folds are compared too. The baseline is
front_end_peer.py's `plain` network with its own loader, idle rule and normalisation: trained
from torch seeds 1..N (3 by default; 0: Regolith's figures alone) on every window of its own that overlaps no test window of
the same log (what fit's final network trains on: train + validation), 20 epochs, MC dropout
10 passes, no temperature. It is tested on a window of its own at each of Regolith's test
windows' starts (within half a sample) where its loader has 2 s of contiguous samples inside
the test spans, so both sides are scored on the same windows: accuracy, top-label ECE (15 bins) and AUROC(entropy -> error), over
the classes the baseline trained on. Regolith's side is recomputed here from the file's
probabilities with the same code. Windows of a class no baseline window trained on are left
out of both and counted.

`site=SPEC` reads a simulated site's labelled-CSV logs (scripts/defaults_study.py writes them)
instead of Vulpi's; recordings are then matched by the log's file stem.
Needs python3-torch: `scripts/setup.sh --python-bench` installs it.
"""
import csv
import json
import os
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import front_end_peer as peer  # noqa: E402


def read_predictions(path):
    """Regolith's test windows per fold (one, -1, without a fold column) and recording: (start
    s, end s, label, probabilities row; a class the fold's model lacks has an empty cell: 0)."""
    rows, classes = {}, None
    with open(path) as f:
        for r in csv.DictReader(f):
            if classes is None:
                classes = [k[2:] for k in r if k.startswith("p_")]
            name = r["recording"].split("#")[0]  # a log's segments share its clock
            if name.endswith(".csv"):  # a labelled-CSV log: Regolith writes its path
                name = os.path.splitext(os.path.basename(name))[0]
            fold = rows.setdefault(int(r.get("fold", -1)), {})
            fold.setdefault(name, []).append(
                (int(r["start_ns"]) * 1e-9, int(r["end_ns"]) * 1e-9, r["label"],
                 np.array([float(r["p_" + c] or 0) for c in classes])))
    return rows, classes


def merged(spans):
    """The union of [start, end] spans, as sorted disjoint spans."""
    out = []
    for a, b in sorted(spans):
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return out


def inside(a, b, union):
    return any(u <= a and b <= v for u, v in union)


def overlaps(a, b, union):
    return any(a <= v and b >= u for u, v in union)


def split_windows(units, tests, half_sample):
    """The baseline's 2-s windows: for training every 0.2 s where they overlap no test window
    of their log; for testing one at each of Regolith's test windows' starts, where the
    loader's samples there are contiguous and inside the test spans (the index of the
    Regolith window it stands for)."""
    w, s = int(round(2 * peer.RATE)), int(round(0.2 * peer.RATE))
    train_x, train_y, test_x, test_y, test_match = [], [], [], [], []
    by_recording = {}
    for u in units:
        by_recording.setdefault(u["recording"], []).append(u)
    for name, parts in by_recording.items():
        mine = tests.get(name, [])
        union = merged([(a, b) for a, b, _, _ in mine])
        for u in parts:
            for i in range(0, len(u["x"]) - w + 1, s):
                if not overlaps(u["t"][i], u["t"][i + w - 1], union):
                    train_x.append(u["x"][i:i + w])
                    train_y.append(u["label"])
        for k, (start, _, _, _) in enumerate(mine):
            for u in parts:
                i = int(np.searchsorted(u["t"], start - half_sample))
                if i + w > len(u["t"]) or abs(u["t"][i] - start) >= half_sample:
                    continue
                a, b = u["t"][i], u["t"][i + w - 1]
                if abs((b - a) - (w - 1) / peer.RATE) < half_sample and inside(a, b, union):
                    test_x.append(u["x"][i:i + w])
                    test_y.append(u["label"])
                    test_match.append((name, k))
                break
    return (np.stack(train_x), np.array(train_y), np.stack(test_x), np.array(test_y),
            test_match)


def scores(p, y):
    entropy = -(p * np.log(p + 1e-12)).sum(1)
    wrong = p.argmax(1) != y
    return {"accuracy": float((~wrong).mean()), "ece": float(peer.ece(p, y)),
            "auroc": float(peer.auroc(entropy, wrong))}


def line(name, s):
    return f"{name}: accuracy {s['accuracy']:.3f}  ECE {s['ece']:.3f}  AUROC {s['auroc']:.3f}"


FIGURES = ("accuracy", "ece", "auroc")


def compare(units, tests, seeds, title):
    """One test part: Regolith's figures on it and the baseline's, trained from each seed on
    everything else."""
    xt, yt, xs, ys, match = split_windows(units, tests, 0.5 / peer.RATE)
    trained = sorted(set(yt.tolist()))
    keep = np.isin(ys, trained)
    index = {c: i for i, c in enumerate(trained)}
    xs, match = xs[keep], [m for m, k in zip(match, keep) if k]
    ys = np.array([index[c] for c in ys[keep]])
    yt = np.array([index[c] for c in yt])
    total = sum(len(v) for v in tests.values())
    print(f"{title}: Regolith's test windows {total}; the baseline's training windows "
          f"{len(xt)}, test windows matched to Regolith's {len(xs)} "
          f"({int((~keep).sum())} of untrained classes left out)")
    probabilities = np.stack([tests[r][i][3] for r, i in match])[:, trained]
    probabilities /= probabilities.sum(1, keepdims=True)
    labels = [peer.CLASSES.index(tests[r][i][2]) for r, i in match]
    if any(index[c] != j for c, j in zip(labels, ys)):
        sys.exit("a matched window's label differs between Regolith's file and the loader")
    everything = np.stack([row[3] for v in tests.values() for row in v])
    truth = np.array([peer.CLASSES.index(row[2]) for v in tests.values() for row in v])
    result = {"regolith_all_windows": scores(everything, truth),
              "regolith": scores(probabilities, ys), "windows_matched": len(xs),
              "windows_regolith": total, "baseline_training_windows": len(xt), "baseline": []}
    print(line("  Regolith, all its test windows", result["regolith_all_windows"]))
    print(line("  Regolith, the matched windows ", result["regolith"]))
    mean = xt.reshape(-1, xt.shape[2]).mean(0)
    std = xt.reshape(-1, xt.shape[2]).std(0) + 1e-6
    tensor = lambda x: torch.tensor((x - mean) / std).permute(0, 2, 1).contiguous()
    xt_, xs_ = tensor(xt), tensor(xs)
    for seed in range(1, seeds + 1):
        start = time.time()
        torch.manual_seed(seed)
        net = peer.network("plain", xt_.shape[1], len(trained))
        peer.train(net, xt_, yt, plain=True)
        s = scores(peer.mc_probabilities(net, xs_), ys)
        s.update(seed=seed, seconds=round(time.time() - start, 1))
        result["baseline"].append(s)
        print(line(f"  baseline, torch seed {seed}       ", s) + f"  ({s['seconds']:.0f} s)")
    return result


def verdict(regolith, baseline_seeds):
    """Regolith against the baseline's seeds: the baseline's mean and best seed per figure, and
    the figures on which Regolith is ahead of every seed."""
    best = {k: (min if k == "ece" else max)(b[k] for b in baseline_seeds) for k in FIGURES}
    ahead = {k: bool(regolith[k] < best[k] if k == "ece" else regolith[k] > best[k])
             for k in FIGURES}
    print(line("  baseline, mean over seeds      ",
               {k: float(np.mean([b[k] for b in baseline_seeds])) for k in FIGURES}))
    print(line("  baseline, best seed per figure ", best))
    print("  Regolith ahead of every seed on: "
          + (", ".join(k for k, v in ahead.items() if v) or "none"))
    return {"baseline_best_seed_per_figure": best, "regolith_ahead_of_every_seed": ahead}


def main():
    torch.set_num_threads(1)
    options = dict(a.split("=", 1) for a in sys.argv[2:])
    seeds = int(options.get("seeds", 3))
    folds, regolith_classes = read_predictions(sys.argv[1])
    units = peer.load_site(options["site"]) if "site" in options else peer.load()
    if regolith_classes != peer.CLASSES:
        sys.exit(f"{sys.argv[1]}: classes {regolith_classes}, the dataset's {peer.CLASSES}")
    missing = sorted({r for tests in folds.values() for r in tests}
                     - {u["recording"] for u in units})
    if missing:
        sys.exit(f"{sys.argv[1]}: recordings not in the dataset: {missing[:5]}")
    parts = {}
    for fold, tests in sorted(folds.items()):
        title = sys.argv[1] + (f", fold {fold}" if fold >= 0 else "")
        parts[fold] = compare(units, tests, seeds, title)
        if seeds > 0:
            parts[fold].update(verdict(parts[fold]["regolith"], parts[fold]["baseline"]))
    result = {"parts": {str(k): v for k, v in parts.items()}}
    if len(parts) > 1:  # cross-validation: the means over folds, per baseline seed
        regolith = {k: float(np.nanmean([p["regolith"][k] for p in parts.values()]))
                    for k in FIGURES}
        seeds_mean = [{k: float(np.nanmean([p["baseline"][i][k] for p in parts.values()]))
                       for k in FIGURES} for i in range(seeds)]
        print(f"{sys.argv[1]}: means over the {len(parts)} folds")
        print(line("  Regolith                       ", regolith))
        for i, s in enumerate(seeds_mean):
            print(line(f"  baseline, torch seed {i + 1}       ", s))
        result.update(regolith_fold_mean=regolith, baseline_fold_mean_per_seed=seeds_mean)
        if seeds > 0:
            result.update(verdict(regolith, seeds_mean))
    if "json" in options:
        with open(options["json"], "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
