"""The trained segmenter: inference on BGR frames, save/load, TorchScript export."""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from .net import SegmenterConfig, SegmenterNet

_FORMAT = "wdopt-learned-segmenter/1"


def is_false_colour(frame: np.ndarray) -> bool:
    """True when the first and last channels are identical (cwfid's R/NIR/R composites), on a
    7-px lattice of the frame (a natural photo has them equal only if it is grey)."""
    sample = frame[::7, ::7]
    return bool(np.array_equal(sample[..., 0], sample[..., 2]))


def _check_frame(frame: np.ndarray, what: str, colour: str) -> None:
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        raise ValueError(
            f"{what}: expected an (H, W, 3) uint8 BGR image, got {frame.shape} {frame.dtype}"
        )
    false = is_false_colour(frame)
    if colour == "rgb" and false:
        raise ValueError(
            f"{what}: false-colour image (blue and red channels identical, like cwfid's R/NIR/R "
            "composites); this segmenter is trained on natural-colour RGB photos and refuses it "
            "(train one on false-colour images: wdopt train-segmenter --data <cwfid folder>)"
        )
    if colour == "false_colour" and not false:
        raise ValueError(
            f"{what}: natural-colour image (blue and red channels differ); this segmenter is "
            "trained on false-colour R/NIR/R composites (cwfid) and refuses it"
        )


