#!/usr/bin/env python3
"""An independent check of the front ends (README, "Choosing the defaults"): the defaults' raw
CNN, the spectrogram CNN and the raw+spectrogram CNN written again in PyTorch, with their own
loader, resampling and fold assignment (nothing shared with Regolith's C++), 5-fold CV on Vulpi.

    /usr/bin/python3 bench/python/front_end_peer.py MEMBERS recordings|blocks [split=SEED] [epochs=N]
                                                    [prior=S] [site=SPEC]

MEMBERS is one front end (raw, spectrogram, raw+spectrogram) or a comma-separated list of them:
a deep ensemble, each member trained from its own seed and sampled with MC dropout, their
pass-averaged probabilities averaged, one temperature over the mixture (e.g. raw,raw,raw
against raw,raw,raw+spectrogram). `plain` is issue 15's baseline, the "40-line PyTorch CNN"
the defaults must beat on a new robot: 2 x [conv 32 k7, BN, ReLU, max-pool 4, dropout 0.2],
global average pooling, dense; Adam 1e-3 at a constant rate, unweighted loss, 20 epochs, MC
dropout 10 passes, no temperature. `epochs=N` trains every member for N epochs instead of 20
(the cosine schedule stretched to them). `prior=S` prints a second line with the temperature
fitted under Regolith's prior (log T ~ N(0, S^2), one observation per validation unit), from the
same networks. `site=SPEC` reads a simulated site's labelled-CSV logs instead of Vulpi's (the
sites of scripts/defaults_study.py, e.g. DIR/sim-slow-wheels/logs/dataset.yaml), with the same
windows in seconds at the spec's rate; with `recordings` each log is a unit, dealt by the
label of most of its samples.

Prints accuracy, top-label ECE and AUROC(entropy -> error), means over folds, and per fold. A
class with no training window in a fold is left out of that fold's networks and its test
windows are scored apart (Regolith's rule since session 18); the accuracy that counts them as
errors is printed beside.
Needs python3-torch: `scripts/setup.sh --python-bench` installs it.
"""
import glob
import os
import sys
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", "shared",
                    "data", "vulpi")
CLASSES = ["CONCRETE", "DIRT_ROAD", "PLOUGHED", "UNPLOUGHED"]
RATE = 50.0


def load_site(spec_path):
    """A simulated site's labelled-CSV logs (scripts/defaults_study.py writes them): every
    stream already on the spec's clock, so the rows are the samples. The channels of every
    stream but the pose; idle stretches (every idle speed channel below its threshold for at
    least min_seconds) dropped; each log cut into its runs of one label, so no unit straddles a
    terrain change. Each segment keeps its samples' times [s] and its log's file stem. Sets
    CLASSES and RATE from the spec."""
    import csv
    import yaml
    global CLASSES, RATE
    spec = yaml.safe_load(open(spec_path))
    if spec.get("layout") != "labelled-csv":
        sys.exit(f"{spec_path}: only the labelled-csv layout is read here")
    CLASSES, RATE = list(spec["classes"]), float(spec["rate_hz"])
    channels = [c for st in spec["streams"] if st.get("role") != "pose" for c in st["channels"]]
    time_column = spec["streams"][0]["time_column"]
    to_seconds = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}[spec["streams"][0]["time_unit"]]
    idle = spec.get("idle", {})
    root = os.path.join(os.path.dirname(os.path.abspath(spec_path)), spec.get("root", "."))
    segments = []
    for path in sorted(glob.glob(os.path.join(root, "*.csv"))):
        with open(path) as f:
            rows = list(csv.DictReader(f))
        x = np.array([[float(r[c]) for c in channels] for r in rows], dtype=np.float32)
        t = np.array([float(r[time_column]) * to_seconds for r in rows])
        label = np.array([CLASSES.index(r[spec.get("label_column", "label")])
                          if r[spec.get("label_column", "label")] in CLASSES else -1
                          for r in rows])
        keep = label >= 0
        if idle.get("speed_channels"):
            speeds = np.abs(x[:, [channels.index(c) for c in idle["speed_channels"]]])
            still = (speeds < idle["threshold"]).all(1)
            run_start, shortest = None, int(round(idle.get("min_seconds", 1) * RATE))
            for i in range(len(still) + 1):
                if i < len(still) and still[i]:
                    run_start = i if run_start is None else run_start
                elif run_start is not None:
                    if i - run_start >= shortest:
                        keep[run_start:i] = False
                    run_start = None
        # Runs of kept rows of one label.
        edges = np.flatnonzero(np.diff(np.r_[-2, np.where(keep, label, -1), -2]) != 0)
        for a, b in zip(edges[:-1], edges[1:]):
            if keep[a]:
                segments.append({"label": int(label[a]), "x": x[a:b], "t": t[a:b], "log": path,
                                 "recording": os.path.splitext(os.path.basename(path))[0]})
    return segments


