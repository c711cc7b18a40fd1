"""Training-time image augmentations of the paper: flipping, affine
transformation, contrast, blur/sharpen and colour changes.

Built on ``torchvision.transforms.v2.functional`` so that the image and its
instance masks go through the same geometric transform; boxes are then
recomputed from the transformed masks and instances that (almost) left the
image are dropped. Seeded: every call takes a ``numpy.random.Generator``.
Colour changes keep the hue shift small — the objects' colours are what
tells them apart.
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
    "min_pixels": 6,
}


def augment(image: torch.Tensor, masks: torch.Tensor, labels: torch.Tensor,
            rng: np.random.Generator, params: dict | None = None):
    """Augment one sample.

    image: (3, H, W) float in [0, 1]; masks: (N, H, W) uint8; labels: (N,).
    Returns (image, target dict with boxes/labels/masks)."""
    p = dict(DEFAULT, **(params or {}))
    img = image
    m = masks
    if rng.random() < p["p_flip"]:
        img = F.horizontal_flip(img)
        m = F.horizontal_flip(m)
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
    img = img.clamp(0.0, 1.0)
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
