"""A colour index fitted by gradient: the colour-index threshold step, differentiable (issue 13).

The classical pipelines threshold a fixed index (ExG 2g - r - b, Li's modified ExG, ExG - ExR;
:mod:`wdopt.vision.ops`). Here the index is a weighted sum of per-pixel features,

    index = sum_k w_k f_k,   plant where index > t,

with the features the chromatic coordinates r = R / (R + G + B), g, b and optionally the HSV
saturation s and value v (both in [0, 1]). For fitting the hard step is replaced by the soft mask
``sigmoid((index - t) / T)`` and the weights and threshold are fitted with Adam (torch, seeded) on
pixels drawn from training images against their plant masks, minimising binary cross-entropy plus
(1 - soft IoU). The HSV features come from ``kornia.color.rgb_to_hsv``. torch and kornia are
imported inside :func:`fit_colour_index` only.

At inference (:meth:`FittedIndex.apply`) no torch is involved: with the rgb features alone the test
index > t is, for R + G + B > 0, the division-free linear test ``sum_c (w_c - t) C > 0`` over the
raw channels (one ``cv2.transform``); with s, v the s and v terms are multiplied by R + G + B the
same way. ``sigmoid(x / T) > 0.5`` exactly where x > 0, so the hard mask is the soft mask
thresholded at 0.5. Black pixels (R = G = B = 0) are soil in both.

The rgb weights and t are identified only up to a common positive scale and, because r + g + b = 1,
a common offset (w_c + c, t + c give the same mask); the fit keeps whatever the optimiser reaches.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

#: The ``index`` option value that names a fitted index (a JSON file, ``fitted_index_path``).
FITTED = "fitted"
#: Feature names, in the order of :attr:`FittedIndex.weights`.
FEATURES: tuple[str, ...] = ("r", "g", "b", "s", "v")
_EXG = {"r": -1.0, "g": 2.0, "b": -1.0, "s": 0.0, "v": 0.0}


@dataclass(frozen=True)
class FittedIndex:
    """A fitted colour index: plant where ``sum_k weights[k] * features[k] > threshold``.

    Attributes:
        weights: one weight per feature (plain floats).
        threshold: the index value above which a pixel is plant.
        features: names from :data:`FEATURES` (chromatic r, g, b; HSV s, v in [0, 1]).
        temperature: the soft threshold's T (index units), used while fitting.
    """

    weights: tuple[float, ...]
    threshold: float
    features: tuple[str, ...] = ("r", "g", "b")
    temperature: float = 0.02

    def __post_init__(self) -> None:
        object.__setattr__(self, "weights", tuple(float(w) for w in self.weights))
        object.__setattr__(self, "features", tuple(str(f) for f in self.features))
        object.__setattr__(self, "threshold", float(self.threshold))
        bad = [f for f in self.features if f not in FEATURES]
        if bad or len(set(self.features)) != len(self.features) or not self.features:
            raise ValueError(f"FittedIndex: features must be distinct names from {list(FEATURES)}, "
                             f"got {list(self.features)}")  # fmt: skip
        if len(self.weights) != len(self.features):
            raise ValueError(f"FittedIndex: weights needs one value per feature "
                             f"({len(self.features)}), got {len(self.weights)}")  # fmt: skip
        if not all(np.isfinite(self.weights)) or not np.isfinite(self.threshold):
            raise ValueError(f"FittedIndex: weights and threshold must be finite, got "
                             f"{self.weights}, {self.threshold}")  # fmt: skip
        if not self.temperature > 0:
            raise ValueError(f"FittedIndex: temperature must be > 0, got {self.temperature}")

    def weight(self, name: str) -> float:
        """Return the weight of one feature (0 if the index does not use it)."""
        return self.weights[self.features.index(name)] if name in self.features else 0.0

    def _linear(self, bgr: np.ndarray) -> np.ndarray:
        """Return (index - t) * (R + G + B) as float32 (H, W): same sign as index - t."""
        t = self.threshold
        m = np.array([[self.weight("b") - t, self.weight("g") - t, self.weight("r") - t]],
                     np.float32)  # fmt: skip
        lin = cv2.transform(bgr.astype(np.float32), m)
        ws, wv = self.weight("s"), self.weight("v")
        if ws == 0.0 and wv == 0.0:
            return lin.reshape(bgr.shape[:2])
        b, g, r = cv2.split(bgr)
        hi = cv2.max(cv2.max(b, g), r).astype(np.float32)
        lo = cv2.min(cv2.min(b, g), r).astype(np.float32)
        total = b.astype(np.float32) + g + r
        sv = np.zeros_like(hi)
        if ws != 0.0:
            sv += ws * (hi - lo) / np.maximum(hi, 1.0)  # HSV saturation, 0 on black
        if wv != 0.0:
            sv += (wv / 255.0) * hi
        return lin.reshape(bgr.shape[:2]) + sv * total

    def index_image(self, frame_bgr: np.ndarray) -> np.ndarray:
        """Return the float32 index image sum_k w_k f_k (black pixels: 0 features)."""
        bgr = np.ascontiguousarray(frame_bgr)
        total = np.maximum(bgr.astype(np.float32).sum(axis=2), 1.0)
        return (self._linear(bgr) / total + self.threshold).astype(np.float32)

    def apply(self, frame_bgr: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Return the uint8 plant mask (255 = plant) of a BGR uint8 frame; numpy/OpenCV only."""
        bgr = np.ascontiguousarray(frame_bgr)
        if bgr.ndim != 3 or bgr.shape[2] != 3 or bgr.dtype != np.uint8:
            raise ValueError(f"FittedIndex.apply: expected an HxWx3 uint8 BGR image, got "
                             f"{bgr.dtype} {bgr.shape}")  # fmt: skip
        _, m = cv2.threshold(self._linear(bgr), 0.0, 255, cv2.THRESH_BINARY)
        if out is None:
            return m.astype(np.uint8)
        np.copyto(out, m, casting="unsafe")
        return out

    def to_dict(self) -> dict[str, Any]:
        """Return the JSON-ready fields (plain floats and strings)."""
        d = asdict(self)
        d["weights"], d["features"] = list(self.weights), list(self.features)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FittedIndex:
        """Build from :meth:`to_dict`'s output."""
        return cls(weights=tuple(d["weights"]), threshold=d["threshold"],
                   features=tuple(d.get("features", ("r", "g", "b"))),
                   temperature=d.get("temperature", 0.02))  # fmt: skip

    def save(self, path: str | Path) -> None:
        """Write the index as JSON."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> FittedIndex:
        """Read an index written by :meth:`save`.

        Raises:
            ValueError: the file is missing or not a fitted index.
        """
        p = Path(path)
        if not p.is_file():
            raise ValueError(f"FittedIndex.load: no file at {str(p)!r}")
        try:
            return cls.from_dict(json.loads(p.read_text()))
        except (KeyError, TypeError, json.JSONDecodeError) as e:
            raise ValueError(f"FittedIndex.load: {str(p)!r} is not a fitted index ({e})") from e


def check_index_option(
    index: str, fitted_index_path: str | None, fixed: Sequence[str], where: str
) -> None:
    """Check a pipeline's ``index`` / ``fitted_index_path`` pair (the options' validation).

    Raises:
        ValueError: naming ``where``, the field and the value.
    """
    allowed = (*fixed, FITTED)
    if index not in allowed:
        raise ValueError(f"{where}: index must be one of {list(allowed)}, got {index!r}")
    if index == FITTED and not fitted_index_path:
        raise ValueError(f"{where}: fitted_index_path must name a FittedIndex JSON file when "
                         f"index='fitted', got {fitted_index_path!r}")  # fmt: skip


def load_for_options(index: str, fitted_index_path: str | None) -> FittedIndex | None:
    """Return the fitted index an options object names (None for a fixed index).

    Raises:
        ValueError: the file is missing or not a fitted index.
    """
    if index != FITTED or not fitted_index_path:
        return None
    return FittedIndex.load(fitted_index_path)


def sample_pixels(
    images: Sequence[np.ndarray], masks: Sequence[np.ndarray], *, per_image: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Return (N, 3) uint8 BGR pixels and (N,) bool plant labels drawn (seeded) from each image.

    Raises:
        ValueError: counts or shapes do not match, or per_image < 1.
    """
    if len(images) != len(masks) or not images:
        raise ValueError(f"sample_pixels: need as many masks as images (>= 1), got "
                         f"{len(images)} images and {len(masks)} masks")  # fmt: skip
    if per_image < 1:
        raise ValueError(f"sample_pixels: per_image must be >= 1, got {per_image}")
    rng = np.random.default_rng(seed)
    px, lab = [], []
    for i, (img, m) in enumerate(zip(images, masks, strict=True)):
        if img.shape[:2] != np.shape(m)[:2] or img.ndim != 3:
            raise ValueError(f"sample_pixels: image {i} is {img.shape}, its mask {np.shape(m)}")
        flat, mf = img.reshape(-1, 3), np.asarray(m).reshape(-1)
        pick = rng.choice(len(flat), size=min(per_image, len(flat)), replace=False)
        px.append(flat[pick])
        lab.append(mf[pick] > 0)
    return np.concatenate(px), np.concatenate(lab)


