"""The object detector: torchvision's Mask R-CNN with a small backbone.

Model: :class:`torchvision.models.detection.MaskRCNN` (its RPN, RoIAlign,
box and mask heads, losses and post-processing, unchanged) on top of a
*small* backbone defined here, ``TinyBackbone``: five stride-2 stages of
3x3 conv + BatchNorm + ReLU with 16/32/48/64/96 channels (0.25 M
parameters; 0.42 M with the FPN, 1.4 M for the whole model, 2.9 MB as
fp16), joined by torchvision's ``BackboneWithFPN`` (64 channels, four
levels at strides 4/8/16/32 plus the max-pool level).

Why this backbone and not ResNet-50 or MobileNetV3: the detector is trained
*from scratch* (no pretrained weights may be downloaded) on two CPU cores
shared by five people, in well under an hour. A ResNet-50-FPN needs hours
per epoch on that budget and MobileNetV3-Large-FPN (~3 M backbone params,
stride-32 output only) still learns slowly from scratch and loses the
small objects (a 3 cm lego toy is ~8 px at the working resolution). The
seven objects are rigid, untextured and have distinct colours, so a few
hundred thousand parameters of low-level colour/shape features suffice, and
a stride-4 FPN level keeps the small objects. The heads are slimmed to
match (box MLP 256, mask head 2x64 channels, few RoIs), and the working
resolution is 320x240 (``min_size=240``): images of any size are resized by
MaskRCNN's transform and the masks come back at the input size.

Labels are the catalogue class ids 1..7 (0 = background).

RGB-D input (``config["in_channels"] == 6``, issue 17: know the objects by
their shape, not their paint): the image gets three channels computed from
the depth image by :func:`depth_features` — the local relief (depth minus
its Gaussian-smoothed surroundings, +-5 cm -> +-1) and the x / y components
of the surface normal in the camera frame (from the gradient of the
smoothed depth). They are defined at a fixed angular scale (kernels scale
with the image width), so full- and half-resolution frames give the same
features; pixels without depth are 0. A 3-channel model (the first
weights) still loads and runs on RGB alone.
"""
from __future__ import annotations

import json
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torchvision.models.detection import MaskRCNN
from torchvision.models.detection.anchor_utils import AnchorGenerator
from torchvision.models.detection.backbone_utils import BackboneWithFPN
from torchvision.models.detection.faster_rcnn import FastRCNNPredictor, TwoMLPHead
from torchvision.models.detection.mask_rcnn import MaskRCNNHeads, MaskRCNNPredictor
from torchvision.models.detection.rpn import RPNHead
from torchvision.ops import MultiScaleRoIAlign

from tradedctl import PACKAGE_ROOT
from tradedctl.scene.catalogue import OBJECT_NAMES, name_of_class

NUM_CLASSES = len(OBJECT_NAMES) + 1
#: The RGB-D, colour-randomised weights of issue 17: the default (with the initializer's shape
#: labels they name repainted objects right; see the README's detection figures).
RGBD_WEIGHTS = PACKAGE_ROOT / "models" / "maskrcnn_rgbd.pt"
DEFAULT_WEIGHTS = RGBD_WEIGHTS
#: The first weights: RGB only, catalogue colours (they name objects by their paint).
RGB_WEIGHTS = PACKAGE_ROOT / "models" / "maskrcnn_tiny.pt"

DEFAULT_CONFIG = {
    "channels": [16, 32, 48, 64, 96],
    "fpn_channels": 64,
    "min_size": 240,
    "max_size": 320,
    "anchor_sizes": [8, 16, 32, 64, 128],
    "in_channels": 3,
}
#: Normalisation of the input channels (ImageNet's for RGB, as torchvision's default; the depth
#: features are already in [-1, 1]).
IMAGE_MEAN = [0.485, 0.456, 0.406, 0.0, 0.0, 0.0]
IMAGE_STD = [0.229, 0.224, 0.225, 0.5, 0.5, 0.5]
#: depth_features scales, in pixels of a 320-wide image
RELIEF_SIGMA = 8.0
NORMAL_SIGMA = 1.5
RELIEF_RANGE = 0.05
FX_PER_WIDTH = 525.0 / 640.0


