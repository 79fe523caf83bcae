"""The network: a small UNet, per-pixel logits of 3 classes (soil, weed, crop).

Input is the frame in RGB scaled to 0..1 and normalised per channel, at ``input_scale`` of the
frame's size (half by default: plants span tens of pixels, and a quarter of the pixels is a quarter
of the time); optionally a fourth channel, the excess-green index 2g - r - b of the chromaticities,
which the classical pipelines lean on. :class:`SegmenterNet` wraps the UNet with that whole
preprocessing (uint8 BGR in, class image out), so the TorchScript export is the complete inference.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F  # noqa: N812 (torch convention)
from torch import nn

N_CLASSES = 3
COLOURS = ("rgb", "false_colour")
_MEAN = (0.45, 0.45, 0.40)  # rough RGB statistics of the field photos
_STD = (0.20, 0.20, 0.20)


@dataclass(frozen=True)
class SegmenterConfig:
    """What fixes the network's shape and preprocessing (saved beside the weights as JSON).

    Attributes:
        width: channels of the first level (doubled at each of the ``depth`` levels below it).
        depth: number of 2x down-samplings; the padded input is a multiple of 2**depth.
        input_scale: the frame is resized by this factor before the network (0 < s <= 1).
        use_exg: add the excess-green channel (on cwfid's R/NIR/R it is 2 NIR - 2 R over the
            channel sum: a normalised vegetation index).
        colour: the frames it takes: "rgb" (natural colour, carrotweed) or "false_colour"
            (R/NIR/R with identical first and last channels, cwfid); the model refuses the other.
    """

    width: int = 8
    depth: int = 3
    input_scale: float = 0.5
    use_exg: bool = True
    colour: str = "rgb"

    def __post_init__(self) -> None:
        if self.colour not in COLOURS:
            raise ValueError(f"SegmenterConfig.colour must be one of {list(COLOURS)}, "
                             f"got {self.colour!r}")  # fmt: skip
        if self.width < 1:
            raise ValueError(f"SegmenterConfig.width must be >= 1, got {self.width}")
        if not 1 <= self.depth <= 5:
            raise ValueError(f"SegmenterConfig.depth must be in 1..5, got {self.depth}")
        if not 0.0 < self.input_scale <= 1.0:
            raise ValueError(
                f"SegmenterConfig.input_scale must be in (0, 1], got {self.input_scale}"
            )

    def to_dict(self) -> dict[str, object]:
        return asdict(self)

    @property
    def in_channels(self) -> int:
        return 4 if self.use_exg else 3


def _block(c_in: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, padding=1, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
        nn.Conv2d(c_out, c_out, 3, padding=1, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


class UNet(nn.Module):
    """UNet (Ronneberger 2015) at small width: conv blocks, max-pool down, transposed-conv up."""

    def __init__(self, in_channels: int, width: int, depth: int) -> None:
        super().__init__()
        chans = [width * 2**i for i in range(depth + 1)]
        self.down = nn.ModuleList([_block(in_channels, chans[0])])
        self.down.extend(_block(chans[i], chans[i + 1]) for i in range(depth))
        self.up = nn.ModuleList(
            nn.ConvTranspose2d(chans[i + 1], chans[i], 2, stride=2) for i in reversed(range(depth))
        )
        self.merge = nn.ModuleList(_block(2 * chans[i], chans[i]) for i in reversed(range(depth)))
        self.head = nn.Conv2d(chans[0], N_CLASSES, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        skips: list[torch.Tensor] = []
        for i, block in enumerate(self.down):
            if i > 0:
                x = F.max_pool2d(x, 2)
            x = block(x)
            skips.append(x)
        skips.pop()
        for up, merge in zip(self.up, self.merge, strict=True):
            x = up(x)
            x = merge(torch.cat([x, skips.pop()], dim=1))
        return self.head(x)


def network_input(
    rgb01: torch.Tensor, mean: torch.Tensor, std: torch.Tensor, use_exg: bool
) -> torch.Tensor:
    """Return the network's input from RGB in 0..1, (B, 3, H, W): normalised, plus ExG if asked."""
    x = (rgb01 - mean) / std
    if use_exg:
        chroma = rgb01 / rgb01.sum(dim=1, keepdim=True).clamp_min(1e-3)
        exg = 2.0 * chroma[:, 1:2] - chroma[:, 0:1] - chroma[:, 2:3]
        x = torch.cat([x, exg * 4.0], dim=1)
    return x


class SegmenterNet(nn.Module):
    """UNet plus preprocessing: ``forward(bgr_uint8 (B, H, W, 3)) -> (B, H, W) uint8 classes``
    (``nearest_output``: see ``__init__``).

    :meth:`logits` takes RGB in 0..1 at network resolution (what training feeds).
    """

    def __init__(self, config: SegmenterConfig) -> None:
        super().__init__()
        self.use_exg = config.use_exg
        self.input_scale = float(config.input_scale)
        self.multiple = 2**config.depth
        self.unet = UNet(config.in_channels, config.width, config.depth)
        # Output at frame size: logits interpolated bilinearly (default), or, with
        # nearest_output, the network-resolution classes repeated (4 ms less per 640x480 frame,
        # 0.004-0.007 lower IoU on carrotweed).
        self.nearest_output = False
        self.register_buffer("mean", torch.tensor(_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(_STD).view(1, 3, 1, 1), persistent=False)

    def logits(self, rgb01: torch.Tensor) -> torch.Tensor:
        """Return logits (B, 3, h, w) of RGB in 0..1 (B, 3, h, w), padded inside to the multiple."""
        sh, sw = rgb01.shape[2], rgb01.shape[3]
        ph = (self.multiple - sh % self.multiple) % self.multiple
        pw = (self.multiple - sw % self.multiple) % self.multiple
        if ph or pw:
            rgb01 = F.pad(rgb01, [0, pw, 0, ph], mode="replicate")
        x = network_input(rgb01, self.mean, self.std, self.use_exg)  # type: ignore[arg-type]
        return self.unet(x)[:, :, :sh, :sw]

    def forward(self, bgr: torch.Tensor) -> torch.Tensor:
        h, w = bgr.shape[1], bgr.shape[2]
        rgb = bgr.flip(-1).permute(0, 3, 1, 2).float() / 255.0
        if self.input_scale != 1.0:
            k = int(round(1.0 / self.input_scale))  # noqa: RUF046 (TorchScript: round is float)
            if abs(k * self.input_scale - 1.0) < 1e-9 and h % k == 0 and w % k == 0:
                rgb = F.avg_pool2d(rgb, k)  # = "area" for a whole factor, in a third the time
            else:
                rgb = F.interpolate(
                    rgb, scale_factor=self.input_scale, mode="area", recompute_scale_factor=False
                )
        out = self.logits(rgb)
        if out.shape[2] == h and out.shape[3] == w:
            return out.argmax(dim=1).to(torch.uint8)
        if self.nearest_output:  # classes at network resolution, each repeated (fast)
            cls = out.argmax(dim=1).to(torch.uint8)
            rows = torch.arange(h, device=bgr.device) * cls.shape[1] // h
            cols = torch.arange(w, device=bgr.device) * cls.shape[2] // w
            return cls[:, rows][:, :, cols]
        out = F.interpolate(out, size=[h, w], mode="bilinear", align_corners=False)
        return out.argmax(dim=1).to(torch.uint8)
