"""Validation figures of trained ``set`` intent models, on validation persons only (never
the test persons 2101-2106): the figures every choice of the cross-family work is made on
(session 10; until session 9 these were scratch scripts, lost with each machine).

    python -m tradedctl.experiments.intent_validation --models b=datasets/intent_models/eh32d4_b_s10 \\
        --families b --extra a

Per model, family and user kind: the object NLL over the moving part (the calibrated
probabilities, goal geometry mixed in, as the node publishes them), the per-frame object and
direction accuracy over the moving part, and the calibrated rule's decided and both-right
shares (:func:`tradedctl.experiments.intent_families.score`, the test benchmark's own
scoring). Two sets of persons:

* ``--families``: the ``validation`` persons of the split (user seeds 3101-3106, 2-5 objects,
  the episodes as they are, not their perturbed copies: 96 / 48 / 48 reaches Normal / Noisy /
  Biased), the persons a model's epochs, temperatures and rule thresholds are chosen on. A
  choice is made on the *training* family's rows only.
* ``--extra``: the ``validation_extra`` persons (:data:`tradedctl.intent.dataset.SPLITS`,
  3 objects, as the test table's per-kind rows), to report the other family beside a choice;
  they decide nothing.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import torch

from tradedctl.intent import models
from tradedctl.intent.users import USER_KINDS

COLS = ("nll", "frame_object", "frame_direction", "decided", "both")


def validation_sequences(family: str, kind: str, seed: int = 0):
    """The split's validation episodes of (family, kind) as they are (no perturbed copies), from
    the cache :func:`tradedctl.intent.train_set.split_sequences` fills (its layouts per kind)."""
    from tradedctl.intent.train_set import KIND_MIX, sequences
    share = dict(KIND_MIX)[kind]
    return sequences(family, "validation", kind, seed, layouts_per_user=max(1, int(round(4 * share))), n_aug=1)[::2]


def extra_sequences(family: str, kind: str, seed: int = 0, n_users=None, layouts_per_user: int = 4):
    """Episodes of the ``validation_extra`` persons, 3 objects."""
    from tradedctl.intent.train_set import sequences
    return sequences(family, "validation_extra", kind, seed, n_objects=3, layouts_per_user=layouts_per_user,
                     n_users=n_users)


def evaluate(model, meta, seqs) -> dict:
    from tradedctl.experiments.intent_families import score
    row, _ = score(model, meta, seqs, "calibrated")      # its nll: over the moving part, calibrated
    return {k: row[k] for k in COLS + ("episodes",)}


def main(argv=None):
    ap = argparse.ArgumentParser(description="validation figures of set intent models (no test persons)")
    ap.add_argument("--models", nargs="+", required=True, help="NAME=DIR")
    ap.add_argument("--families", nargs="*", default=["a", "b"], help="families of the validation persons")
    ap.add_argument("--extra", nargs="*", default=[], help="families of the validation_extra persons (beside)")
    ap.add_argument("--extra-users", type=int, default=None, help="validation_extra persons (default: all)")
    ap.add_argument("--kinds", nargs="+", default=list(USER_KINDS))
    ap.add_argument("--seed", type=int, default=0, help="the episodes' seed (the training data seed)")
    ap.add_argument("--out", default=None, help="CSV path")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    loaded = {}
    for spec in a.models:
        name, d = spec.split("=", 1)
        loaded[name] = models.load("set", d)
    rows = []
    print(f"{'model':<14}{'persons':<20}{'kind':<8}" + "".join(f"{c:>15}" for c in COLS) + f"{'n':>6}")
    for where, fams, get in (("validation", a.families, lambda f, k: validation_sequences(f, k, a.seed)),
                             ("validation_extra", a.extra,
                              lambda f, k: extra_sequences(f, k, a.seed, a.extra_users))):
        for fam in fams:
            for kind in a.kinds:
                seqs = get(fam, kind)
                for name, (m, meta) in loaded.items():
                    r = evaluate(m, meta, seqs)
                    rows.append((name, where, fam, kind, r))
                    print(f"{name:<14}{where + ' ' + fam:<20}{kind:<8}" + f"{r['nll']:>15.4f}"
                          + "".join(f"{r[c]:>15.2f}" for c in COLS[1:]) + f"{r['episodes']:>6d}", flush=True)
    if a.out:
        p = Path(a.out)
        p.parent.mkdir(parents=True, exist_ok=True)
        with open(p, "w") as f:
            f.write("model,persons,family,kind," + ",".join(COLS) + ",episodes\n")
            for name, where, fam, kind, r in rows:
                f.write(f"{name},{where},{fam},{kind}," + ",".join(f"{r[c]:.4f}" for c in COLS)
                        + f",{r['episodes']}\n")
    print("RESULT " + " ".join(f"{n}_{w}_{f}_{k}_{c}={r[c]:.4f}" for n, w, f, k, r in rows for c in COLS))


if __name__ == "__main__":
    main()