def depth_features(depth) -> np.ndarray:
    """(3, H, W) float32 shape channels of a depth image (metres, NaN = none): relief, nx, ny
    (see the module doc)."""
    from scipy.ndimage import gaussian_filter
    d = np.asarray(depth, dtype=np.float32)
    h, w = d.shape
    k = w / 320.0
    ok = np.isfinite(d) & (d > 0)
    if not ok.any():
        return np.zeros((3, h, w), np.float32)
    d0 = np.where(ok, d, 0.0).astype(np.float32)
    wt = ok.astype(np.float32)

    def smooth(sigma):   # normalised convolution: holes do not drag the surface toward 0
        num = gaussian_filter(d0, sigma * k, mode="nearest")
        den = gaussian_filter(wt, sigma * k, mode="nearest")
        return num / np.maximum(den, 1e-6)
    ds = smooth(NORMAL_SIGMA)
    relief = np.clip((d0 - smooth(RELIEF_SIGMA)) / RELIEF_RANGE, -1.0, 1.0)
    fx = FX_PER_WIDTH * w
    gy, gx = np.gradient(ds)
    z = np.maximum(ds, 1e-3)
    dzdx = gx * fx / z      # metric slope: one pixel is z / fx metres
    dzdy = gy * fx / z
    nrm = np.sqrt(dzdx ** 2 + dzdy ** 2 + 1.0)
    out = np.stack([relief, -dzdx / nrm, -dzdy / nrm]).astype(np.float32)
    out[:, ~ok] = 0.0
    return out


def _stage(cin, cout, blocks=2):
    layers = [nn.Conv2d(cin, cout, 3, 2, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True)]
    for _ in range(blocks - 1):
        layers += [nn.Conv2d(cout, cout, 3, 1, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True)]
    return nn.Sequential(*layers)


class TinyBackbone(nn.Module):
    """Five stride-2 conv stages; ``s1``..``s4`` are strides 4..32."""

    def __init__(self, channels=(16, 32, 48, 64, 96), in_channels: int = 3):
        super().__init__()
        c = list(channels)
        self.stem = _stage(in_channels, c[0], 1)
        self.s1 = _stage(c[0], c[1])
        self.s2 = _stage(c[1], c[2])
        self.s3 = _stage(c[2], c[3])
        self.s4 = _stage(c[3], c[4])

    def forward(self, x):
        x = self.stem(x)
        x = self.s1(x)
        x = self.s2(x)
        x = self.s3(x)
        return self.s4(x)


def build_model(config: dict | None = None) -> MaskRCNN:
    """An untrained Mask R-CNN with the small backbone (see module doc)."""
    cfg = dict(DEFAULT_CONFIG, **(config or {}))
    ch = cfg["channels"]
    fpn = cfg["fpn_channels"]
    cin = int(cfg.get("in_channels", 3))
    if cin not in (3, 6):
        raise ValueError(f"in_channels must be 3 (RGB) or 6 (RGB + depth features), got {cin}")
    body = TinyBackbone(ch, cin)
    backbone = BackboneWithFPN(body, {"s1": "0", "s2": "1", "s3": "2", "s4": "3"},
                               in_channels_list=ch[1:], out_channels=fpn)
    anchors = AnchorGenerator(tuple((s,) for s in cfg["anchor_sizes"]),
                              ((0.5, 1.0, 2.0),) * len(cfg["anchor_sizes"]))
    levels = ["0", "1", "2", "3"]
    model = MaskRCNN(
        backbone, num_classes=None,
        min_size=cfg["min_size"], max_size=cfg["max_size"],
        image_mean=IMAGE_MEAN[:cin], image_std=IMAGE_STD[:cin],
        rpn_anchor_generator=anchors, rpn_head=RPNHead(fpn, 3),
        rpn_pre_nms_top_n_train=600, rpn_post_nms_top_n_train=200,
        rpn_pre_nms_top_n_test=300, rpn_post_nms_top_n_test=100,
        rpn_batch_size_per_image=128,
        box_roi_pool=MultiScaleRoIAlign(levels, 7, 2),
        box_head=TwoMLPHead(fpn * 7 * 7, 256),
        box_predictor=FastRCNNPredictor(256, NUM_CLASSES),
        box_batch_size_per_image=128, box_detections_per_img=20,
        mask_roi_pool=MultiScaleRoIAlign(levels, 14, 2),
        mask_head=MaskRCNNHeads(fpn, [64, 64], 1),
        mask_predictor=MaskRCNNPredictor(64, 64, NUM_CLASSES),
    )
    return model


