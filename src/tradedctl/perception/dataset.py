"""Rendered detection data sets: random scenes from the head camera.

Each sample is one :meth:`World.render` of a random scene: a random subset
(1..7) of the catalogue objects placed by ``World.set_scene`` with a
per-sample seed, and in a share of the samples Baxter's arms at random joint
positions (within limits, biased toward the table) so the detector learns
to ignore them. Instance masks, labels and boxes come from the sim's
segmentation (class id per pixel; every object appears at most once).
Scenes are only settled for 0.02 s of sim time (the placements already
stand upright on the table; a full settle costs more than the render).

Storage (never committed; default ``datasets/<name>/``): shards
``shard_00000.npz`` with ``rgb`` (K, h, w, 3) uint8 and ``seg`` (K, h, w)
uint8, rendered by the head camera at 1/``--scale`` resolution (2: 320x240,
the detector's working resolution, which also halves the render cost), plus
``meta.json``. Generation is resumable: existing complete shards are kept.

CLI::

    python -m tradedctl.perception.dataset --out datasets/train --n 3000 --seed 1
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from tradedctl.scene.catalogue import OBJECT_NAMES

SHARD = 100


def random_arm_pose(rng: np.random.Generator) -> dict:
    """Random joint positions for both arms (uniform within joint limits)."""
    from tradedctl.scene import baxter
    q = {}
    for arm in ("left", "right"):
        names = baxter.arm_joint_names(arm)
        lo, hi, _ = baxter.joint_limits(arm)
        vals = rng.uniform(lo, hi)
        q.update(dict(zip(names, vals.tolist())))
    return q


def random_objects(rng: np.random.Generator, min_n: int = 1, max_n: int = 7) -> list:
    n = int(rng.integers(min_n, max_n + 1))
    return [OBJECT_NAMES[i] for i in sorted(rng.choice(len(OBJECT_NAMES), n, replace=False))]


def downscale(rgb: np.ndarray, seg: np.ndarray, scale: int):
    if scale == 1:
        return rgb, seg
    h, w = seg.shape
    h2, w2 = h // scale, w // scale
    r = rgb[:h2 * scale, :w2 * scale].reshape(h2, scale, w2, scale, 3).astype(np.float32)
    r = (r.mean(axis=(1, 3)) + 0.5).astype(np.uint8)
    s = seg[scale // 2::scale, scale // 2::scale][:h2, :w2]
    return r, s


def render_sample(world, rng: np.random.Generator, p_arms: float, seed: int, home: dict | None):
    """One random scene -> (rgb, seg, names) at full resolution."""
    names = random_objects(rng)
    if home is not None:
        world.set_joint_positions(home)
    for _ in range(5):
        try:
            world.set_scene(names, seed=seed, settle=0.02)
            break
        except ValueError:
            names = names[:-1] or [names[0]]
            seed += 7919
    if rng.random() < p_arms:
        world.set_joint_positions(random_arm_pose(rng))
    f = world.render()
    return f.rgb, np.asarray(f.seg), names


def generate(out, n: int, seed: int, p_arms: float = 0.5, scale: int = 2, noise: bool = False,
             progress: bool = True):
    """Render ``n`` samples into shards under ``out`` (resumable)."""
    from tradedctl.scene.camera import CameraModel
    from tradedctl.sim.world import World
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # render straight at the working resolution (the same camera, 1/scale)
    world = World(seed=seed, noise=noise, gui=False, camera=CameraModel().scaled(scale))
    home = world.joint_positions()
    n_shards = (n + SHARD - 1) // SHARD
    bar = tqdm(total=n, desc=f"render {out.name}", disable=not progress)
    for s in range(n_shards):
        path = out / f"shard_{s:05d}.npz"
        k = min(SHARD, n - s * SHARD)
        if path.is_file():
            bar.update(k)
            continue
        rgbs, segs = [], []
        for j in range(k):
            i = s * SHARD + j
            rng = np.random.default_rng([seed, i])
            rgb, seg, _ = render_sample(world, rng, p_arms, seed * 1_000_003 + i, home)
            rgbs.append(rgb)
            segs.append(seg.astype(np.uint8))
            bar.update(1)
        tmp = out / f"shard_{s:05d}.tmp.npz"
        np.savez_compressed(tmp, rgb=np.stack(rgbs), seg=np.stack(segs))
        tmp.replace(path)
    bar.close()
    (out / "meta.json").write_text(json.dumps(
        {"n": n, "seed": seed, "p_arms": p_arms, "scale": scale, "noise": noise,
         "classes": list(OBJECT_NAMES)}, indent=2) + "\n")
    return out


def load_shards(root) -> tuple:
    """All samples of a data set: (rgb (N,h,w,3) uint8, seg (N,h,w) uint8)."""
    files = sorted(Path(root).glob("shard_[0-9]*.npz"))
    files = [f for f in files if ".tmp" not in f.name]
    if not files:
        raise FileNotFoundError(f"no shards in {root}")
    rgb, seg = [], []
    for f in files:
        with np.load(f) as z:
            rgb.append(z["rgb"])
            seg.append(z["seg"])
    return np.concatenate(rgb), np.concatenate(seg)


class DetectionDataset(torch.utils.data.Dataset):
    """Torch data set over arrays (rgb, seg); augmented when ``augment``."""

    def __init__(self, rgb, seg, augment: bool = False, seed: int = 0, min_pixels: int = 6):
        self.rgb, self.seg = rgb, seg
        self.augment = augment
        self.seed = seed
        self.min_pixels = min_pixels
        self.epoch = 0

    def __len__(self):
        return len(self.rgb)

    def __getitem__(self, i):
        from tradedctl.perception.augment import augment as aug, masks_to_target
        from tradedctl.perception.detector import targets_from_seg
        img = torch.from_numpy(self.rgb[i]).permute(2, 0, 1).float() / 255.0
        t = targets_from_seg(self.seg[i], min_pixels=1)
        if self.augment:
            rng = np.random.default_rng([self.seed, self.epoch, i])
            img, t = aug(img, t["masks"], t["labels"], rng, {"min_pixels": self.min_pixels})
        else:
            t = masks_to_target(t["masks"], t["labels"], self.min_pixels)
        return img, t


def collate(batch):
    return tuple(zip(*batch))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="datasets/train")
    ap.add_argument("--n", type=int, default=3000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--p-arms", type=float, default=0.5)
    ap.add_argument("--scale", type=int, default=2)
    ap.add_argument("--noise", action="store_true")
    a = ap.parse_args(argv)
    generate(a.out, a.n, a.seed, a.p_arms, a.scale, a.noise)


if __name__ == "__main__":
    main()
