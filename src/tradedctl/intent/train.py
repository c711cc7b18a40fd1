"""Train the intent models on simulated users (CPU, one thread; ~30 min on a busy 2-core machine).

    python -m tradedctl.intent.train --model both --seed 0      # -> models/intent_{mlp,gru}.{pt,json}

Data: ``dataset.train_set``. The paper's size (~350 trajectories of two users
in four layouts) is ``--users 2 --layouts 4 --per-user-layout 44`` (352);
the default is 8 simulated persons x 24 layouts x 6 = 1152 episodes (each
person reaches for every (object, direction) pair once in every layout),
because two persons in four layouts do not teach a model to generalise to a
new layout (it learns where the objects of those four layouts lie instead of
"the object near the hand"; see the report). Every frame is labelled with
the episode's target object and direction (the rest frames too, as the
paper's key-press-delimited recordings are).
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from tradedctl.intent import dataset, models
from tradedctl.intent.hand import LeapMapping


def _normalisation(seqs):
    X = np.concatenate([s.X for s in seqs])
    return X.mean(0), X.std(0)


def train_mlp(seqs, epochs=12, seed=0, lr=1e-3, batch=256, progress=True):
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    X = np.concatenate([s.X for s in seqs]).astype(np.float32)
    yo = np.concatenate([np.full(len(s.X), s.obj) for s in seqs])
    yd = np.concatenate([np.full(len(s.X), s.direction) for s in seqs])
    m = models.build("mlp")
    m.set_normalisation(*_normalisation(seqs))
    opt = torch.optim.Adam(m.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, epochs)
    ce = nn.CrossEntropyLoss()
    Xt, yot, ydt = torch.as_tensor(X), torch.as_tensor(yo), torch.as_tensor(yd)
    for ep in tqdm(range(epochs), desc="mlp", disable=not progress):
        perm = torch.as_tensor(rng.permutation(len(X)))
        tot = 0.0
        for i in range(0, len(X), batch):
            b = perm[i:i + batch]
            lo, ld = m(Xt[b])
            loss = ce(lo, yot[b]) + ce(ld, ydt[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
            tot += float(loss.detach()) * len(b)
        sched.step()
    m.eval()
    return m, {"epochs": epochs, "final_loss": tot / len(X), "frames": int(len(X))}


def train_gru(seqs, epochs=30, seed=0, lr=3e-3, batch=8, progress=True, heading_dropout=0.0):
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    m = models.build("gru")
    m.heading_dropout = heading_dropout
    m.set_normalisation(*_normalisation(seqs))
    opt = torch.optim.Adam(m.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, epochs)
    ce = nn.CrossEntropyLoss(reduction="none")
    for ep in tqdm(range(epochs), desc="gru", disable=not progress):
        order = rng.permutation(len(seqs))
        tot, cnt = 0.0, 0
        for i in range(0, len(order), batch):
            group = [seqs[j] for j in order[i:i + batch]]
            L = max(len(s.X) for s in group)
            x = torch.zeros(len(group), L, group[0].X.shape[1])
            mask = torch.zeros(len(group), L)
            yo = torch.zeros(len(group), L, dtype=torch.long)
            yd = torch.zeros(len(group), L, dtype=torch.long)
            for r, s in enumerate(group):
                n = len(s.X)
                x[r, :n] = torch.as_tensor(s.X)
                mask[r, :n] = 1
                yo[r, :n], yd[r, :n] = s.obj, s.direction
            lo, ld, _ = m(x)
            loss = ((ce(lo.reshape(-1, 3), yo.reshape(-1)) + ce(ld.reshape(-1, 2), yd.reshape(-1)))
                    * mask.reshape(-1)).sum() / mask.sum()
            opt.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(m.parameters(), 1.0)
            opt.step()
            tot, cnt = tot + float(loss), cnt + 1
        sched.step()
    m.eval()     # the heading dropout acts in training mode only
    return m, {"epochs": epochs, "final_loss": tot / max(cnt, 1), "sequences": len(seqs),
               "heading_dropout": heading_dropout}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", choices=("mlp", "gru", "both"), default="both")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--users", type=int, default=8, help="simulated persons (paper: 2)")
    ap.add_argument("--layouts", type=int, default=24, help="table layouts (paper: 4)")
    ap.add_argument("--per-user-layout", type=int, default=6,
                    help="episodes per (user, layout); paper size: --users 2 --layouts 4 "
                         "--per-user-layout 44 = 352")
    ap.add_argument("--mlp-epochs", type=int, default=12)
    ap.add_argument("--gru-epochs", type=int, default=30)
    ap.add_argument("--heading-dropout", type=float, default=0.3,
                    help="GRU: fraction of training sequences seen without the heading inputs")
    ap.add_argument("--out", default=None, help="weights directory (default: the package's models/)")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    mapping = LeapMapping()
    t0 = time.time()
    seqs = dataset.train_set(mapping, a.per_user_layout, seed=a.seed, n_users=a.users,
                             n_layouts=a.layouts)
    users, layouts = dataset.train_seeds(a.users, a.layouts)
    meta = {"seed": a.seed, "train_users": list(users), "train_layouts": list(layouts),
            "per_user_layout": a.per_user_layout, "episodes": len(seqs),
            "mapping": mapping.to_dict()}
    for kind in (("mlp", "gru") if a.model == "both" else (a.model,)):
        t1 = time.time()
        if kind == "mlp":
            m, info = train_mlp(seqs, a.mlp_epochs, a.seed)
        else:
            m, info = train_gru(seqs, a.gru_epochs, a.seed, heading_dropout=a.heading_dropout)
        path = models.save(m, dict(meta, **info, train_s=time.time() - t1), a.out)
        print(f"{kind}: {info} -> {path} ({time.time() - t1:.0f} s)")
    print(f"total {time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