def expand_input(state_dict: dict, in_channels: int) -> dict:
    """A state dict of a 3-channel model made fit for ``in_channels`` inputs: the stem's new
    input channels start at zero weight (fine-tuning an RGB model into an RGB-D one starts from
    exactly the RGB model's outputs)."""
    sd = dict(state_dict)
    k = "backbone.body.stem.0.weight"
    w = sd[k]
    if w.shape[1] < in_channels:
        pad = torch.zeros(w.shape[0], in_channels - w.shape[1], *w.shape[2:], dtype=w.dtype)
        sd[k] = torch.cat([w, pad], dim=1)
    return sd


def save_checkpoint(path, model, config=None, optimizer=None, extra=None):
    """Write model (and optionally optimizer) state atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {"model": model.state_dict(), "config": dict(DEFAULT_CONFIG, **(config or {})),
             "extra": extra or {}}
    if optimizer is not None:
        state["optimizer"] = optimizer.state_dict()
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(state, tmp)
    tmp.replace(path)


def save_weights(path, model, config=None, info=None):
    """Compact weights for the repo (fp16 state dict) plus a json beside."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sd = {k: (v.half() if v.is_floating_point() else v) for k, v in model.state_dict().items()}
    torch.save({"model": sd, "config": dict(DEFAULT_CONFIG, **(config or {}))}, path)
    if info is not None:
        path.with_suffix(".json").write_text(json.dumps(info, indent=2) + "\n")


@dataclass
class Detection:
    label: int          # catalogue class id 1..7
    name: str           # catalogue name
    score: float
    box: np.ndarray     # (4,) x0 y0 x1 y1 in input pixels
    mask: np.ndarray    # (H, W) bool at input size


class Detector:
    """Loaded Mask R-CNN in eval mode; ``detect(rgb)`` -> [Detection]."""

    def __init__(self, model: MaskRCNN, score_threshold: float = 0.5, mask_threshold: float = 0.5):
        self.model = model.eval()
        self.in_channels = int(model.backbone.body.stem[0].in_channels)
        self.score_threshold = float(score_threshold)
        self.mask_threshold = float(mask_threshold)

    @classmethod
    def load(cls, path=None, **kw) -> "Detector":
        path = Path(path or DEFAULT_WEIGHTS)
        if not path.is_file():
            raise FileNotFoundError(f"detector weights {path} not found "
                                    "(train them with python -m tradedctl.perception.train_detector)")
        state = torch.load(path, map_location="cpu", weights_only=False)
        model = build_model(state.get("config"))
        sd = {k: v.float() if v.is_floating_point() else v for k, v in state["model"].items()}
        model.load_state_dict(sd)
        return cls(model, **kw)

    @property
    def uses_depth(self) -> bool:
        return self.in_channels > 3

    @torch.no_grad()
    def raw(self, rgb, depth=None) -> list:
        """Every detection the network returns (each class's boxes above Mask R-CNN's own
        0.05 score floor, up to 20), best first, masks thresholded. ``depth`` (H, W) metres,
        registered to ``rgb``: required by an RGB-D model, ignored by an RGB one."""
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3:
            raise ValueError(f"expected an (H, W, 3) RGB image, got shape {rgb.shape}")
        x = torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1).float() / 255.0
        if self.uses_depth:
            if depth is None:
                raise ValueError("this detector is an RGB-D model: give it the depth image too")
            depth = np.asarray(depth)
            if depth.shape != rgb.shape[:2]:
                raise ValueError(f"depth {depth.shape} and rgb {rgb.shape[:2]} differ in size")
            x = torch.cat([x, torch.from_numpy(depth_features(depth))])
        out = self.model([x])[0]
        dets = []
        for i in torch.argsort(out["scores"], descending=True).tolist():
            lab = int(out["labels"][i])
            if lab < 1 or lab >= NUM_CLASSES:
                continue
            m = (out["masks"][i, 0] >= self.mask_threshold).numpy()
            dets.append(Detection(lab, name_of_class(lab), float(out["scores"][i]),
                                  out["boxes"][i].numpy().astype(float), m))
        return dets

    def detect(self, rgb, depth=None, one_per_class: bool = True) -> list:
        """Detections above the score threshold, best first. With
        ``one_per_class`` (every catalogue object exists once) only the best
        detection of each class is kept. ``depth``: as for :meth:`raw`."""
        dets, seen = [], set()
        for d in self.raw(rgb, depth):
            if d.score < self.score_threshold:
                continue
            if one_per_class and d.label in seen:
                continue
            seen.add(d.label)
            dets.append(d)
        return dets


