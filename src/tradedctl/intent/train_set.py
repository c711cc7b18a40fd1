"""Train the per-object ``set`` model on simulated users, calibrate it and choose
its goal rule, all without the test split (CPU, one thread).

    python -m tradedctl.intent.train_set --families a b --seed 0            # -> models/intent_set.{pt,json}
    python -m tradedctl.intent.train_set --families a --out datasets/intent_models/train_a --seed 0
    python -m tradedctl.intent.train_set --families b --hidden 32 --ensemble 3 --out DIR   # 3 seeds, pooled
    python -m tradedctl.intent.train_set --families b --ensemble-from DIR0 DIR1 DIR2 --out DIR  # pool trained ones

Data (:func:`tradedctl.intent.dataset.scene_episodes`): per family, the
``train`` persons (16) in layouts of 2-5 objects (12 layouts each, 4 reaches
per layout), as ``normal`` users and half as many again of each of the
``noisy`` and ``biased`` kinds; every frame labelled with the episode's
target and direction. Epochs, temperatures and the rule's thresholds are
chosen on the ``validation`` persons of the *training* families only; a
model trained on family A never sees family B before it is tested on it.

An ensemble (session 9, :class:`~tradedctl.intent.setmodel.IntentSetEnsemble`): K members
trained on the same data (``--seed``) with init seeds ``--init-seed`` + 0..K-1, pooled, and
then calibrated as one model on the same validation split (``--ensemble K``); or members
trained one by one (``--init-seed``) pooled afterwards (``--ensemble-from``, the same result:
each member's training depends only on the data and its init seed).
"""
from __future__ import annotations

import argparse
import json
import pickle
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from tradedctl import PACKAGE_ROOT
from tradedctl.intent import calibration, dataset, models
from tradedctl.intent.hand import LeapMapping
from tradedctl.intent.setmodel import object_heights

CACHE = PACKAGE_ROOT / "datasets" / "intent_set"
#: The user kinds of a training / validation split and their share of episodes.
KIND_MIX = (("normal", 1.0), ("noisy", 0.5), ("biased", 0.5))


def sequences(family: str, split: str, kind: str, seed: int = 0, n_objects=(2, 3, 4, 5), mapping=None,
              layouts_per_user: int = 12, per_layout: int = 4, n_users=None, cache=True, n_aug: int = 0,
              tempo=(1.0, 1.0)):
    """Set sequences of one (family, split, kind), cached under datasets/intent_set/:
    each episode as it is, then ``n_aug`` perturbed copies of it
    (:mod:`tradedctl.intent.augment`, seeded by ``seed``, the family and the episode;
    ``tempo``: the copies' global speed range, :class:`~tradedctl.intent.augment.AugmentConfig`)."""
    from tradedctl.intent.augment import AugmentConfig
    from tradedctl.intent.setmodel import FEATURES_VERSION
    mapping = mapping or LeapMapping()
    key = f"{family}_{split}_{kind}_s{seed}_n{'-'.join(map(str, np.atleast_1d(n_objects)))}_l{layouts_per_user}" \
          f"_p{per_layout}_u{n_users}_f{FEATURES_VERSION}" + (f"_a{n_aug}" if n_aug else "") \
          + (f"_t{tempo[0]:g}-{tempo[1]:g}" if n_aug and tuple(tempo) != (1.0, 1.0) else "") + ".pkl"
    cfg = AugmentConfig(tempo=tuple(tempo))
    path = CACHE / key
    if cache and path.is_file():
        return pickle.loads(path.read_bytes())
    eps = dataset.scene_episodes(family, kind, split, n_objects, per_layout, layouts_per_user, seed, mapping,
                                 n_users=n_users)
    seqs = []
    for i, e in enumerate(eps):
        seqs.append(dataset.to_set_sequence(e, mapping, family))
        for c in range(n_aug):
            rng = np.random.default_rng([seed, ord(family), USER_KIND_CODE.get(kind, 9), i, c, 77])
            seqs.append(dataset.to_set_sequence(e, mapping, family, rng=rng, augment_cfg=cfg))
    if cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(pickle.dumps(seqs))
    return seqs


USER_KIND_CODE = {"normal": 0, "noisy": 1, "biased": 2}


