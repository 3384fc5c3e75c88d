#!/usr/bin/env python3
"""How well each uncertainty method flags errors and novel terrain, with the default network
(issue 15, README "Uncertainty per method"). Standard library only.

  errors   5-fold CV on Vulpi, 5-s blocks and whole recordings held out: accuracy, top-label
           ECE, AUROC(entropy -> error), AUROC(MI -> error) per --uq method
  novel    leave-one-class-out on Vulpi (train without class c, evaluate with it: OOD AUROC of
           entropy, MI and the novelty score, unseen-class windows vs known ones) and the simulator's gravel kept
           out of training (a 200-Hz site with a gravel share of 0.4), per --uq method; with
           --site SPEC instead each class of that dataset spec left out in turn (a simulated
           site of scripts/defaults_study.py, another robot's logs); 5-s blocks held out, or
           with --novel-split recording whole recordings (new drives: no known test window has
           a neighbour of its own drive in training; the left-out class's windows from every
           part, where their log gave no training window, `eval --unseen-from-untrained-logs`;
           without --site the gravel case is left out: its five traverses leave no validation
           recording)

Every training uses `regolith train`'s defaults plus only the split flags and --uq (and
the ensembles' members). Since session 35 those defaults train each network again on training +
validation once the validation part has made its choices; `--train-flags
--no-retrain-on-validation` measures the run's own networks, as the tables before it did, and
is what scripts/novelty_signals.py needs of the novel part's validation rows (the quantiles it
recomputes there assume windows the network never trained on).
Results: <out>/uncertainty.json and Markdown tables on stdout.

Usage: scripts/uncertainty_study.py [--out DIR] [--regolith PATH] [--jobs 2] [--parts errors,novel]
                                    [--methods m1,m2] [--train-flags '--augment 0.2']
                                    [--site SPEC] [--novel-split blocks|recording]
"""
import argparse
import concurrent.futures as cf
import json
import os
import re
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
METHODS = {
    "mc-dropout": ["--uq", "mc-dropout"],
    "dropconnect": ["--uq", "dropconnect"],
    "flipout": ["--uq", "flipout"],
    # Session 15's ensemble of mixed front ends (a tie with the defaults, README): 4 MC-dropout
    # members, three on the samples and one on the samples and their spectrogram (4 x 10).
    "mixed-3raw+rs": ["--uq", "ensemble", "--members", "4", "--member-uq", "mc-dropout",
                      "--member-front-ends", "raw,raw,raw,raw+spectrogram"],
    # The defaults since session 14: 3 MC-dropout members on the samples (3 x 10 passes).
    "ensemble-3": ["--uq", "ensemble", "--members", "3", "--member-uq", "mc-dropout"],
    "ensemble": ["--uq", "ensemble", "--members", "5", "--member-uq", "none"],
    "none": ["--uq", "none"],
}
VULPI = os.path.join(ROOT, "data", "specs", "vulpi.yaml")
VULPI_CLASSES = ["CONCRETE", "DIRT_ROAD", "PLOUGHED", "UNPLOUGHED"]


def run(cmd, log):
    with open(log, "w") as f:
        code = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT).returncode
    if code != 0:
        raise RuntimeError(f"exit {code}: {' '.join(cmd)} (see {log})")


def spec_without(src, classes, dst, root_dir):
    text = open(src).read()
    text = re.sub(r"^classes:.*$", "classes: [" + ", ".join(classes) + "]", text, flags=re.M)
    text = re.sub(r"^root:.*$", "root: " + root_dir, text, flags=re.M)
    open(dst, "w").write(text)


