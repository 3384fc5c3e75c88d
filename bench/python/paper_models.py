#!/usr/bin/env python3
"""The same two models and protocol as bench/ModelBench.cpp, run by PyTorch from Python
(Debian's python3-torch, LibTorch 1.13 underneath): M = 10 MC-dropout passes in one batch, one
thread, IMU input (6 channels). Prints ms per window and effective GFLOP/s (same nominal FLOP
count as the C++ benchmark), and training windows/s; --json FILE writes them.

    /usr/bin/python3 bench/python/paper_models.py [--json out.json]

Needs python3-torch: `scripts/setup.sh --python-bench` installs it.
"""
import argparse
import json
import time
import warnings

warnings.filterwarnings("ignore", message=".*padding=.same.*")

import torch
import torch.nn as nn
import torch.nn.functional as F

PASSES, CHANNELS, CLASSES = 10, 6, 2


class Cnn(nn.Module):
    """Conv -> MC dropout (first two blocks) -> BN -> ReLU -> max-pool, then dense."""

    def __init__(self, window, filters, kernels, pool, p=0.2):
        super().__init__()
        self.convs, self.bns, self.pool, self.p = nn.ModuleList(), nn.ModuleList(), pool, p
        c = CHANNELS
        for f, k in zip(filters, kernels):
            self.convs.append(nn.Conv1d(c, f, k, padding="same"))
            self.bns.append(nn.BatchNorm1d(f))
            c = f
        with torch.no_grad():
            n = self.features(torch.zeros(1, CHANNELS, window)).flatten(1).shape[1]
        self.head = nn.Linear(n, CLASSES)

    def features(self, x):
        for b, (conv, bn) in enumerate(zip(self.convs, self.bns)):
            x = conv(x)
            if b < 2:
                x = F.dropout(x, self.p, training=True)
            x = F.relu(bn(x))
            if x.shape[2] >= self.pool:
                x = F.max_pool1d(x, self.pool)
        return x

    def forward(self, x):
        return self.head(self.features(x).flatten(1))


class CnnLstm(Cnn):
    def __init__(self, window, filters, kernels, pool, units, p=0.2):
        super().__init__(window, filters, kernels, pool, p)
        self.lstm = nn.LSTM(filters[-1], units, batch_first=True)
        self.head = nn.Linear(units, CLASSES)

    def forward(self, x):
        x = self.features(x).transpose(1, 2)
        x = self.lstm(x)[0][:, -1]
        return self.head(F.dropout(x, self.p, training=True))


def macs_cnn(window, filters, kernels, pool):
    macs, c, length = 0, CHANNELS, window
    for f, k in zip(filters, kernels):
        macs += f * c * k * length
        c, length = f, (length // pool if length >= pool else length)
    return macs, c, length


def bench(name, model, window, macs):
    model.eval()  # BatchNorm in inference mode; the dropout calls above stay on
    x = torch.randn(1, CHANNELS, window)
    with torch.no_grad():
        for _ in range(5):
            torch.softmax(model(x.repeat(PASSES, 1, 1)), 1).mean(0)
        n, start = 0, time.perf_counter()
        while time.perf_counter() - start < 2.0:
            torch.softmax(model(x.repeat(PASSES, 1, 1)), 1).mean(0)
            n += 1
    seconds = (time.perf_counter() - start) / n
    # Training: one epoch over 256 windows, batch 32, Adam.
    model.train()
    xs, ys = torch.randn(256, CHANNELS, window), torch.arange(256) % 2
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    start = time.perf_counter()
    for b in range(0, 256, 32):
        opt.zero_grad()
        loss = F.cross_entropy(model(xs[b:b + 32]), ys[b:b + 32])
        loss.backward()
        opt.step()
    train_seconds = time.perf_counter() - start
    r = {"model": name, "ms_per_window": seconds * 1e3,
         "gflops": 2.0 * PASSES * macs / seconds * 1e-9,
         "train_windows_per_s": 256 / train_seconds}
    print(f"{name:9s} {r['ms_per_window']:7.2f} ms/window  {r['gflops']:6.1f} GFLOP/s  "
          f"training {r['train_windows_per_s']:6.0f} windows/s")
    return r


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(1)
    results = []
    m, c, length = macs_cnn(1000, [26], [9], 4)
    m += 4 * 67 * (c + 67) * length + 67 * CLASSES
    results.append(bench("cnn-lstm", CnnLstm(1000, [26], [9], 4, 67), 1000, m))
    m, c, length = macs_cnn(400, [16, 63, 102], [6, 5, 11], 2)
    m += c * length * CLASSES
    results.append(bench("cnn", Cnn(400, [16, 63, 102], [6, 5, 11], 2), 400, m))
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"torch": torch.__version__, "results": results}, f, indent=2)


if __name__ == "__main__":
    main()