def thinned(seqs, every: int):
    """Every ``every``-th frame of each sequence (training reads frames, not their order:
    memory for a larger training set)."""
    if every <= 1:
        return seqs
    import dataclasses
    return [dataclasses.replace(s, hand=s.hand[::every].copy(), objects=s.objects[::every].copy(),
                                travel=s.travel[::every].copy(), index=s.index[::every].copy()) for s in seqs]


def split_sequences(families, split, seed=0, layouts_per_user=12, n_aug=0, thin: int = 1, tempo=(1.0, 1.0)):
    out = []
    for fam in families:
        for kind, share in KIND_MIX:
            out += thinned(sequences(fam, split, kind, seed, n_aug=n_aug, tempo=tempo,
                                     layouts_per_user=max(1, int(round(layouts_per_user * share)))), thin)
    return out


def _pad(seqs, stride, n_max, rng, offsets: bool = False):
    """Frames (every ``stride``-th, random phase) of the sequences as padded arrays, and with
    ``offsets`` the objects' grab points per frame (n, n_max, 2, 3) (:func:`setmodel.grab_offsets`;
    only a model with geometry inputs reads them; None otherwise)."""
    from tradedctl.intent.setmodel import AIMS, grab_offsets
    H, O, M, YO, YD, OFF = [], [], [], [], [], []
    for s in seqs:
        rows = np.arange(int(rng.integers(stride)), len(s.hand), stride)
        n = s.objects.shape[1]
        o = np.zeros((len(rows), n_max, s.objects.shape[2]), np.float32)
        o[:, :n] = s.objects[rows]
        m = np.zeros((len(rows), n_max), bool)
        m[:, :n] = True
        if offsets:
            off = np.repeat(AIMS[None], n_max, axis=0)
            off[:n] = grab_offsets(s.names)
            OFF.append(np.broadcast_to(off, (len(rows),) + off.shape))
        H.append(s.hand[rows]); O.append(o); M.append(m)
        YO.append(np.full(len(rows), s.obj)); YD.append(np.full(len(rows), s.direction))
    return (torch.as_tensor(np.concatenate(H)), torch.as_tensor(np.concatenate(O)),
            torch.as_tensor(np.concatenate(M)), torch.as_tensor(np.concatenate(YO)),
            torch.as_tensor(np.concatenate(YD)), np.concatenate(OFF) if offsets else None)


def logits(model, s):
    """Per-frame (object logits (n, N), direction logits (n, 2)) of one sequence."""
    with torch.no_grad():
        lo, ld = model(torch.as_tensor(s.hand), torch.as_tensor(s.objects), offsets=_offsets(model, s))
    return lo.numpy().astype(np.float64), ld.numpy().astype(np.float64)


def _offsets(model, s):
    """The objects' grab points of sequence ``s`` where ``model`` reads geometry inputs (None otherwise)."""
    from tradedctl.intent.setmodel import grab_offsets
    return grab_offsets(s.names) if getattr(model, "geometry_inputs", ()) else None


def frame_accuracy(model, seqs):
    """% of frames from movement onset on with the right object / direction."""
    ro, rd = [], []
    for s in seqs:
        lo, ld = logits(model, s)
        m = s.index >= s.onset
        ro.append(lo[m].argmax(1) == s.obj)
        rd.append(ld[m].argmax(1) == s.direction)
    return 100 * np.concatenate(ro).mean(), 100 * np.concatenate(rd).mean()


