#!/usr/bin/env python3
"""The protocol that picks `regolith train`'s defaults (issue 15, README "Choosing the defaults").

Every candidate is trained with 5-fold cross-validation on every setting below, and the defaults
are the candidate with the best *worst-setting* rank — not the best score on any one dataset:

  vulpi-blocks      the real Vulpi robot (50 Hz, 4 classes), 5-s blocks, stratified folds
  vulpi-recordings  the same logs, whole recordings held out (harder: new drives, new days)
  sim-40hz          simulated site: 40 Hz logs, twice the sensor noise, slow rover (0.3 m/s)
  sim-200hz-3class  simulated site: 200 Hz logs, less noise, faster rover, a third class (gravel)
  sim-slow-wheels   simulated site shaped like the robot issue 15 was tried on: a 100-Hz IMU
                    with wheel speed, acceleration and effort at 6.5 Hz (held in between), a
                    third class (gravel), more and shorter logs
  sim-5class        the same sensors on a site with five classes (rock, sand, gravel, bedrock,
                    crust), since session 20
  sim-5class-traverses  the same five-class site driven as 30 shorter traverses, whole traverses
                    held out (new drives on a robot shaped like issue 15's), since session 26

Windows are given in seconds, so one command line fits every rate. Each candidate's flags are
passed in full (the study does not depend on the defaults it chooses). Two trainings run at a
time, one LibTorch thread each. Results: <out>/study.json and a Markdown table on stdout.

One training seed moves a setting's figures by as much as candidates differ (on Vulpi with
recordings held out, AUROC 0.72-0.79 over five seeds of the same candidate), so `--seeds 1,2,3`
trains every candidate once per seed and ranks the means over seeds; the spread is printed.

Usage: scripts/defaults_study.py [--out DIR] [--regolith build/clients/regolith]
                                  [--only cand1,cand2] [--settings s1,s2] [--seeds 1]
                                  [--jobs 2] [--reuse bench/results/FILE.json ...]

`--reuse` takes earlier runs from results files (a study.json, or one whose "runs" holds its
entries) instead of training them again: a candidate's published runs enter the tables as they
were measured.
Standard library only.
"""
import argparse
import concurrent.futures as cf
import json
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