def soft_mask(index: FittedIndex, frame_bgr: np.ndarray) -> np.ndarray:
    """Return the soft mask sigmoid((index - t) / T) (float64, 0 on black pixels), with torch."""
    import torch

    px = np.ascontiguousarray(frame_bgr).reshape(-1, 3)
    feats, valid = _features(torch.from_numpy(px.copy()), index.features)
    w = torch.tensor(index.weights, dtype=torch.float64)
    x = (feats @ w - index.threshold) / index.temperature
    return (torch.sigmoid(x) * valid).numpy().reshape(frame_bgr.shape[:2])


def _features(px_bgr: Any, names: Sequence[str]) -> tuple[Any, Any]:
    """Return (N, K) float64 features and the (N,) validity (R + G + B > 0) of uint8 BGR pixels."""
    import kornia
    import torch

    x = px_bgr.to(torch.float64)
    total = x.sum(dim=1)
    chrom = x / total.clamp(min=1.0)[:, None]
    cols = {"b": chrom[:, 0], "g": chrom[:, 1], "r": chrom[:, 2]}
    if "s" in names or "v" in names:
        rgb = (x[:, [2, 1, 0]] / 255.0).T.reshape(1, 3, -1, 1)
        hsv = kornia.color.rgb_to_hsv(rgb, eps=1e-12).reshape(3, -1)
        cols["s"], cols["v"] = hsv[1], hsv[2]
    return torch.stack([cols[n] for n in names], dim=1), (total > 0).to(torch.float64)