def logs(segments):
    """Whole logs as units (recordings held out): each log's segments, labelled for the
    stratified dealing by the label of most of its samples."""
    by_log = {}
    for seg in segments:
        by_log.setdefault(seg["log"], []).append(seg)
    units = []
    for parts in by_log.values():
        samples = np.bincount([p["label"] for p in parts], [len(p["x"]) for p in parts],
                              minlength=len(CLASSES))
        units.append({"label": int(samples.argmax()), "segments": parts})
    return units


def load():
    """Each recording on a 50-Hz clock: IMU interpolated, wheels held; standstill dropped. Each
    keeps its samples' times in the log's clock [s] and its name as Regolith writes it
    (CLASS/N)."""
    recordings = []
    for label, name in enumerate(CLASSES):
        for imu_path in sorted(glob.glob(f"{ROOT}/{name}/imu_*.csv")):
            n = imu_path.split("_")[-1][:-4]
            imu = np.genfromtxt(imu_path, delimiter=",", names=True)
            pro = np.genfromtxt(f"{ROOT}/{name}/pro_{n}.csv", delimiter=",", names=True)
            t = np.arange(max(imu["time"][0], pro["time"][0]),
                          min(imu["time"][-1], pro["time"][-1]), 1 / RATE)
            x = [np.interp(t, imu["time"], imu[k]) for k in ["wx", "wy", "wz", "ax", "ay", "az"]]
            held = np.clip(np.searchsorted(pro["time"], t, side="right") - 1, 0, len(pro) - 1)
            x += [pro[k][held] for k in ["velL", "velR", "curL", "curR"]]
            x = np.stack(x, 1).astype(np.float32)
            moving = (np.abs(x[:, 6]) > 0.05) | (np.abs(x[:, 7]) > 0.05)
            recordings.append({"label": label, "x": x[moving], "t": t[moving],
                               "recording": f"{name}/{n}"})
    return recordings


def blocks(recordings, seconds=5):
    size = int(seconds * RATE)
    return [{"label": r["label"], "x": r["x"][b:b + size]}
            for r in recordings for b in range(0, len(r["x"]), size)]


def folds(units, k, seed):
    """Units of each class shuffled, then dealt round-robin into k folds."""
    rng = np.random.default_rng(seed)
    fold, j = [0] * len(units), 0
    for label in range(len(CLASSES)):
        ids = [i for i, u in enumerate(units) if u["label"] == label]
        rng.shuffle(ids)
        for i in ids:
            fold[i] = j % k
            j += 1
    return fold


def windows(units, w=None, s=None):
    """2-s windows every 0.2 s at RATE (the defaults' windows)."""
    w, s = w or int(round(2 * RATE)), s or int(round(0.2 * RATE))
    x, y = [], []
    units = [seg for u in units for seg in u.get("segments", [u])]  # a whole log: its segments
    for u in units:
        for a in range(0, len(u["x"]) - w + 1, s):
            x.append(u["x"][a:a + w])
            y.append(u["label"])
    return np.stack(x), np.array(y)


def auroc(score, positive):
    if positive.all() or not positive.any():
        return float("nan")
    ranks = np.argsort(np.argsort(score)) + 1
    n1 = positive.sum()
    return (ranks[positive].sum() - n1 * (n1 + 1) / 2) / (n1 * (len(positive) - n1))


def ece(p, y, bins=15):
    confidence, predicted, total = p.max(1), p.argmax(1), 0.0
    for b in range(bins):
        m = (confidence > b / bins) & (confidence <= (b + 1) / bins)
        if m.any():
            total += m.mean() * abs((predicted[m] == y[m]).mean() - confidence[m].mean())
    return total