def train(seqs, val, epochs=14, seed=0, lr=2e-3, batch=512, stride=4, hidden=64, progress=True, ckpt=None,
          patience=2, object_hand="all", geometry_inputs=(), weight_decay=0.0, dropout=0.0, input_noise=0.0,
          speed_scale=(1.0, 1.0), ckpt_args=None):
    """Adam (AdamW with ``weight_decay``) + cosine schedule; the epoch with the best validation per-frame
    object + direction accuracy (moving part) is kept; training stops after
    ``patience`` epochs without a better one (the persons of the training
    split are learnt by heart after a few passes). ``geometry_inputs``: see
    :class:`~tradedctl.intent.setmodel.IntentSet`, as ``dropout`` and ``input_noise``.
    ``speed_scale`` (lo, hi): each training frame's lagged palm displacements
    (:data:`~tradedctl.intent.setmodel.COL_SPEED`) scaled by a log-uniform factor, as if the
    hand moved that much faster at the same place (session 8b; (1, 1): off, no random number drawn).
    ``ckpt_args``: the command line's recipe, saved in the checkpoint ``ckpt`` so that ``--finish``
    records the recipe the weights were trained with (session 9)."""
    from tradedctl.intent.setmodel import COL_SPEED, IntentSet, goal_geometry, grab_offsets
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    n_max = max(s.objects.shape[1] for s in seqs)
    m = IntentSet(hidden, object_hand, geometry_inputs, dropout, input_noise)
    Hc = np.concatenate([s.hand for s in seqs])
    Oc = np.concatenate([s.objects.reshape(-1, s.objects.shape[2]) for s in seqs])
    o_mean, o_std = Oc.mean(0), Oc.std(0)
    if geometry_inputs:     # the terms' statistics, from every 4th frame
        Gc = np.concatenate([goal_geometry(s.objects[::4], grab_offsets(s.names), geometry_inputs, s.hand[::4])
                             .reshape(-1, len(geometry_inputs)) for s in seqs])
        o_mean, o_std = np.concatenate([o_mean, Gc.mean(0)]), np.concatenate([o_std, Gc.std(0)])
        del Gc
    m.set_normalisation(Hc.mean(0), Hc.std(0), o_mean, o_std)
    del Hc, Oc
    opt = torch.optim.AdamW(m.parameters(), lr=lr, weight_decay=weight_decay) if weight_decay > 0 \
        else torch.optim.Adam(m.parameters(), lr=lr)
    scaling = tuple(speed_scale) != (1.0, 1.0)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, epochs)
    ce = nn.CrossEntropyLoss()
    best, best_state, hist, since = -1.0, None, [], 0
    for ep in range(epochs):
        m.train()
        H, O, M, YO, YD, OFF = _pad(seqs, stride, n_max, rng, offsets=bool(geometry_inputs))
        perm = torch.as_tensor(rng.permutation(len(H)))
        tot = 0.0
        for i in tqdm(range(0, len(H), batch), desc=f"set epoch {ep}", disable=not progress, leave=False):
            b = perm[i:i + batch]
            hb = H[b]
            if scaling:
                f = np.exp(rng.uniform(np.log(speed_scale[0]), np.log(speed_scale[1]), len(b)))
                hb = hb.clone()
                hb[:, COL_SPEED] *= torch.as_tensor(f, dtype=hb.dtype)[:, None]
            lo, ld = m(hb, O[b], M[b], None if OFF is None else OFF[b.numpy()])
            loss = ce(lo, YO[b]) + ce(ld, YD[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
            tot += float(loss.detach()) * len(b)
        sched.step()
        m.eval()
        acc = frame_accuracy(m, val)
        hist.append({"epoch": ep, "loss": tot / len(H), "val_object": acc[0], "val_direction": acc[1]})
        print(f"epoch {ep}: loss {tot / len(H):.4f}, validation object {acc[0]:.1f} %, direction {acc[1]:.1f} %",
              flush=True)
        if sum(acc) > best:
            best, best_state, since = sum(acc), {k: v.clone() for k, v in m.state_dict().items()}, 0
        else:
            since += 1
        if ckpt:
            torch.save({"state": m.state_dict(), "best": best_state, "hist": hist, "args": ckpt_args}, ckpt)
        if since >= patience:
            break
    m.load_state_dict(best_state)
    m.eval()
    return m, {"epochs": epochs, "history": hist, "best_epoch": int(np.argmax([h["val_object"] + h["val_direction"]
                                                                             for h in hist]))}


def calibrate(model, val, every: int = 4, geometry: bool = True, terms=None):
    """Temperatures of both heads (fitted on every ``every``-th frame: neighbouring
    frames carry the same information), with ``geometry`` the mixing of the object logits
    with the goal geometry (:func:`calibration.fit_geometry`, on every ``every``-th frame of
    the moving part), and the calibrated rule's thresholds, on ``val``."""
    from tradedctl.intent import setmodel
    terms = tuple(terms or setmodel.GEOMETRY_TERMS)
    L = [logits(model, s) for s in val]
    T_o = calibration.fit_temperature([l[0][::every] for l in L], [np.full(len(s.hand[::every]), s.obj) for s in val])
    T_d = calibration.fit_temperature([l[1][::every] for l in L],
                                      [np.full(len(s.hand[::every]), s.direction) for s in val])
    geo = None
    # each sequence's reach state, once, where the terms read it (setmodel.REACH_TERMS)
    R = [setmodel.reach_state(s.hand) for s in val] if geometry and set(terms) & set(setmodel.REACH_TERMS) \
        else [None] * len(val)
    if geometry:
        moving = [np.nonzero(s.index >= s.onset)[0][::every] for s in val]
        a, w = calibration.fit_geometry([l[0][r] for l, r in zip(L, moving)],
                                        [setmodel.goal_geometry(s.objects[r], setmodel.grab_offsets(s.names),
                                                                terms, s.hand[r], None if R_ is None else R_[r])
                                         for s, r, R_ in zip(val, moving, R)],
                                        [np.full(len(r), s.obj) for s, r in zip(val, moving)], 1.0 / T_o)
        geo = {"terms": list(terms), "net_scale": a, "weights": w}
    items = [(calibration.softmax(setmodel.object_logits(lo, s.objects, T_o, geo, setmodel.grab_offsets(s.names),
                                                         s.hand, R_)),
              calibration.softmax(ld, T_d), s.travel, s.obj, s.direction, s.index, s.n_frames, s.hand, s.objects,
              object_heights(s.names), lo.argmax(1) if geo else None) for (lo, ld), s, R_ in zip(L, val, R)]
    rule, right, decided, frac = calibration.choose_rule(items)
    out = {"temperature_object": T_o, "temperature_direction": T_d, "rule": rule,
           "validation_both_right": right, "validation_decided": decided, "validation_decision_fraction": frac}
    if geo:
        out["geometry"] = geo
    return out


def _pooled(dirs, families, seed, pool):
    """(ensemble, info, training episodes) of the trained set models in ``dirs``: each must have
    been trained on ``families`` with data seed ``seed`` (so that the validation split the
    ensemble is calibrated on is one none of them trained on)."""
    from tradedctl.intent.setmodel import IntentSet, IntentSetEnsemble
    members, infos, n_train, recipe = [], [], set(), None
    for d in dirs:
        m, meta = models.load("set", d)
        if not isinstance(m, IntentSet):
            raise SystemExit(f"{d}: an ensemble's members must be single set models")
        if sorted(meta.get("families", [])) != sorted(families) or int(meta.get("seed", -1)) != seed:
            raise SystemExit(f"{d}: trained on families {meta.get('families')} with data seed {meta.get('seed')}, "
                             f"not {families} / {seed}")
        members.append(m)
        n_train.add(meta.get("episodes"))
        r = {k: meta.get(k) for k in RECIPE_KEYS}
        if recipe is not None and r != recipe:
            raise SystemExit(f"{d}: recipe {r} differs from the first member's {recipe}")
        recipe = r
        infos.append({"from": str(d), "init_seed": meta.get("init_seed", meta.get("seed")),
                      "lr": meta.get("lr"), "dropout": meta.get("dropout"), "best_epoch": meta.get("best_epoch"),
                      "history": meta.get("history")})
    ens = IntentSetEnsemble(members, pool).eval()
    return ens, {"ensemble": {"init_seeds": [i["init_seed"] for i in infos], "members_info": infos}, **recipe}, \
        n_train.pop() if len(n_train) == 1 else sorted(n_train, key=str)


#: The command-line settings a checkpoint records, so that ``--finish`` writes the recipe the
#: weights were trained with (session 9: session 2's cross-family models were trained with
#: ``--epochs 5 --stride 8`` and finished with ``--finish``, whose metadata recorded the
#: defaults, ``stride`` 4; today's code with ``--stride 8 --epochs 5`` gives their weights
#: bit for bit).
CKPT_ARGS = ("epochs", "hidden", "stride", "thin", "patience", "layouts_per_user", "augment", "augment_tempo",
             "augment_validation", "lr", "weight_decay", "dropout", "input_noise", "speed_scale", "object_hand",
             "geometry_inputs")
#: The training settings an ensemble's members must share (``--ensemble-from``).
RECIPE_KEYS = ("epochs", "augment", "augment_tempo", "augment_validation", "stride", "thin", "lr", "weight_decay",
               "dropout", "input_noise", "speed_scale")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--families", nargs="+", default=["a", "b"], choices=("a", "b", "c"),
                    help="c (session 10): family B's motion model with persons of the wider draw "
                         "(users_b.PersonB.draw_wide; their own persons per split), trained beside b; for such "
                         "a model family c is no longer held out (family d is, intent.families)")
    ap.add_argument("--seed", type=int, default=0, help="the data's seed (episodes, augmentation) and, unless "
                    "--init-seed is given, the network's")
    ap.add_argument("--init-seed", type=int, default=None, help="the network's seed (initial weights, frame phase "
                    "and order; default: --seed), so that models of different seeds see the same data (session 9)")
    ap.add_argument("--epochs", type=int, default=14)
    ap.add_argument("--hidden", type=int, default=64)
    ap.add_argument("--stride", type=int, default=4, help="train on every n-th frame (random phase per epoch)")
    ap.add_argument("--thin", type=int, default=1, help="keep every n-th training frame in memory (--stride "
                                                         "counts frames of the episode, a multiple of it)")
    ap.add_argument("--object-hand", default="all", choices=("all", "transport", "no_speed"),
                    help="hand features the object scorer reads (setmodel.IntentSet; 'transport': tried in "
                         "session 3, not better; 'no_speed': session 8b)")
    ap.add_argument("--geometry-inputs", nargs="*", default=[], help="goal-geometry terms appended to each "
                    "object's features (setmodel.IntentSet; session 8)")
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--weight-decay", type=float, default=0.0, help="AdamW's decoupled weight decay (0: Adam)")
    ap.add_argument("--dropout", type=float, default=0.0, help="training dropout (setmodel.IntentSet; session 8b)")
    ap.add_argument("--input-noise", type=float, default=0.0, help="training Gaussian noise on the normalised "
                    "features (setmodel.IntentSet; session 8b)")
    ap.add_argument("--speed-scale", nargs=2, type=float, default=[1.0, 1.0], metavar=("LO", "HI"),
                    help="training factor range of the lagged palm displacements (train(); 1 1: off; session 8b)")
    ap.add_argument("--layouts-per-user", type=int, default=12)
    ap.add_argument("--patience", type=int, default=2, help="stop after this many epochs without a better "
                                                             "validation score")
    ap.add_argument("--augment", type=int, default=2, help="perturbed copies of each training episode "
                                                          "(tradedctl.intent.augment)")
    ap.add_argument("--augment-tempo", nargs=2, type=float, default=[1.0, 1.0], metavar=("LO", "HI"),
                    help="the training copies' global reach speed factor range (augment.AugmentConfig.tempo; "
                         "1 1: off; session 8). The validation copies keep the default")
    ap.add_argument("--augment-validation", type=int, default=1, help="perturbed copies of each validation "
                                                                      "episode (epochs, temperatures, rule)")
    ap.add_argument("--calibrate-every", type=int, default=1, help="calibrate on every n-th validation "
                                                                   "episode (time)")
    ap.add_argument("--recalibrate", action="store_true", help="only refit the temperatures and the rule of the "
                                                               "model in --out")
    ap.add_argument("--finish", action="store_true", help="calibrate and save the best state of the checkpoint "
                                                          "in --out (an interrupted run)")
    ap.add_argument("--ensemble", type=int, default=1, help="train this many members with init seeds "
                    "init-seed, init-seed + 1, ... on the same data and save them, pooled, as one model "
                    "(setmodel.IntentSetEnsemble; session 9); 1: one model")
    ap.add_argument("--ensemble-from", nargs="+", default=None, metavar="DIR", help="pool these trained set "
                    "models (the same families, data seed and architecture) into one ensemble and calibrate it; "
                    "no training")
    ap.add_argument("--pool", default="logit", choices=("logit", "prob"), help="how an ensemble pools its "
                    "members (setmodel.POOLS)")
    ap.add_argument("--out", default=None, help="weights directory (default: the package's models/)")
    ap.add_argument("--no-geometry", action="store_true", help="calibrate without the goal geometry "
                                                               "(setmodel.GEOMETRY_TERMS)")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    t0 = time.time()
    if a.stride % a.thin:
        ap.error("--stride must be a multiple of --thin")
    init_seed = a.seed if a.init_seed is None else a.init_seed
    if a.ensemble < 1:
        ap.error("--ensemble must be at least 1")
    tr = [] if a.recalibrate or a.finish or a.ensemble_from else \
        split_sequences(a.families, "train", a.seed, a.layouts_per_user, a.augment, a.thin, tuple(a.augment_tempo))
    val = split_sequences(a.families, "validation", a.seed, 4, a.augment_validation)
    cal_val = val[::a.calibrate_every]
    print(f"data: {len(tr)} training, {len(val)} validation episodes ({time.time() - t0:.0f} s)", flush=True)
    out = Path(a.out) if a.out else models.MODEL_DIR
    out.mkdir(parents=True, exist_ok=True)
    if a.recalibrate:
        m, meta = models.load("set", out)
        cal = calibrate(m, cal_val, geometry=not a.no_geometry)
        meta.pop("geometry", None)
        meta.update(cal)
        models.save(m, meta, out)
        print(f"recalibrated {out}: " + json.dumps(cal, default=float))
        return
    if a.finish:
        from tradedctl.intent.setmodel import IntentSet
        ck = torch.load(out / "intent_set.ckpt", weights_only=False)
        args = dict(ck.get("args") or {})     # the training run's recipe (session 9; older checkpoints: none)
        init_seed = args.pop("init_seed", init_seed)
        vars(a).update(args)
        m = IntentSet(a.hidden, a.object_hand, tuple(a.geometry_inputs))
        m.load_state_dict(ck["best"])
        m.eval()
        hist = ck["hist"]
        info = {"epochs": len(hist), "history": hist, "stopped": "interrupted; best state kept" + (
                    "" if args else "; recipe from the --finish command line, not the checkpoint"),
                "best_epoch": int(np.argmax([h["val_object"] + h["val_direction"] for h in hist]))}
    elif a.ensemble_from:
        m, info, n_train = _pooled(a.ensemble_from, a.families, a.seed, a.pool)
    else:
        recipe = {k: getattr(a, k) for k in CKPT_ARGS}
        runs = [train(tr, val, a.epochs, init_seed + i, stride=a.stride // a.thin, hidden=a.hidden,
                      ckpt=out / "intent_set.ckpt", ckpt_args=dict(recipe, init_seed=init_seed + i),
                      patience=a.patience, object_hand=a.object_hand,
                      geometry_inputs=tuple(a.geometry_inputs), lr=a.lr, weight_decay=a.weight_decay,
                      dropout=a.dropout, input_noise=a.input_noise, speed_scale=tuple(a.speed_scale))
                for i in range(a.ensemble)]
        if a.ensemble == 1:
            m, info = runs[0]
        else:
            from tradedctl.intent.setmodel import IntentSetEnsemble
            m = IntentSetEnsemble([r[0] for r in runs], a.pool).eval()
            info = {"epochs": a.epochs, "ensemble": {"init_seeds": [init_seed + i for i in range(a.ensemble)],
                                                     "members_info": [r[1] for r in runs]}}
    if a.ensemble_from:
        init_seed = None
    cal = calibrate(m, cal_val, geometry=not a.no_geometry)
    print(f"calibration: {cal}", flush=True)
    meta = {"seed": a.seed, "init_seed": init_seed, "families": a.families, "kinds": [k for k, _ in KIND_MIX],
            "episodes": n_train if a.ensemble_from else len(tr),
            "validation_episodes": len(val), "splits": dataset.SPLITS, "n_objects": [2, 3, 4, 5],
            "augment": a.augment, "augment_tempo": list(a.augment_tempo), "augment_validation": a.augment_validation,
            "stride": a.stride, "thin": a.thin, "lr": a.lr, "weight_decay": a.weight_decay, "dropout": a.dropout,
            "input_noise": a.input_noise, "speed_scale": list(a.speed_scale),
            "calibrate_every": a.calibrate_every,
            "mapping": LeapMapping().to_dict(), **info, **cal, "train_s": time.time() - t0}
    if a.ensemble_from:     # the members' own recipe, not this command line's (it trained nothing)
        meta.update({k: v for k, v in info.items() if k in RECIPE_KEYS})
    path = models.save(m, meta, out)
    (out / "intent_set.ckpt").unlink(missing_ok=True)
    print(f"set: -> {path} ({time.time() - t0:.0f} s)\n" + json.dumps({k: meta[k] for k in cal}, default=float))


if __name__ == "__main__":
    main()
