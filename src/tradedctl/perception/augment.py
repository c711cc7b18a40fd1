"""Training-time image augmentations of the paper: flipping, affine
transformation, contrast, blur/sharpen and colour changes.

Built on ``torchvision.transforms.v2.functional`` so that the image and its
instance masks go through the same geometric transform; boxes are then
recomputed from the transformed masks and instances that (almost) left the
image are dropped. Seeded: every call takes a ``numpy.random.Generator``.
Colour changes keep the global hue shift small (the object colours are
randomised where they are rendered, ``perception.dataset``, which keeps a
hue band out of training; a large hue shift here would leak into it).

Added for the colour-randomised training (issue 17): per-object noise
textures (a smooth random field at a random scale multiplies the object's
pixels, before the geometric transform so it moves with the object), a
per-channel light-colour gain and gamma. Images may carry the three depth
feature channels of ``detector.depth_features`` after RGB: geometric
transforms apply to all channels (a horizontal flip negates the normal's x
channel), colour changes to RGB only.
"""
from __future__ import annotations

import numpy as np
import torch
from torchvision.transforms import InterpolationMode
from torchvision.transforms.v2 import functional as F

DEFAULT = {
    "p_flip": 0.5,
    "p_affine": 0.7, "max_rotate_deg": 10.0, "max_translate": 0.06, "scale": (0.85, 1.2),
    "max_shear_deg": 5.0,
    "p_contrast": 0.5, "contrast": (0.7, 1.3),
    "p_blur": 0.25, "p_sharpen": 0.25,
    "p_colour": 0.6, "brightness": (0.75, 1.25), "saturation": (0.7, 1.3), "max_hue": 0.02,
    "p_texture": 0.0, "texture_amp": (0.15, 0.6),
    "p_gain": 0.0, "gain": (0.85, 1.15), "gamma": (0.7, 1.4),
    "min_pixels": 6,
}
#: The colour-randomised training's settings (train_detector --dr).
DR = {"p_texture": 0.5, "p_gain": 0.5, "saturation": (0.6, 1.3)}


def noise_field(h: int, w: int, rng: np.random.Generator) -> torch.Tensor:
    """(h, w) smooth random field in about [-1, 1]: random values on a coarse grid (3-40 cells
    across), bilinearly upsampled; sometimes two scales summed."""
    out = torch.zeros(h, w)
    for _ in range(1 + int(rng.random() < 0.5)):
        cells = int(rng.integers(3, 41))
        gh, gw = max(2, cells * h // w), cells
        g = torch.from_numpy(rng.uniform(-1.0, 1.0, (1, 1, gh, gw)).astype(np.float32))
        out += torch.nn.functional.interpolate(g, size=(h, w), mode="bilinear", align_corners=False)[0, 0]
    return out.clamp(-1.0, 1.0)


def paint_textures(img: torch.Tensor, masks: torch.Tensor, rng: np.random.Generator, p: dict) -> torch.Tensor:
    """Multiply each object's RGB (with probability ``p_texture``) by 1 + a * noise."""
    img = img.clone()
    h, w = img.shape[-2:]
    for i in range(masks.shape[0]):
        if rng.random() >= p["p_texture"]:
            continue
        m = masks[i].bool()
        if not m.any():
            continue
        a = float(rng.uniform(*p["texture_amp"]))
        f = 1.0 + a * noise_field(h, w, rng)
        if rng.random() < 0.3:   # per-channel textures: colour blotches, not only light and dark
            f = torch.stack([f, 1.0 + a * noise_field(h, w, rng), 1.0 + a * noise_field(h, w, rng)])
        img[:3] = torch.where(m, img[:3] * f, img[:3])
    return img


def augment(image: torch.Tensor, masks: torch.Tensor, labels: torch.Tensor,
            rng: np.random.Generator, params: dict | None = None):
    """Augment one sample.

    image: (3, H, W) float in [0, 1]; masks: (N, H, W) uint8; labels: (N,).
    Returns (image, target dict with boxes/labels/masks)."""
    p = dict(DEFAULT, **(params or {}))
    img = image
    m = masks
    if p["p_texture"] > 0:
        img = paint_textures(img, m, rng, p)
    if rng.random() < p["p_flip"]:
        img = F.horizontal_flip(img)
        m = F.horizontal_flip(m)
        if img.shape[0] > 3:
            img = img.clone()
            img[4] = -img[4]     # the normal's x component
    if rng.random() < p["p_affine"]:
        h, w = img.shape[-2:]
        angle = float(rng.uniform(-p["max_rotate_deg"], p["max_rotate_deg"]))
        tx = int(round(rng.uniform(-p["max_translate"], p["max_translate"]) * w))
        ty = int(round(rng.uniform(-p["max_translate"], p["max_translate"]) * h))
        sc = float(rng.uniform(*p["scale"]))
        sh = float(rng.uniform(-p["max_shear_deg"], p["max_shear_deg"]))
        img = F.affine(img, angle=angle, translate=[tx, ty], scale=sc, shear=[sh, 0.0],
                       interpolation=InterpolationMode.BILINEAR)
        if m.shape[0]:
            m = F.affine(m, angle=angle, translate=[tx, ty], scale=sc, shear=[sh, 0.0],
                         interpolation=InterpolationMode.NEAREST)
    extra = img[3:]
    img = img[:3]
    if rng.random() < p["p_contrast"]:
        img = F.adjust_contrast(img, float(rng.uniform(*p["contrast"])))
    r = rng.random()
    if r < p["p_blur"]:
        sigma = float(rng.uniform(0.3, 1.2))
        img = F.gaussian_blur(img, kernel_size=[5, 5], sigma=[sigma, sigma])
    elif r < p["p_blur"] + p["p_sharpen"]:
        img = F.adjust_sharpness(img, float(rng.uniform(1.5, 3.0)))
    if rng.random() < p["p_colour"]:
        img = F.adjust_brightness(img, float(rng.uniform(*p["brightness"])))
        img = F.adjust_saturation(img, float(rng.uniform(*p["saturation"])))
        if p["max_hue"] > 0:
            img = F.adjust_hue(img, float(rng.uniform(-p["max_hue"], p["max_hue"])))
    if rng.random() < p["p_gain"]:   # light colour and camera response
        g = torch.tensor(rng.uniform(*p["gain"], 3), dtype=img.dtype)[:, None, None]
        img = (img.clamp(0.0, 1.0) ** float(rng.uniform(*p["gamma"]))) * g
    img = img.clamp(0.0, 1.0)
    if extra.shape[0]:
        img = torch.cat([img, extra])
    return img, masks_to_target(m, labels, p["min_pixels"])


def masks_to_target(masks: torch.Tensor, labels: torch.Tensor, min_pixels: int = 1) -> dict:
    """Target dict with boxes recomputed from masks; tiny instances dropped."""
    keep, boxes = [], []
    for i in range(masks.shape[0]):
        ys, xs = torch.nonzero(masks[i], as_tuple=True)
        if ys.numel() < min_pixels:
            continue
        keep.append(i)
        boxes.append([xs.min().item(), ys.min().item(), xs.max().item() + 1, ys.max().item() + 1])
    h, w = masks.shape[-2:]
    idx = torch.tensor(keep, dtype=torch.long)
    return {
        "boxes": torch.tensor(boxes, dtype=torch.float32).reshape(-1, 4),
        "labels": labels[idx] if len(keep) else torch.zeros(0, dtype=torch.int64),
        "masks": masks[idx] if len(keep) else torch.zeros((0, h, w), dtype=torch.uint8),
    }
