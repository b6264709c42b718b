"""The network: a small U-Net (4 levels, 16-64 channels) trained from scratch per seed with
Adam and a one-cycle schedule, horizontal flips as the only augmentation (no colour
jitter: the bench judges the pictures, not a training recipe that would hide their
faults)."""

from __future__ import annotations

import numpy as np


def unet(in_ch: int, out_ch: int):  # noqa: ANN201 - torch.nn.Module
    import torch
    from torch import nn

    def block(a: int, b: int) -> nn.Sequential:
        return nn.Sequential(nn.Conv2d(a, b, 3, padding=1), nn.BatchNorm2d(b), nn.ReLU(True),
                             nn.Conv2d(b, b, 3, padding=1), nn.BatchNorm2d(b), nn.ReLU(True))

    class UNet(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            ch = (16, 32, 48, 64)
            self.down = nn.ModuleList([block(in_ch, ch[0]), block(ch[0], ch[1]),
                                       block(ch[1], ch[2]), block(ch[2], ch[3])])
            self.up = nn.ModuleList([block(ch[3] + ch[2], ch[2]), block(ch[2] + ch[1], ch[1]),
                                     block(ch[1] + ch[0], ch[0])])
            self.head = nn.Conv2d(ch[0], out_ch, 1)

        def forward(self, x):  # noqa: ANN001, ANN202
            skips = []
            for k, b in enumerate(self.down):
                x = b(x if k == 0 else nn.functional.max_pool2d(x, 2))
                skips.append(x)
            for b, s in zip(self.up, reversed(skips[:-1]), strict=True):
                x = nn.functional.interpolate(x, size=s.shape[-2:], mode="bilinear",
                                              align_corners=False)
                x = b(torch.cat([x, s], 1))
            return self.head(x)

    return UNet()


def class_weights(y: np.ndarray, classes: int) -> np.ndarray:
    """Cross-entropy weights from the training labels' class frequencies: median-frequency
    balancing (Eigen & Fergus 2015) damped by a square root and clipped to 0.1..10, so the
    small affordances (a mug's handle and interior) are learnt without a rare class
    flooding the image; a class absent from the training labels weighs 0."""
    freq = np.bincount(y.ravel(), minlength=classes)[:classes] / y.size
    seen = freq > 0
    w = np.zeros(classes)
    w[seen] = np.clip(np.sqrt(np.median(freq[seen]) / freq[seen]), 0.1, 10.0)
    return w


def train(x: np.ndarray, y: np.ndarray, seed: int, steps: int, classes: int,
          batch: int = 8):  # noqa: ANN201 - torch.nn.Module
    """`classes` 1: object vs background (y bool, binary cross-entropy); else per-pixel
    classes 0..classes-1 (y integer ids, weighted cross-entropy)."""
    import torch

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    net = unet(x.shape[1], classes)
    opt = torch.optim.Adam(net.parameters(), lr=2e-3)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=3e-3, total_steps=steps)
    xt = torch.from_numpy(x)
    if classes == 1:
        yt = torch.from_numpy(y.astype(np.float32))

        def loss_of(out, yb):  # noqa: ANN001, ANN202
            return torch.nn.functional.binary_cross_entropy_with_logits(out[:, 0], yb)
    else:
        yt = torch.from_numpy(y.astype(np.int64))
        w = torch.from_numpy(class_weights(y, classes).astype(np.float32))

        def loss_of(out, yb):  # noqa: ANN001, ANN202
            return torch.nn.functional.cross_entropy(out, yb, weight=w)
    net.train()
    for _ in range(steps):
        idx = torch.from_numpy(rng.integers(0, len(x), batch))
        xb, yb = xt[idx], yt[idx]
        if rng.random() < 0.5:
            xb, yb = xb.flip(-1), yb.flip(-1)
        loss = loss_of(net(xb), yb)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
    net.eval()
    return net


def predict(net, x: np.ndarray, classes: int) -> np.ndarray:  # noqa: ANN001
    """Object masks (bool) for `classes` 1, else class ids (uint8), (N, H, W)."""
    import torch

    out = []
    with torch.no_grad():
        for k in range(0, len(x), 16):
            logits = net(torch.from_numpy(x[k:k + 16]))
            out.append(logits[:, 0].numpy() > 0 if classes == 1
                       else logits.argmax(1).numpy().astype(np.uint8))
    return np.concatenate(out)