WINDOWS = ["--window-s", "2", "--step-s", "0.2"]
# What `regolith train` uses today: since session 35 ensemble-3 trained for 30 epochs with a prior
# on its temperature, then trained again on training + validation (defined below); from session
# 21 to 34 the same without retraining, in session 20 without the prior, and ensemble-3 for 20
# epochs from session 14 to 19.
DEFAULTS = "ensemble-3/epochs-30/prior-2/retrain"
CANDIDATES = {
    # The defaults before this study (paper: flatten head, dropout after the conv of blocks 1-2,
    # Adam 1e-2, 10 epochs), windows in seconds so they fit the 5-s blocks.
    "paper": WINDOWS + ["--head", "flatten", "--dropout-at", "conv", "--filters", "32,32",
                        "--kernels", "8,5", "--pool", "2", "--dropout", "0.2", "--lr", "1e-2",
                        "--epochs", "10", "--patience", "5"],
    # The README's best single model on Vulpi (tuned there).
    "vulpi-recipe": WINDOWS + ["--head", "flatten", "--dropout-at", "conv", "--filters", "64,48",
                               "--kernels", "7,3", "--pool", "2", "--dropout", "0.3", "--lr",
                               "3e-3", "--cosine-lr", "--epochs", "25", "--patience", "25"],
    # Global average pooling, dropout after every block, Adam 1e-3 with cosine annealing.
    "gap-block": WINDOWS + ["--head", "gap", "--dropout-at", "block", "--filters", "32,32",
                            "--kernels", "7,7", "--pool", "4", "--dropout", "0.2", "--lr", "1e-3",
                            "--cosine-lr", "--epochs", "20", "--patience", "20"],
    # Ablations of gap-block: one change each.
    "gap-block/flatten": WINDOWS + ["--head", "flatten", "--dropout-at", "block", "--filters",
                                    "32,32", "--kernels", "7,7", "--pool", "4", "--dropout", "0.2",
                                    "--lr", "1e-3", "--cosine-lr", "--epochs", "20", "--patience",
                                    "20"],
    "gap-block/conv-dropout": WINDOWS + ["--head", "gap", "--dropout-at", "conv", "--filters",
                                         "32,32", "--kernels", "7,7", "--pool", "4", "--dropout",
                                         "0.2", "--lr", "1e-3", "--cosine-lr", "--epochs", "20",
                                         "--patience", "20"],
    "gap-block/wide": WINDOWS + ["--head", "gap", "--dropout-at", "block", "--filters", "64,64",
                                 "--kernels", "7,7", "--pool", "4", "--dropout", "0.2", "--lr",
                                 "2e-3", "--cosine-lr", "--epochs", "20", "--patience", "20"],
    "gap-block/dropout-0.3": WINDOWS + ["--head", "gap", "--dropout-at", "block", "--filters",
                                        "32,32", "--kernels", "7,7", "--pool", "4", "--dropout",
                                        "0.3", "--lr", "1e-3", "--cosine-lr", "--epochs", "20",
                                        "--patience", "20"],
    "gap-block/dropout-0.4": WINDOWS + ["--head", "gap", "--dropout-at", "block", "--filters",
                                        "32,32", "--kernels", "7,7", "--pool", "4", "--dropout",
                                        "0.4", "--lr", "1e-3", "--cosine-lr", "--epochs", "20",
                                        "--patience", "20"],
    # The defaults of session 9 (gap-block, dropout 0.3) with training-time augmentation
    # (`--augment A`: per-window channel gain 1 + A N(0,1), offset and noise A/2 N(0,1)).
    "gap-block/dropout-0.3/augment-0.1": WINDOWS + ["--head", "gap", "--dropout-at", "block",
                                                    "--filters", "32,32", "--kernels", "7,7",
                                                    "--pool", "4", "--dropout", "0.3", "--lr",
                                                    "1e-3", "--cosine-lr", "--epochs", "20",
                                                    "--patience", "20", "--augment", "0.1"],
    "gap-block/dropout-0.3/augment-0.2": WINDOWS + ["--head", "gap", "--dropout-at", "block",
                                                    "--filters", "32,32", "--kernels", "7,7",
                                                    "--pool", "4", "--dropout", "0.3", "--lr",
                                                    "1e-3", "--cosine-lr", "--epochs", "20",
                                                    "--patience", "20", "--augment", "0.2"],
    "gap-block/dropout-0.3/augment-0.2-no-gain": WINDOWS + [
        "--head", "gap", "--dropout-at", "block", "--filters", "32,32", "--kernels", "7,7",
        "--pool", "4", "--dropout", "0.3", "--lr", "1e-3", "--cosine-lr", "--epochs", "20",
        "--patience", "20", "--augment", "0.2", "--augment-gain", "0"],
    "gap-block/dropout-0.3/augment-0.4-no-gain": WINDOWS + [
        "--head", "gap", "--dropout-at", "block", "--filters", "32,32", "--kernels", "7,7",
        "--pool", "4", "--dropout", "0.3", "--lr", "1e-3", "--cosine-lr", "--epochs", "20",
        "--patience", "20", "--augment", "0.4", "--augment-gain", "0"],
    "gap-block/3s": ["--window-s", "3", "--step-s", "0.2", "--head", "gap", "--dropout-at",
                     "block", "--filters", "32,32", "--kernels", "7,7", "--pool", "4",
                     "--dropout", "0.2", "--lr", "1e-3", "--cosine-lr", "--epochs", "20",
                     "--patience", "20"],
    # Session 13: the spectrogram front end (log STFT magnitudes of 0.64-s Hann frames every
    # 0.16 s per channel, a learned batch norm, then two conv blocks over the frames), on the
    # session-9 defaults' training; at 2-s and 4-s windows, with the raw front end at 4 s as the
    # window-length control.
    "spectrogram": WINDOWS + ["--front-end", "spectrogram", "--head", "gap", "--dropout-at",
                              "block", "--filters", "64,64", "--kernels", "3,3", "--pool", "1",
                              "--dropout", "0.3", "--lr", "1e-3", "--cosine-lr", "--epochs",
                              "20", "--patience", "20"],
    "spectrogram/4s": ["--window-s", "4", "--step-s", "0.2", "--front-end", "spectrogram",
                       "--head", "gap", "--dropout-at", "block", "--filters", "64,64",
                       "--kernels", "3,3", "--pool", "1", "--dropout", "0.3", "--lr", "1e-3",
                       "--cosine-lr", "--epochs", "20", "--patience", "20"],
    # Both: the defaults' conv blocks on the samples and a second stack (64/64, k 3/3) on the
    # spectrogram, the head reading both stacks' time averages.
    "raw+spectrogram": WINDOWS + ["--front-end", "raw+spectrogram", "--head", "gap",
                                  "--dropout-at", "block", "--filters", "32,32", "--kernels",
                                  "7,7", "--pool", "4", "--spectrogram-filters", "64,64",
                                  "--spectrogram-kernels", "3,3", "--dropout", "0.3", "--lr",
                                  "1e-3", "--cosine-lr", "--epochs", "20", "--patience", "20"],
    # Session 14: the defaults as a deep ensemble of 3 members, each with its MC-dropout passes
    # (3 x 10 in all), one temperature fitted over the ensemble's passes on validation.
    "ensemble-3": WINDOWS + ["--uq", "ensemble", "--members", "3", "--member-uq", "mc-dropout",
                             "--head", "gap", "--dropout-at", "block", "--filters", "32,32",
                             "--kernels", "7,7", "--pool", "4", "--dropout", "0.3", "--lr",
                             "1e-3", "--cosine-lr", "--epochs", "20", "--patience", "20"],
    "ensemble-5": WINDOWS + ["--uq", "ensemble", "--members", "5", "--member-uq", "mc-dropout",
                             "--head", "gap", "--dropout-at", "block", "--filters", "32,32",
                             "--kernels", "7,7", "--pool", "4", "--dropout", "0.3", "--lr",
                             "1e-3", "--cosine-lr", "--epochs", "20", "--patience", "20"],
    # Session 15: ensembles whose members read different front ends (--member-front-ends):
    # raw members with one raw+spectrogram member (the raw stack as above, a second stack
    # 64/64 k 3/3 on the spectrogram), which errs differently from the raw ones.
    **{name: WINDOWS + ["--uq", "ensemble", "--members", str(len(members)), "--member-uq",
                        "mc-dropout", "--member-front-ends", ",".join(members), "--head", "gap",
                        "--dropout-at", "block", "--filters", "32,32", "--kernels", "7,7",
                        "--pool", "4", "--spectrogram-filters", "64,64", "--spectrogram-kernels",
                        "3,3", "--dropout", "0.3", "--lr", "1e-3", "--cosine-lr", "--epochs",
                        "20", "--patience", "20"]
       for name, members in {"mixed-2raw+rs": ["raw", "raw", "raw+spectrogram"],
                             "mixed-3raw+rs": ["raw", "raw", "raw", "raw+spectrogram"]}.items()},
    # Issue 15's baseline, "a 40-line PyTorch CNN", trained by Regolith on the same folds: the
    # stack of the defaults with dropout 0.2, one network, Adam 1e-3 at a constant rate, an
    # unweighted loss without gradient clipping, MC dropout 10 passes and no temperature.
    "plain-cnn": WINDOWS + ["--uq", "mc-dropout", "--head", "gap", "--dropout-at", "block",
                            "--filters", "32,32", "--kernels", "7,7", "--pool", "4",
                            "--dropout", "0.2", "--lr", "1e-3", "--constant-lr", "--epochs",
                            "20", "--patience", "20", "--no-class-weights", "--no-temperature",
                            "--gradient-clip", "0"],
    "gap-block/dropout-0.3/4s": ["--window-s", "4", "--step-s", "0.2", "--head", "gap",
                                 "--dropout-at", "block", "--filters", "32,32", "--kernels",
                                 "7,7", "--pool", "4", "--dropout", "0.3", "--lr", "1e-3",
                                 "--cosine-lr", "--epochs", "20", "--patience", "20"],
}