def spec_classes_and_root(spec):
    """A dataset spec's class list and its root, resolved against the spec's folder."""
    text = open(spec).read()
    classes = re.search(r"^classes:\s*\[([^\]]*)\]", text, flags=re.M)
    if not classes:
        sys.exit(f"{spec}: no 'classes: [...]' line")
    root = re.search(r"^root:\s*(.*)$", text, flags=re.M)
    root_dir = os.path.join(os.path.dirname(os.path.abspath(spec)), root.group(1).strip() if root else ".")
    return [c.strip() for c in classes.group(1).split(",") if c.strip()], os.path.normpath(root_dir)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", default="uncertainty-study")
    ap.add_argument("--regolith", default=os.path.join(ROOT, "build", "clients", "regolith"))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--parts", default="errors,novel")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--train-flags", default="",
                    help="extra `regolith train` flags for every training, e.g. '--augment 0.2'")
    ap.add_argument("--site", default="",
                    help="novel: leave each class of this dataset spec out instead of Vulpi's and gravel")
    ap.add_argument("--novel-split", choices=["blocks", "recording"], default="blocks",
                    help="novel: hold out 5-s blocks (default) or whole recordings")
    a = ap.parse_args()
    extra = a.train_flags.split()
    os.makedirs(a.out, exist_ok=True)
    parts = a.parts.split(",")
    methods = a.methods.split(",")
    results_path = os.path.join(a.out, "uncertainty.json")
    results = json.load(open(results_path)) if os.path.exists(results_path) else {}
    reg = a.regolith
    jobs = []

    def errors(method, split):
        key = f"errors/{method}/{split}"
        folder = os.path.join(a.out, "errors", method, split)
        os.makedirs(os.path.dirname(folder), exist_ok=True)
        flags = ["--block-seconds", "5"] if split == "blocks" else ["--split-by", "recording"]
        if not os.path.exists(os.path.join(folder, "cv.json")):
            run([reg, "train", "--data", VULPI, "--out", folder, "--folds", "5", "--cross-validate",
                 "--threads", "1"] + flags + METHODS[method] + extra, folder + ".log")
        cv = json.load(open(os.path.join(folder, "cv.json")))
        return key, {k: cv[k] for k in cv if k.endswith("_mean") or k.endswith("_std")}

    def novel(method, case):
        key = f"novel/{method}/{case}"
        folder = os.path.join(a.out, "novel", method, case)
        os.makedirs(folder, exist_ok=True)
        if a.site:
            full = a.site
            known = os.path.join(folder, "known.yaml")
            spec_without(a.site, [c for c in site_classes if c != case], known, site_root)
        elif case == "gravel":
            site = os.path.join(a.out, "gravel-site")
            full = os.path.join(site, "logs", "dataset.yaml")
            known = os.path.join(site, "logs", "known.yaml")
            spec_without(full, ["rock", "sand"], known, ".")
        else:
            full = VULPI
            known = os.path.join(folder, "known.yaml")
            spec_without(VULPI, [c for c in VULPI_CLASSES if c != case], known,
                         os.path.join(ROOT, "..", "shared", "data", "vulpi"))
        split = (["--block-seconds", "5"] if a.novel_split == "blocks" else
                 ["--split-by", "recording"])
        # By recording, the left-out class's windows come from every part's untrained logs: a
        # class with one recording (Vulpi's DIRT_ROAD) has none in the test part.
        unseen = [] if a.novel_split == "blocks" else ["--unseen-from-untrained-logs"]
        model = os.path.join(folder, "model")
        ev = os.path.join(folder, "eval.json")
        if not os.path.exists(ev):
            run([reg, "train", "--data", known, "--out", model, "--threads", "1"] + split +
                METHODS[method] + extra, folder + ".train.log")
            # One row per window as well, so other detectors can be ranked from the same models.
            run([reg, "eval", "--model", model, "--data", full, "--json", ev,
                 "--predictions", os.path.join(folder, "predictions.jsonl")] + split + unseen,
                folder + ".eval.log")
        validation = os.path.join(folder, "validation.jsonl")
        if not os.path.exists(validation):
            # The known classes' validation rows too, for rules whose quantiles come from them
            # (scripts/novelty_signals.py).
            run([reg, "eval", "--model", model, "--data", known, "--part", "validation",
                 "--predictions", validation] + split, folder + ".validation.log")
        e = json.load(open(ev))
        u = e["unseen_terrain"]
        return key, {"auroc_entropy": u["auroc_entropy"],
                     "auroc_mutual_information": u["auroc_mutual_information"],
                     "auroc_novelty": u.get("auroc_novelty"),
                     "flagged_share": u.get("flagged_share"),
                     "unseen_windows": u["windows"], "known_accuracy": e["accuracy"]}

    site_classes, site_root = spec_classes_and_root(a.site) if a.site else ([], "")
    cases = site_classes or VULPI_CLASSES + ([] if a.novel_split == "recording" else ["gravel"])
    if "novel" in parts and "gravel" in cases and not os.path.exists(os.path.join(a.out, "gravel-site", "logs")):
        run([reg, "simulate", "--out", os.path.join(a.out, "gravel-site"), "--rate-hz", "200",
             "--gravel", "0.4", "--site-seed", "23", "--seed", "5", "--traverses", "5"],
            os.path.join(a.out, "gravel-site.log"))
    for m in methods:
        if "errors" in parts:
            jobs += [(errors, m, s) for s in ("blocks", "recording")]
        if "novel" in parts:
            jobs += [(novel, m, c) for c in cases]
    with cf.ThreadPoolExecutor(a.jobs) as pool:
        futures = [pool.submit(f, m, x) for f, m, x in jobs]
        for fut in cf.as_completed(futures):
            try:
                key, r = fut.result()
            except RuntimeError as err:
                print("FAILED:", err, flush=True)
                continue
            results[key] = r
            json.dump(results, open(results_path, "w"), indent=2, sort_keys=True)
            print(key, json.dumps(r), flush=True)

    # One deterministic pass has no mutual information to rank by: its AUROC(MI) is 0.5 by
    # construction, printed as "—".
    mi = lambda m, value: "—" if m == "none" else f"{value:.3f}"
    print("\n| method | blocks: acc / ECE / AUROC(H) / AUROC(MI) | recordings: acc / ECE / AUROC(H) / AUROC(MI) |")
    print("|---|---|---|")
    for m in methods:
        cells = []
        for s in ("blocks", "recording"):
            r = results.get(f"errors/{m}/{s}")
            cells.append("—" if not r else "{accuracy_mean:.3f} / {ece_top_label_mean:.3f} / "
                         "{auroc_error_entropy_mean:.3f} / ".format(**r)
                         + mi(m, r["auroc_error_mutual_information_mean"]))
        print(f"| {m} | " + " | ".join(cells) + " |")
    print("\n| method | " + " | ".join(f"without {c}" for c in cases) + " | mean |")
    print("|---|" + "---|" * (len(cases) + 1))
    for m in methods:
        cells, hs = [], []
        for c in cases:
            r = results.get(f"novel/{m}/{c}")
            if r and r.get("auroc_novelty") is not None:
                hs.append(r["auroc_novelty"])
            cells.append("—" if not r else
                         "{:.3f} / {} / **{}** ({})".format(
                             r["auroc_entropy"], mi(m, r["auroc_mutual_information"]),
                             "—" if r.get("auroc_novelty") is None else f"{r['auroc_novelty']:.3f}",
                             "—" if r.get("flagged_share") is None
                             else f"{100 * r['flagged_share']:.0f} %"))
        mean = f"{sum(hs) / len(hs):.3f}" if hs else "—"
        print(f"| {m} | " + " | ".join(cells) + f" | {mean} |")
    print("\ncells: OOD AUROC of entropy / of MI / of the novelty score (share of unseen windows "
          "flagged novel), unseen-class windows vs known ones; mean of the novelty score's")


if __name__ == "__main__":
    main()
