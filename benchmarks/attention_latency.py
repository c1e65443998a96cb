"""Human-attention network latency, side by side (ms per frame at batch 1 and 64).

    python benchmarks/attention_latency.py [--compile]

Rows: the straightforward CDNN-style U-Net (base width 24, contiguous memory, 2 threads),
variants (1 thread, channels-last, torch.compile), and the shipped network as
``load_human_attention()`` returns it — next to the paper's 5 ms per frame on a GPU.
"""

from __future__ import annotations

import argparse
import time

import torch

from aegis.attention.model_io import WEIGHTS, load_human_attention
from aegis.attention.unet import AttentionUNet

PAPER_MS = 5.0


def ms_per_frame(
    net, batch: int, *, threads: int, channels_last: bool = False, reps: int = 5
) -> float:
    torch.set_num_threads(threads)
    x = torch.randint(0, 28, (batch, 72, 128), dtype=torch.uint8)
    if channels_last:
        net = net.to(memory_format=torch.channels_last)
    with torch.inference_mode():
        for _ in range(2):
            net(x)
        best = float("inf")
        for _ in range(reps):
            t = time.perf_counter()
            net(x)
            best = min(best, time.perf_counter() - t)
    return 1e3 * best / batch


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--compile", action="store_true")
    args = p.parse_args()
    plain = AttentionUNet(width=24).eval()
    rows = [
        ("straightforward U-Net w24, 2 threads", plain, 2, False),
        ("U-Net w24, 1 thread", plain, 1, False),
        ("U-Net w24, 2 threads, channels-last", plain, 2, True),
    ]
    if args.compile:
        rows.append(
            ("U-Net w24, torch.compile", torch.compile(AttentionUNet(width=24).eval()), 2, False)
        )
    if WEIGHTS.exists():
        shipped = load_human_attention()
        rows.append(
            (f"shipped (w{shipped.width}, channels-last, frozen), 2 threads", shipped, 2, True)
        )
    res = [
        (
            name,
            ms_per_frame(n, 1, threads=t, channels_last=cl),
            ms_per_frame(n, 64, threads=t, channels_last=cl),
        )
        for name, n, t, cl in rows
    ]
    base64 = res[0][2]
    print(f"\n{'':52s} {'b=1 ms':>8s} {'b=64 ms':>8s} {'speed-up b64':>13s}")
    for name, b1, b64 in res:
        print(f"{name:52s} {b1:8.2f} {b64:8.2f} {base64 / b64:13.2f}")
    print(f"{'paper (GPU)':52s} {PAPER_MS:8.2f}")


if __name__ == "__main__":
    main()