# One-change ablations of the defaults, derived from their flags so the two cannot drift apart.
# Without temperature scaling: on Vulpi the validation NLL drives the one temperature over every
# pass to its bound (0.05) in some folds, which turns the mixture into vote shares; this measures
# what that costs on new drives.
CANDIDATES["ensemble-3/no-temperature"] = CANDIDATES["ensemble-3"] + ["--no-temperature"]
def replaced(flags, name, value):
    """`flags` with the value after `name` swapped for `value`."""
    return [value if prev == name else f for prev, f in zip([None] + flags, flags)]


# The baseline's dropout rate (0.2 instead of 0.3), which the PyTorch peer found as accurate as
# three members at 0.3 with one network.
CANDIDATES["ensemble-3/dropout-0.2"] = replaced(CANDIDATES["ensemble-3"], "--dropout", "0.2")
# Session 20, aimed at the blocks accuracy (0.947 against the 0.95): longer training
# (the cosine schedule stretched to 30 epochs) and wider conv blocks (64 filters each).
CANDIDATES["ensemble-3/epochs-30"] = replaced(
    replaced(CANDIDATES["ensemble-3"], "--epochs", "30"), "--patience", "30")
CANDIDATES["ensemble-3/filters-64"] = replaced(CANDIDATES["ensemble-3"], "--filters", "64,64")
# Until session 21 every temperature was the validation NLL's maximum-likelihood fit; the
# candidates above keep it, so their runs stay what they were.
for _name, _flags in CANDIDATES.items():
    if "--temperature-prior" not in _flags:
        CANDIDATES[_name] = _flags + ["--temperature-prior", "0"]
