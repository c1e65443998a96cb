"""CDNN-style lightweight U-Net (Deng et al.) predicting human attention from class ids.

Three levels (base width ``w``: w, 2w, 4w), class ids embedded to 8 channels, sigmoid
output at the input resolution (72×128 by default).
"""

from __future__ import annotations

import torch
from torch import nn

from aegis.envs.classes import NUM_CLASSES


def _block(i: int, o: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(i, o, 3, padding=1),
        nn.BatchNorm2d(o),
        nn.ReLU(inplace=True),
        nn.Conv2d(o, o, 3, padding=1),
        nn.BatchNorm2d(o),
        nn.ReLU(inplace=True),
    )


class AttentionUNet(nn.Module):
    """``(B, H, W)`` uint8 class ids → ``(B, H, W)`` attention in [0, 1].

    Args:
        width: base width (the paper's CDNN: 24).
        embed: class-embedding channels.
    """

    def __init__(self, *, width: int = 24, embed: int = 8) -> None:
        super().__init__()
        if width < 2:
            raise ValueError(f"width must be >= 2, got {width!r}")
        self.width = width
        self.embed = nn.Embedding(NUM_CLASSES, embed)
        w = width
        self.e1, self.e2, self.e3 = _block(embed, w), _block(w, 2 * w), _block(2 * w, 4 * w)
        self.pool = nn.MaxPool2d(2)
        self.u2 = nn.ConvTranspose2d(4 * w, 2 * w, 2, stride=2)
        self.d2 = _block(4 * w, 2 * w)
        self.u1 = nn.ConvTranspose2d(2 * w, w, 2, stride=2)
        self.d1 = _block(2 * w, w)
        self.head = nn.Conv2d(w, 1, 1)

    def logits(self, frames: torch.Tensor) -> torch.Tensor:
        x = self.embed(frames.long().clamp(0, NUM_CLASSES - 1)).permute(0, 3, 1, 2)
        x1 = self.e1(x)
        x2 = self.e2(self.pool(x1))
        x3 = self.e3(self.pool(x2))
        y2 = self.d2(torch.cat([self.u2(x3), x2], 1))
        y1 = self.d1(torch.cat([self.u1(y2), x1], 1))
        return self.head(y1)[:, 0]

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.logits(frames))

    @torch.no_grad()
    def fuse_batchnorm(self) -> AttentionUNet:
        """Fold every BatchNorm into the convolution before it (exact in eval mode: the
        running statistics become the convolution's scale and bias); returns ``self``,
        switched to eval mode. One op fewer per layer at inference."""
        self.eval()
        for block in (self.e1, self.e2, self.e3, self.d2, self.d1):
            for i in (0, 3):
                conv, bn = block[i], block[i + 1]
                if isinstance(bn, nn.BatchNorm2d):
                    block[i] = nn.utils.fusion.fuse_conv_bn_eval(conv, bn)
                    block[i + 1] = nn.Identity()
        return self