class LearnedSegmenter:
    """A trained :class:`SegmenterNet` with its config; classes 0 soil / 1 weed / 2 crop.

    Inference runs in eval mode without gradients on the CPU (or ``device``). With
    ``nearest_output`` the classes are taken at network resolution and repeated up to the frame
    (faster, slightly coarser edges); default: logits interpolated bilinearly.
    """

    def __init__(
        self,
        net: SegmenterNet,
        config: SegmenterConfig,
        meta: dict | None = None,
        *,
        nearest_output: bool = False,
    ) -> None:
        net.nearest_output = bool(nearest_output)
        self.net = net.eval()
        self.config = config
        self.meta = dict(meta or {})
        self._frozen: torch.jit.ScriptModule | None = None

    def inference_module(self) -> torch.jit.ScriptModule:
        """Return the frozen TorchScript of the whole inference (built once, then reused).

        Freezing folds the batch norms into the convolutions and inlines the weights: 31 ms
        against 44 ms eager per 640x480 frame on one core (benchmarks/bench_segmenter.py). Its
        classes equal the eager net's except where two logits tie to float rounding.
        """
        if self._frozen is None:
            with warnings.catch_warnings():
                # torch 2.13 marks TorchScript deprecated in favour of torch.export; see
                # export_torchscript for why this still uses it.
                warnings.simplefilter("ignore", DeprecationWarning)
                self._frozen = torch.jit.freeze(torch.jit.script(self.net.eval()))
        return self._frozen

    def check_frame(self, frame: np.ndarray, what: str = "frame") -> None:
        """Raise ValueError unless ``frame`` is an (H, W, 3) uint8 BGR image of the colour kind
        this model takes (natural colour, or cwfid-like false colour)."""
        _check_frame(np.asarray(frame), what, self.config.colour)

    @property
    def device(self) -> torch.device:
        return next(self.net.parameters()).device

    def predict_batch(self, frames: Sequence[np.ndarray] | np.ndarray) -> np.ndarray:
        """Return the class images (B, H, W) uint8 of same-sized BGR frames.

        Raises:
            ValueError: a frame is not (H, W, 3) uint8, sizes differ, or a frame is false colour.
        """
        frames = list(frames)
        if not frames:
            raise ValueError("predict_batch: no frames")
        for i, f in enumerate(frames):
            _check_frame(np.asarray(f), f"frame {i}", self.config.colour)
            if f.shape != frames[0].shape:
                raise ValueError(
                    f"frame {i}: size {f.shape} differs from frame 0's {frames[0].shape}"
                )
        x = torch.from_numpy(np.ascontiguousarray(np.stack(frames))).to(self.device)
        with torch.inference_mode():
            return self.inference_module()(x).cpu().numpy()

    def predict_classes(self, frame_bgr: np.ndarray) -> np.ndarray:
        """Return the class image (H, W) uint8 (0 soil, 1 weed, 2 crop) of one BGR frame."""
        return self.predict_batch([frame_bgr])[0]

    def save(self, path: str | Path) -> Path:
        """Write the state dict to ``path`` and the config to ``path`` + ``.json``.

        Each file is written beside itself and renamed into place, config last: a run killed
        while saving leaves the old model or no model (:meth:`load` needs both), never half a one.
        """
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        cfg = Path(f"{p}.json")
        cfg.unlink(missing_ok=True)  # no config: not loadable until both files are new
        tmp = p.with_name(f".{p.name}.tmp")
        torch.save(self.net.state_dict(), tmp)
        os.replace(tmp, p)
        doc = {"format": _FORMAT, "config": self.config.to_dict(), "meta": self.meta}
        tmp_cfg = p.with_name(f".{p.name}.json.tmp")
        tmp_cfg.write_text(json.dumps(doc, indent=1))
        os.replace(tmp_cfg, cfg)
        return p

    @classmethod
    def load(
        cls, path: str | Path, *, device: str = "cpu", nearest_output: bool = False
    ) -> LearnedSegmenter:
        """Read a model written by :meth:`save`.

        Raises:
            FileNotFoundError: the weights or their ``.json`` config are missing.
            ValueError: the config is not this format, or the weights are corrupt or of
                another shape.
        """
        p = Path(path)
        cfg_path = Path(f"{p}.json")
        if not p.is_file() or not cfg_path.is_file():
            raise FileNotFoundError(f"{p}: learned segmenter weights or {cfg_path.name} missing")
        try:
            doc = json.loads(cfg_path.read_text())
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"{cfg_path}: not a learned segmenter config ({exc})") from None
        if not isinstance(doc, dict) or doc.get("format") != _FORMAT:
            got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
            raise ValueError(f"{cfg_path}: format {got!r}, expected {_FORMAT!r}")
        try:
            config = SegmenterConfig(**doc["config"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{cfg_path}: bad config ({exc})") from None
        net = SegmenterNet(config)
        try:
            net.load_state_dict(torch.load(p, map_location=device, weights_only=True))
        except Exception as exc:  # torch raises several kinds for a corrupt or foreign file
            raise ValueError(f"{p}: weights unreadable or not of this config "
                             f"({type(exc).__name__}: {str(exc)[:200]})") from None  # fmt: skip
        return cls(net.to(device), config, doc.get("meta"), nearest_output=nearest_output)

    @staticmethod
    def load_torchscript(path: str | Path) -> torch.jit.ScriptModule:
        """Load an export of :meth:`export_torchscript` (uint8 BGR (B, H, W, 3) -> classes)."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # see export_torchscript
            return torch.jit.load(str(path), map_location="cpu")

    def export_torchscript(self, path: str | Path) -> Path:
        """Write the whole inference (uint8 BGR (B, H, W, 3) -> (B, H, W) uint8) as frozen
        TorchScript (:meth:`inference_module`).

        TorchScript rather than ONNX: it runs from torch alone (no extra runtime: ONNX would need
        onnxruntime beside torch), keeps the preprocessing's dynamic frame size and batch, and
        loads with ``torch.jit.load`` in C++ (libtorch) or Python. torch 2.13 marks TorchScript
        deprecated in favour of ``torch.export``; an exported program (.pt2) needs its dynamic
        height, width and batch declared with constraints (multiples of 2**depth after the
        resize) and AOTInductor a C++ compiler on the robot, which this small net does not
        repay yet.
        """
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        self.inference_module().save(str(p))
        return p