# Session 21: a prior on the temperature, log T ~ N(0, 2^2), against the validation NLL counted
# once per split unit, for validation parts of few units (three recordings held out) where the
# maximum-likelihood fit sharpened every pass to its bound.
CANDIDATES["ensemble-3/epochs-30/prior-2"] = replaced(
    CANDIDATES["ensemble-3/epochs-30"], "--temperature-prior", "2")
# Session 22: the last epoch's weights instead of the best validation epoch's, so that validation
# is used once (for the temperature) instead of twice.
CANDIDATES["ensemble-3/epochs-30/prior-2/last-epoch"] = (
    CANDIDATES["ensemble-3/epochs-30/prior-2"] + ["--last-epoch"])
# Session 30: the baseline with its last epoch's weights, as the PyTorch peer trains it (no
# validation-based choice of epoch), to tell the peer's lead on new traverses from its folds.
CANDIDATES["plain-cnn/last-epoch"] = CANDIDATES["plain-cnn"] + ["--last-epoch"]
# Session 26: class weights tempered to the inverse frequency's square root (--class-weight-power
# 0.5): the full weight helps Vulpi rank its errors and costs sim-5class with traverses held out.
CANDIDATES["ensemble-3/epochs-30/prior-2/class-weight-0.5"] = (
    CANDIDATES["ensemble-3/epochs-30/prior-2"] + ["--class-weight-power", "0.5"])
# Session 28: per-window channel offsets alone in training (A/2 N(0, 1) in normalised units, no
# gain, no per-sample noise), for new drives whose sensor biases no training window shares.
for _a in ("0.1", "0.2"):
    CANDIDATES[f"ensemble-3/epochs-30/prior-2/offsets-{_a}"] = (
        CANDIDATES["ensemble-3/epochs-30/prior-2"]
        + ["--augment", _a, "--augment-gain", "0", "--augment-noise", "0"])
