#!/usr/bin/env python3
"""Training-time ideas for novel terrain, tried in PyTorch before building them (README, "Novel
terrain"): leave-one-class-out on Vulpi, the defaults' raw network (2 x [conv 32 k7, BN, ReLU,
max-pool 4, dropout 0.3], GAP, dense; Adam 1e-3 cosine, 30 epochs, MC dropout 10 passes) as the
members of an ensemble, with

  members=G1,G2,...  one member per sensor group, each reading only its channels: all, imu
                     (gyro and accelerometer), wheels (speed and current), gyro+wheels,
                     acc+wheels. Members that read different sensors may disagree on terrain
                     none of them was trained on, which members that differ by seed do not.
  oe=BETA            mixup outlier exposure: each batch also trains, with weight BETA, blends
                     lam x_a + (1 - lam) x_b (lam in [0.3, 0.7]) of windows of two different
                     classes towards the uniform distribution (0: off).

    /usr/bin/python3 bench/python/novelty_training_peer.py [members=all,all,all] [oe=0]

Each class in turn is left out of training; test: fold 0 of the peer's 5-fold block split (its
known-class windows) and every window of the left-out class. Prints, per left-out class, the
known test windows' accuracy, ECE (no temperature) and AUROC(entropy -> error), the OOD AUROC of
the mixture's entropy and of its mutual information (unseen against known test windows), and each
member's accuracy; then the mean OOD AUROCs. Needs python3-torch (`scripts/setup.sh
--python-bench`); shares the loader, split and network of front_end_peer.py.
"""
import os
import sys

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import front_end_peer as peer  # noqa: E402

GROUPS = {"all": list(range(10)), "imu": list(range(6)), "wheels": list(range(6, 10)),
          "gyro+wheels": [0, 1, 2, 6, 7, 8, 9], "acc+wheels": [3, 4, 5, 6, 7, 8, 9]}


def mixup_outliers(beta):
    """The extra loss of front_end_peer.train: blends of two different classes' windows towards
    the uniform distribution, at weight beta (a partner is drawn for every batch, beta 0 too)."""
    def loss(net, x, labels, i):
        partner = torch.randint(0, len(x), (len(i),))
        other = labels[partner] != labels[i]
        if beta <= 0 or not other.any():
            return 0.0
        lam = torch.empty(int(other.sum()), 1, 1).uniform_(0.3, 0.7)
        blend = lam * x[i][other] + (1 - lam) * x[partner][other]
        return beta * (-F.log_softmax(net(blend), 1).mean(1)).mean()
    return loss


def entropy(p):
    return -(p * np.log(p + 1e-12)).sum(1)


def left_out(units, fold, out_class, members, beta):
    """One leave-one-class-out case: the figures printed for it."""
    known = [c for c in range(len(peer.CLASSES)) if c != out_class]
    index = {c: i for i, c in enumerate(known)}
    test = [u for u, f in zip(units, fold) if f == 0 and u["label"] != out_class]
    rest = [u for u, f in zip(units, fold) if f != 0 and u["label"] != out_class]
    xt, yt = peer.windows(rest)
    xs, ys = peer.windows(test)
    xu, _ = peer.windows([u for u in units if u["label"] == out_class])
    yt, ys = np.array([index[c] for c in yt]), np.array([index[c] for c in ys])
    mean, std = xt.reshape(-1, 10).mean(0), xt.reshape(-1, 10).std(0) + 1e-6

    def tensor(x, group):
        return torch.tensor(((x - mean) / std)[:, :, group]).permute(0, 2, 1).contiguous()

    known_p, unseen_p = [], []
    for m, name in enumerate(members):
        group = GROUPS[name]
        torch.manual_seed(1 + 1000 * m)
        net = peer.network("raw", len(group), len(known))
        peer.train(net, tensor(xt, group), yt, epochs=30, extra_loss=mixup_outliers(beta))
        known_p.append(peer.mc_probabilities(net, tensor(xs, group)))
        unseen_p.append(peer.mc_probabilities(net, tensor(xu, group)))
    pk, pu = np.mean(known_p, 0), np.mean(unseen_p, 0)
    mik = entropy(pk) - np.mean([entropy(p) for p in known_p], 0)
    miu = entropy(pu) - np.mean([entropy(p) for p in unseen_p], 0)
    unseen = np.r_[np.zeros(len(pk), bool), np.ones(len(pu), bool)]
    wrong = pk.argmax(1) != ys
    return {"accuracy": float(1 - wrong.mean()), "ece": peer.ece(pk, ys),
            "auroc_error": peer.auroc(entropy(pk), wrong),
            "ood_entropy": peer.auroc(np.r_[entropy(pk), entropy(pu)], unseen),
            "ood_mi": peer.auroc(np.r_[mik, miu], unseen),
            "member_accuracy": [float((p.argmax(1) == ys).mean()) for p in known_p]}


def main():
    torch.set_num_threads(1)
    options = dict(a.split("=") for a in sys.argv[1:])
    members = options.get("members", "all,all,all").split(",")
    beta = float(options.get("oe", 0))
    if any(m not in GROUPS for m in members):
        sys.exit(f"members: each one of {', '.join(GROUPS)}")
    units = peer.blocks(peer.load())
    fold = peer.folds(units, 5, 1)
    rows = []
    for c, name in enumerate(peer.CLASSES):
        r = left_out(units, fold, c, members, beta)
        rows.append(r)
        print(f"members={','.join(members)} oe={beta:g} without {name}: accuracy "
              f"{r['accuracy']:.3f}  ECE {r['ece']:.3f}  AUROC(entropy -> error) "
              f"{r['auroc_error']:.3f}  OOD AUROC entropy {r['ood_entropy']:.3f}  MI "
              f"{r['ood_mi']:.3f}  members' accuracy "
              + " ".join(f"{m}:{a:.3f}" for m, a in zip(members, r["member_accuracy"])),
              flush=True)
    print(f"members={','.join(members)} oe={beta:g} mean OOD AUROC: entropy "
          f"{np.mean([r['ood_entropy'] for r in rows]):.3f}  MI "
          f"{np.mean([r['ood_mi'] for r in rows]):.3f}")


if __name__ == "__main__":
    main()