class Spectrogram(nn.Module):
    """Per channel, log(1 + |STFT|) of 32-sample Hann frames every 8, then a batch norm."""

    def __init__(self, channels, frame=32, hop=8):
        super().__init__()
        self.frame, self.hop = frame, hop
        self.register_buffer("window", torch.hann_window(frame))
        self.norm = nn.BatchNorm1d(channels * (frame // 2 + 1))

    def forward(self, x):
        b, c, t = x.shape
        z = torch.stft(x.reshape(b * c, t), n_fft=self.frame, hop_length=self.hop,
                       window=self.window, center=False, return_complex=True)
        m = torch.log1p(z.abs())
        return self.norm(m.reshape(b, c * m.shape[1], m.shape[2]))


class Gap(nn.Module):
    def forward(self, x):
        return x.mean(2)


def block(i, o, k, pool, p=0.3):
    return [nn.Conv1d(i, o, k, padding=k // 2), nn.BatchNorm1d(o), nn.ReLU(),
            nn.MaxPool1d(pool, ceil_mode=True), nn.Dropout(p)]


class BothStacks(nn.Module):
    """raw+spectrogram: the raw stack on the samples, a 64/64 k 3/3 stack on the spectrogram,
    the dense layer reading both stacks' time averages."""

    def __init__(self, channels, classes):
        super().__init__()
        self.raw = nn.Sequential(*block(channels, 32, 7, 4), *block(32, 32, 7, 4), Gap())
        self.spectrogram = nn.Sequential(Spectrogram(channels), *block(channels * 17, 64, 3, 1),
                                         *block(64, 64, 3, 1), Gap())
        self.dense = nn.Linear(32 + 64, classes)

    def forward(self, x):
        return self.dense(torch.cat([self.raw(x), self.spectrogram(x)], 1))


def network(front_end, channels, classes):
    if front_end == "plain":  # issue 15's baseline: the same stack with dropout 0.2
        return nn.Sequential(*block(channels, 32, 7, 4, 0.2), *block(32, 32, 7, 4, 0.2), Gap(),
                             nn.Linear(32, classes))
    if front_end == "raw":  # the defaults: 2 x [conv 32 k7, BN, ReLU, pool 4, dropout 0.3]
        return nn.Sequential(*block(channels, 32, 7, 4), *block(32, 32, 7, 4), Gap(),
                             nn.Linear(32, classes))
    if front_end == "raw+spectrogram":
        return BothStacks(channels, classes)
    width = channels * 17  # 64/64, k 3/3, no pooling
    return nn.Sequential(Spectrogram(channels), *block(width, 64, 3, 1), *block(64, 64, 3, 1),
                         Gap(), nn.Linear(64, classes))


def train(net, xt_, yt, epochs=20, plain=False, extra_loss=None):
    """Adam 1e-3 cosine-annealed, batch 32, class-weighted cross-entropy (plain: a constant
    rate and an unweighted loss). extra_loss(net, x, labels, batch) adds a term to each batch's
    loss (novelty_training_peer.py's outlier exposure)."""
    counts = np.bincount(yt).astype(float)  # the fold's trained classes, renumbered
    weights = None if plain else torch.tensor(
        np.where(counts > 0, counts.sum() / np.maximum(counts, 1) / len(counts), 0),
        dtype=torch.float32)
    batches = (len(xt_) + 31) // 32
    optimiser = torch.optim.Adam(net.parameters(), 1e-3)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, epochs * batches, 1e-5)
    if plain:
        schedule = torch.optim.lr_scheduler.LambdaLR(optimiser, lambda step: 1.0)
    labels = torch.tensor(yt)
    for _ in range(epochs):
        net.train()
        order = torch.randperm(len(xt_))
        for b in range(0, len(xt_), 32):
            i = order[b:b + 32]
            loss = F.cross_entropy(net(xt_[i]), labels[i], weight=weights)
            if extra_loss is not None:
                loss = loss + extra_loss(net, xt_, labels, i)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            schedule.step()


def mc_probabilities(net, x, passes=10):
    net.eval()
    for m in net.modules():
        if isinstance(m, nn.Dropout):
            m.train()
    with torch.no_grad():
        return torch.stack([F.softmax(net(x), 1) for _ in range(passes)]).mean(0).numpy()


def main():
    torch.set_num_threads(1)
    members, setting = sys.argv[1].split(","), sys.argv[2]
    options = dict(a.split("=") for a in sys.argv[3:])
    seed, epochs = int(options.get("split", 1)), int(options.get("epochs", 20))
    prior = float(options.get("prior", 0))
    recordings = load_site(options["site"]) if "site" in options else load()
    if "site" in options and setting == "recordings":
        units = logs(recordings)  # a simulated log crosses several terrains
    else:
        units = recordings if setting == "recordings" else blocks(recordings)
    fold = folds(units, 5, seed)
    results = {}
    for k in range(5):
        rest = [u for u, f in zip(units, fold) if f != k]
        rng = np.random.default_rng(k)
        validation = set()
        for label in range(len(CLASSES)):  # a fifth of each class's other units
            ids = [i for i, u in enumerate(rest) if u["label"] == label]
            rng.shuffle(ids)
            if len(ids) > 1:
                validation.update(ids[:max(1, int(round(0.2 * len(ids))))])
        xt, yt = windows([u for i, u in enumerate(rest) if i not in validation])
        xv, yv = windows([u for i, u in enumerate(rest) if i in validation])
        xs, ys = windows([u for u, f in zip(units, fold) if f == k])
        # A class with no training window in this fold (DIRT_ROAD's one recording, held out) is
        # left out of the networks; its test windows are unseen terrain, scored apart.
        trained = sorted(set(yt.tolist()))
        index = {c: i for i, c in enumerate(trained)}
        keep_v, keep_s = np.isin(yv, trained), np.isin(ys, trained)
        unseen = int((~keep_s).sum())
        xv, yv = xv[keep_v], np.array([index[c] for c in yv[keep_v]])
        xs, ys = xs[keep_s], np.array([index[c] for c in ys[keep_s]])
        yt = np.array([index[c] for c in yt])
        mean = xt.reshape(-1, xt.shape[2]).mean(0)
        std = xt.reshape(-1, xt.shape[2]).std(0) + 1e-6
        tensor = lambda x: torch.tensor((x - mean) / std).permute(0, 2, 1).contiguous()
        xt_, xv_, xs_ = tensor(xt), tensor(xv), tensor(xs)
        start = time.time()
        nets = []
        for m, front_end in enumerate(members):  # member 0 keeps the single network's seed
            torch.manual_seed(k + 1000 * m)
            nets.append(network(front_end, xt_.shape[1], len(trained)))
            train(nets[-1], xt_, yt, epochs=epochs, plain=front_end == "plain")
        mixture = lambda x: np.mean([mc_probabilities(net, x) for net in nets], 0)
        # Temperature on the log of the pass-averaged probabilities, fitted on validation; with
        # prior=S also the posterior mode under log T ~ N(0, S^2), the validation NLL counted
        # once per validation unit (Regolith's rule since session 21).
        log_v = torch.tensor(np.log(mixture(xv_) + 1e-12))
        grid = np.exp(np.linspace(np.log(0.05), np.log(10), 200))
        nll = np.array([F.cross_entropy(log_v / t, torch.tensor(yv)).item() for t in grid])
        n_units = sum(1 for i, u in enumerate(rest) if i in validation and u["label"] in index)
        log_p = torch.tensor(np.log(mixture(xs_) + 1e-12))
        for rule, sigma in ([("ml", 0.0)] + ([("prior", prior)] if prior > 0 else [])):
            penalty = np.log(grid) ** 2 / (2 * sigma ** 2 * max(n_units, 1)) if sigma > 0 else 0
            temperature = (1.0 if set(members) == {"plain"}
                           else grid[int(np.argmin(nll + penalty))])
            p = F.softmax(log_p / temperature, 1).numpy()
            entropy = -(p * np.log(p + 1e-12)).sum(1)
            wrong = p.argmax(1) != ys
            results.setdefault(rule, []).append({
                "accuracy": float((~wrong).mean()), "ece": ece(p, ys),
                "auroc": auroc(entropy, wrong), "seconds": time.time() - start,
                "temperature": float(temperature),
                "accuracy_counting_unseen": float((~wrong).sum() / (len(ys) + unseen))})
    for rule, rows in results.items():
        mean = {k: float(np.nanmean([r[k] for r in rows])) for k in rows[0]}
        print(f"{','.join(members)} {setting} split={seed} epochs={epochs}"
              + (f" temperature prior={prior}" if rule == "prior" else "") + ": accuracy "
              f"{mean['accuracy']:.3f}  ECE {mean['ece']:.3f}  AUROC(entropy -> error) "
              f"{mean['auroc']:.3f}  (over the classes each fold trained on; counting unseen "
              f"windows as errors, accuracy "
              f"{mean['accuracy_counting_unseen']:.3f}); trained in "
              f"{sum(r['seconds'] for r in rows):.0f} s  | per fold acc/AUROC/T "
              + " ".join(f"{r['accuracy']:.2f}/{r['auroc']:.2f}/{r['temperature']:.2f}"
                         for r in rows))


if __name__ == "__main__":
    main()