# Session 29: the offsets' spread measured per channel (--augment-offsets measured: how far the
# channel's level moves between the training part's units of one class), no gain, no noise.
CANDIDATES["ensemble-3/epochs-30/prior-2/offsets-measured"] = (
    CANDIDATES["ensemble-3/epochs-30/prior-2"] + ["--augment-offsets", "measured"])
# The measured spreads scaled down (--augment-offset-scale), which keeps part of the
# recording-specific levels that splits by blocks reward.
for _k in ("0.25", "0.5"):
    CANDIDATES[f"ensemble-3/epochs-30/prior-2/offsets-measured-{_k}"] = (
        CANDIDATES["ensemble-3/epochs-30/prior-2/offsets-measured"]
        + ["--augment-offset-scale", _k])
# Session 30: the measured offsets on some members only (--member-offset-scales): the members
# that read the recordings' levels keep what splits by blocks reward, and where a new drive's
# levels are unlike training's they disagree with the member that may not.
for _scales in ("0,0,1", "0,0.25,1"):
    CANDIDATES[f"ensemble-3/epochs-30/prior-2/offsets-members-{_scales.replace(',', '-')}"] = (
        CANDIDATES["ensemble-3/epochs-30/prior-2/offsets-measured"]
        + ["--member-offset-scales", _scales])
# Session 31: the weights averaged over the last N epochs (--average-epochs N, stochastic weight
# averaging on the cosine tail) instead of the best validation epoch's: on new traverses the
# validation part picks an epoch too early for new ground, and the last epoch alone costs
# Vulpi's recordings and slow-wheels' error ranking.
for _n in ("10", "15"):
    CANDIDATES[f"ensemble-3/epochs-30/prior-2/average-{_n}"] = (
        CANDIDATES["ensemble-3/epochs-30/prior-2"] + ["--average-epochs", _n])
# Recomputed BatchNorm statistics for the best epoch's weights (--precise-bn): the running ones
# are a moving average over the last batches, and recomputing them lowered the validation loss.
CANDIDATES["ensemble-3/epochs-30/prior-2/precise-bn"] = (
    CANDIDATES["ensemble-3/epochs-30/prior-2"] + ["--precise-bn"])
# Session 34: after the validation part has chosen the epochs, the temperature and the novelty
# quantiles, the network trained again on training + validation (--retrain-on-validation, what
# `regolith fit` does to its choice): the PyTorch baseline trained on everything but the test
# part had matched the defaults on Vulpi's blocks and led on new drives.
CANDIDATES["ensemble-3/epochs-30/prior-2/retrain"] = (
    CANDIDATES["ensemble-3/epochs-30/prior-2"] + ["--retrain-on-validation"])
# The best epoch of a smoothed validation curve (--best-epoch-window K: the middle of the K
# consecutive epochs with the lowest mean validation loss), not its single lowest point.
for _k in ("3", "5"):
    CANDIDATES[f"ensemble-3/epochs-30/prior-2/best-window-{_k}"] = (
        CANDIDATES["ensemble-3/epochs-30/prior-2"] + ["--best-epoch-window", _k])

SIMULATED = {
    "sim-40hz": ["--rate-hz", "40", "--noise", "2", "--speed", "0.3", "--site-seed", "11",
                 "--seed", "3", "--traverses", "5"],
    "sim-200hz-3class": ["--rate-hz", "200", "--noise", "0.7", "--speed", "0.8", "--gravel", "0.4",
                         "--site-seed", "23", "--seed", "5", "--traverses", "5"],
    "sim-slow-wheels": ["--rate-hz", "100", "--wheel-rate-hz", "6.5", "--noise", "1.5",
                        "--speed", "0.5", "--gravel", "0.3", "--site-seed", "31", "--seed", "7",
                        "--traverses", "10", "--waypoints", "3"],
    # Session 20: five classes (rock, sand, gravel, bedrock, crust) on the same sensors, as the
    # robot issue 15 was tried on has five; 37 min of logs, every class 3-10 min.
    "sim-5class": ["--rate-hz", "100", "--wheel-rate-hz", "6.5", "--noise", "1.5", "--speed",
                   "0.5", "--gravel", "0.3", "--bedrock", "0.3", "--crust", "0.3", "--site-seed",
                   "43", "--seed", "9", "--traverses", "10", "--waypoints", "3"],
}
# Session 26: the five-class site driven as 30 shorter traverses (64 min of logs), so that whole
# traverses can be held out: sim-5class's 10 traverses each cross every class, which leaves a
# validation part of one traverse. Shaped like issue 15's robot with recordings held out.
SIMULATED["sim-5class-30"] = replaced(replaced(SIMULATED["sim-5class"], "--traverses", "30"),
                                      "--waypoints", "2")