class Ensemble:
    """Several detectors over one image (e.g. the RGB-D weights and the first RGB weights): ``raw``
    is all their raw detections, best first, so that ``shape_labels`` groups them into regions
    and names each by the best score any member gave a class plus the shape evidence; ``detect``
    as :meth:`Detector.detect`. Issue 17: on the partial-occlusion renders the RGB-D weights miss
    cluttered objects the RGB weights find, and the RGB weights name by paint, which the shape
    labels overrule."""

    def __init__(self, detectors, score_threshold: float = 0.5):
        self.detectors = list(detectors)
        self.score_threshold = float(score_threshold)

    @property
    def uses_depth(self) -> bool:
        return any(d.uses_depth for d in self.detectors)

    def raw(self, rgb, depth=None) -> list:
        out = []
        for d in self.detectors:
            out += d.raw(rgb, depth if d.uses_depth else None)
        return sorted(out, key=lambda d: -d.score)

    detect = Detector.detect


def targets_from_seg(seg, min_pixels: int = 1):
    """Mask R-CNN targets from a class-id segmentation (one instance per
    class id): dict(boxes (N,4) float, labels (N,) int64, masks (N,H,W) uint8)."""
    seg = np.asarray(seg)
    labels, masks, boxes = [], [], []
    for c in np.unique(seg):
        if c <= 0 or c >= NUM_CLASSES:
            continue
        m = seg == c
        if m.sum() < min_pixels:
            continue
        ys, xs = np.nonzero(m)
        boxes.append([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1])
        labels.append(int(c))
        masks.append(m)
    h, w = seg.shape
    return {
        "boxes": torch.tensor(np.array(boxes, dtype=np.float32).reshape(-1, 4)),
        "labels": torch.tensor(np.array(labels, dtype=np.int64)),
        "masks": torch.from_numpy(np.array(masks, dtype=np.uint8).reshape(-1, h, w)),
    }


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    inter = np.count_nonzero(a & b)
    union = np.count_nonzero(a | b)
    return inter / union if union else 0.0


def match_detections(dets: list, seg, min_pixels: int = 20, iou_threshold: float = 0.5) -> dict:
    """Score one image's detections against the class-id segmentation.

    Ground-truth objects are the instances with at least ``min_pixels``
    pixels. Detections, best score first, are matched to the unmatched
    ground-truth instance of highest mask IoU (>= ``iou_threshold``),
    whatever its class. Returns counts: ``gt`` objects, ``classified``
    (matched), ``correct`` / ``wrong`` (label of the match), ``false_pos``
    (detections that match nothing), and ``pairs``: (gt label, matched
    label or 0) per ground-truth object. The paper's detection rate is
    classified / gt, its error rate wrong / classified."""
    seg = np.asarray(seg)
    gts = [(int(c), seg == c) for c in np.unique(seg) if 0 < c < NUM_CLASSES]
    gts = [(c, m) for c, m in gts if m.sum() >= min_pixels]
    used, matched = set(), {}
    out = {"gt": len(gts), "classified": 0, "correct": 0, "wrong": 0, "false_pos": 0}
    for d in sorted(dets, key=lambda d: -d.score):
        best, bi = 0.0, None
        for j, (c, m) in enumerate(gts):
            if j in used:
                continue
            iou = mask_iou(d.mask, m)
            if iou > best:
                best, bi = iou, j
        if bi is None or best < iou_threshold:
            out["false_pos"] += 1
            continue
        used.add(bi)
        matched[bi] = d.label
        out["classified"] += 1
        out["correct" if gts[bi][0] == d.label else "wrong"] += 1
    out["pairs"] = [(c, matched.get(j, 0)) for j, (c, _) in enumerate(gts)]
    return out


def detection_rates(counts: list) -> dict:
    """Sum per-image counts; detection_rate and error_rate in percent."""
    tot = {k: sum(c[k] for c in counts) for k in ("gt", "classified", "correct", "wrong", "false_pos")}
    tot["detection_rate"] = 100.0 * tot["classified"] / tot["gt"] if tot["gt"] else 0.0
    tot["error_rate"] = 100.0 * tot["wrong"] / tot["classified"] if tot["classified"] else 0.0
    tot["images"] = len(counts)
    return tot