def fit_colour_index(
    images: Sequence[np.ndarray],
    masks: Sequence[np.ndarray],
    *,
    seed: int,
    steps: int = 300,
    features: Sequence[str] = ("r", "g", "b"),
    per_image: int = 20000,
    temperature: float = 0.02,
    learning_rate: float = 0.02,
    history: list[float] | None = None,
) -> FittedIndex:
    """Fit the index weights and threshold by gradient on training images and their plant masks.

    Starts from ExG (2g - r - b > 0; the s, v weights at 0), then Adam on BCE + (1 - soft IoU) of
    the soft mask over ``per_image`` pixels drawn from each image (full batch, seeded).

    Args:
        images: BGR uint8 frames.
        masks: plant masks of the same size (non-zero = plant).
        seed: seeds the pixel draw and torch.
        steps: optimiser steps.
        features: names from :data:`FEATURES`.
        per_image: pixels drawn per image.
        temperature: the soft threshold's T, index units.
        learning_rate: Adam's step size.
        history: if given, the loss of every step is appended to it.

    Raises:
        ValueError: bad counts, shapes, features or a non-positive steps / temperature.
    """
    import torch

    if steps < 1:
        raise ValueError(f"fit_colour_index: steps must be >= 1, got {steps}")
    start = FittedIndex(tuple(_EXG[f] for f in features), 0.0, tuple(features), temperature)
    px, lab = sample_pixels(images, masks, per_image=per_image, seed=seed)
    torch.manual_seed(seed)
    feats, valid = _features(torch.from_numpy(px), start.features)
    y = torch.from_numpy(lab).to(torch.float64)
    w = torch.tensor(start.weights, dtype=torch.float64, requires_grad=True)
    t = torch.zeros((), dtype=torch.float64, requires_grad=True)
    opt = torch.optim.Adam([w, t], lr=learning_rate)
    for _ in range(steps):
        opt.zero_grad()
        logit = (feats @ w - t) / temperature
        p = torch.sigmoid(logit) * valid
        bce = torch.nn.functional.binary_cross_entropy_with_logits(logit, y)
        inter = (p * y).sum()
        loss = bce + 1.0 - inter / (p.sum() + y.sum() - inter + 1e-9)
        loss.backward()
        opt.step()
        if history is not None:
            history.append(float(loss.detach()))
    return FittedIndex(tuple(float(v) for v in w.detach()), float(t.detach()), start.features,
                       temperature)  # fmt: skip