# Settings whose folds hold whole recordings (traverses) out instead of 5-s blocks.
BY_RECORDING = {"sim-5class-traverses": "sim-5class-30"}


def flags_of(cand):
    # A candidate that names no --uq is one MC-dropout network, and one that does not retrain on
    # validation keeps the run's network, whatever the defaults are now (retraining is train's
    # default since session 35).
    flags = CANDIDATES[cand]
    flags = flags if "--uq" in flags else ["--uq", "mc-dropout"] + flags
    return flags if "--retrain-on-validation" in flags else flags + ["--no-retrain-on-validation"]


def settings(work):
    vulpi = os.path.join(ROOT, "data", "specs", "vulpi.yaml")
    return {
        "vulpi-blocks": ["--data", vulpi, "--block-seconds", "5", "--folds", "5"],
        "vulpi-recordings": ["--data", vulpi, "--split-by", "recording", "--folds", "5"],
        **{name: ["--data", os.path.join(work, name, "logs"), "--block-seconds", "5", "--folds",
                  "5"] for name in SIMULATED if name not in BY_RECORDING.values()},
        **{name: ["--data", os.path.join(work, site, "logs"), "--split-by", "recording",
                  "--folds", "5"] for name, site in BY_RECORDING.items()},
    }


def run(cmd, log):
    with open(log, "w") as f:
        return subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT).returncode


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", default="defaults-study")
    ap.add_argument("--regolith", default=os.path.join(ROOT, "build", "clients", "regolith"))
    ap.add_argument("--only", default="")
    ap.add_argument("--settings", default="")
    ap.add_argument("--seeds", default="1", help="training seeds, e.g. 1,2,3")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--reuse", nargs="*", default=[],
                    help="results files whose runs are taken as done, e.g. bench/results/*.json")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    all_settings = settings(os.path.abspath(a.out))
    chosen_settings = a.settings.split(",") if a.settings else list(all_settings)
    unknown = [s for s in chosen_settings if s not in all_settings]
    if unknown:
        sys.exit(f"unknown setting(s) {', '.join(unknown)}; known: {', '.join(all_settings)}")
    # Simulate only the sites the chosen settings read (once; a later run reuses them).
    for name in sorted({BY_RECORDING.get(s, s) for s in chosen_settings} & set(SIMULATED)):
        if not os.path.exists(os.path.join(a.out, name, "logs", "dataset.yaml")):
            code = run([a.regolith, "simulate", "--out", os.path.join(a.out, name)]
                       + SIMULATED[name], os.path.join(a.out, name + ".simulate.log"))
            if code != 0:
                sys.exit(f"simulate {name} failed (see {a.out}/{name}.simulate.log)")
    chosen = a.only.split(",") if a.only else list(CANDIDATES)
    seeds = [int(x) for x in a.seeds.split(",")]
    jobs = [(c, s, seed) for c in chosen for s in chosen_settings for seed in seeds]
    results_path = os.path.join(a.out, "study.json")
    results = json.load(open(results_path)) if os.path.exists(results_path) else {}
    reused = {}
    for path in a.reuse:
        entries = json.load(open(path))
        entries = entries.get("runs", entries)
        reused.update({k: v for k, v in entries.items() if "@" in k and "accuracy_mean" in v})

    def key_of(cand, setting, seed):
        return f"{cand}@{setting}" + ("" if seed == 1 else f"#seed{seed}")

    def one(job):
        cand, setting, seed = job
        key = key_of(cand, setting, seed)
        folder = os.path.join(a.out, "runs", cand.replace("/", "_"),
                              *([] if seed == 1 else [f"seed-{seed}"]), setting)
        cv = os.path.join(folder, "cv.json")
        if not os.path.exists(cv) and key in reused:
            return key, reused[key]
        if not os.path.exists(cv):
            os.makedirs(os.path.dirname(folder), exist_ok=True)
            start = time.time()
            code = run([a.regolith, "train", "--out", folder, "--cross-validate", "--threads", "1",
                        "--seed", str(seed)] + all_settings[setting] + flags_of(cand),
                       folder + ".log")
            if code != 0:
                return key, {"error": f"exit {code}, see {folder}.log"}
            seconds = time.time() - start
        else:
            seconds = None
        r = json.load(open(cv))
        out = {k: r[k] for k in r if k.endswith("_mean") or k.endswith("_std")}
        # The worst fold, which is what one new drive meets (AUROC over the folds with errors).
        folds = [f.get("test", f) for f in r.get("per_fold", [])]
        aurocs = [f["auroc_error_entropy"] for f in folds if f.get("auroc_error_entropy") is not None]
        if folds:
            out["worst_fold"] = {"accuracy": min(f["accuracy"] for f in folds),
                                 "ece_top_label": max(f["ece_top_label"] for f in folds),
                                 "auroc_error_entropy": min(aurocs) if aurocs else None}
        if "out_of_fold" in r:  # since session 22: every fold's test windows pooled
            out["out_of_fold"] = r["out_of_fold"]
        out["seconds"] = seconds if seconds is not None else results.get(key, {}).get("seconds")
        return key, out

    done = 0
    with cf.ThreadPoolExecutor(a.jobs) as pool:
        for key, r in pool.map(one, jobs):
            done += 1
            results[key] = r
            json.dump(results, open(results_path, "w"), indent=2, sort_keys=True)
            print(f"[{done}/{len(jobs)}] {key}: " + (r.get("error") or
                  "acc {accuracy_mean:.3f}  ECE {ece_top_label_mean:.3f}  AUROC(H) "
                  "{auroc_error_entropy_mean:.3f}  AUROC(MI) {auroc_error_mutual_information_mean:.3f}"
                  .format(**r)), flush=True)

    # Each cell: the mean over the seeds (what the ranks below compare).
    metrics = ("accuracy_mean", "ece_top_label_mean", "auroc_error_entropy_mean")
    table = {}
    for c in chosen:
        for s in chosen_settings:
            runs = [results.get(key_of(c, s, seed), {}) for seed in seeds]
            if all("accuracy_mean" in r for r in runs):
                table[f"{c}@{s}"] = {m: sum(r[m] for r in runs) / len(runs) for m in metrics}
                table[f"{c}@{s}"]["spread"] = {m: (min(r[m] for r in runs), max(r[m] for r in runs))
                                               for m in metrics}
            else:
                table[f"{c}@{s}"] = {"error": next((r["error"] for r in runs if "error" in r), "—")}
    print("\n| candidate | " + " | ".join(chosen_settings) + " | worst rank |")
    print("|---|" + "---|" * (len(chosen_settings) + 1))
    # Rank per setting on the sum of the three targets' ranks (accuracy, ECE, AUROC(entropy)).
    ranks = {c: [] for c in chosen}
    for s in chosen_settings:
        ok = [c for c in chosen if "error" not in table.get(f"{c}@{s}", {"error": 1})]
        for metric, sign in (("accuracy_mean", -1), ("ece_top_label_mean", 1),
                             ("auroc_error_entropy_mean", -1)):
            order = sorted(ok, key=lambda c: sign * table[f"{c}@{s}"][metric])
            for i, c in enumerate(order):
                ranks[c].append((s, i + 1))
    for c in chosen:
        cells = []
        for s in chosen_settings:
            r = table.get(f"{c}@{s}", {})
            cells.append(r.get("error", "—") if "accuracy_mean" not in r else
                         "{accuracy_mean:.3f} / {ece_top_label_mean:.3f} / {auroc_error_entropy_mean:.3f}"
                         .format(**r))
        per_setting = {}
        for s, rank in ranks[c]:
            per_setting[s] = per_setting.get(s, 0) + rank
        worst = max(per_setting.values()) if per_setting else "—"
        print(f"| {c} | " + " | ".join(cells) + f" | {worst} |")
    print("\ncells: accuracy / top-label ECE / AUROC(entropy -> error), 5-fold mean"
          + (f" averaged over seeds {a.seeds}" if len(seeds) > 1 else "") +
          "; worst rank: the largest, over settings, of the summed ranks of the three")
    if len(seeds) > 1:
        print("\nspread over the seeds (min-max):")
        for c in chosen:
            for s in chosen_settings:
                sp = table[f"{c}@{s}"].get("spread")
                if sp:
                    print(f"  {c} @ {s}: " + ", ".join(
                        f"{m.replace('_mean', '')} {lo:.3f}-{hi:.3f}" for m, (lo, hi) in sp.items()))

    def per_seed_table(title, key, cell):
        """One row per candidate: `cell` of the seeds' `key` entries, or — if a seed lacks it."""
        print(title)
        for c in chosen:
            cells = []
            for s in chosen_settings:
                entries = [results.get(key_of(c, s, seed), {}).get(key) for seed in seeds]
                cells.append(cell(entries) if all(entries) else "—")
            print(f"| {c} | " + " | ".join(cells) + " |")

    def worst_cell(worst):
        aurocs = [w["auroc_error_entropy"] for w in worst if w["auroc_error_entropy"] is not None]
        return (f"{min(w['accuracy'] for w in worst):.3f} / "
                f"{max(w['ece_top_label'] for w in worst):.3f} / "
                + (f"{min(aurocs):.3f}" if aurocs else "—"))

    def pooled_cell(pooled):
        mean = {k: sum(p[k] for p in pooled) / len(pooled)
                for k in ("accuracy", "ece_top_label", "ece_top_label_floor", "auroc_error_entropy")}
        return ("{accuracy:.3f} / {ece_top_label:.3f} ({ece_top_label_floor:.3f}) / "
                "{auroc_error_entropy:.3f}".format(**mean))

    per_seed_table("\nworst fold over every fold of every seed (accuracy / ECE / AUROC(entropy -> "
                   "error)):", "worst_fold", worst_cell)
    per_seed_table("\nout of fold (every fold's test windows pooled, each under its fold's model), "
                   "mean over the seeds: accuracy / ECE (a calibrated model's) / AUROC(entropy -> "
                   "error):", "out_of_fold", pooled_cell)

    # Ranks within a run depend on which other candidates are in it, so a candidate replaces
    # the defaults only when it wins head to head: the same rule on the two alone.
    if DEFAULTS in chosen:
        print(f"\nhead to head with the defaults ({DEFAULTS}): the candidate's worst : the defaults'")
        for c in chosen:
            if c == DEFAULTS:
                continue
            pair = [c, DEFAULTS]
            if any("accuracy_mean" not in table.get(f"{x}@{s}", {}) for x in pair
                   for s in chosen_settings):
                continue
            worst = {x: 0 for x in pair}
            for s in chosen_settings:
                total = {x: 0 for x in pair}
                for metric, sign in (("accuracy_mean", -1), ("ece_top_label_mean", 1),
                                     ("auroc_error_entropy_mean", -1)):
                    order = sorted(pair, key=lambda x: sign * table[f"{x}@{s}"][metric])
                    for i, x in enumerate(order):
                        total[x] += i + 1
                for x in pair:
                    worst[x] = max(worst[x], total[x])
            verdict = "replaces the defaults" if worst[c] < worst[DEFAULTS] else "does not"
            print(f"  {c}: {worst[c]} : {worst[DEFAULTS]} ({verdict})")


if __name__ == "__main__":
    main()
