"""Forward time of the shipped topology decoder and denoiser in onnxruntime
on one thread, at V = 256, 1024, 4096: the counterpart of
`cargo bench -p nexus-engine` (tract) on the same ONNX files.

    pip install onnxruntime
    python scripts/bench_onnxruntime.py [../models/nexus-tiny]

Prints the median of 10 runs after 2 warm-up runs, in milliseconds.
"""

import json
import pathlib
import statistics
import sys
import time

import numpy as np
import onnxruntime as ort


def session(path: pathlib.Path) -> ort.InferenceSession:
    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])


def median_ms(run, repeats: int = 10, warmup: int = 2) -> float:
    for _ in range(warmup):
        run()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times)


def main() -> None:
    bundle = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "../models/nexus-tiny")
    manifest = json.loads((bundle / "manifest.json").read_text())
    latent = manifest["dims"]["latent"]
    decoder = session(bundle / manifest["models"]["topology_decoder"]["file"])
    denoiser = session(bundle / manifest["models"]["topology_denoiser"]["file"])
    rng = np.random.default_rng(0)
    print(f"onnxruntime {ort.__version__}, one thread, {bundle.name}")
    print("| V | decoder (ms) | denoiser (ms) |")
    print("|---|---|---|")
    for v in (256, 1024, 4096):
        cells = rng.integers(0, 512, size=(v, 3))
        positions = ((cells + 0.5) / 512 * 2 - 1).astype(np.float32)  # (V, 3)
        latents = rng.standard_normal((v, latent)).astype(np.float32)  # (V, L)
        t = np.array([0.5], dtype=np.float32)
        dec = median_ms(lambda: decoder.run(None, {"latents": latents, "positions": positions}))
        den = median_ms(
            lambda: denoiser.run(None, {"latents": latents, "t": t, "positions": positions})
        )
        print(f"| {v} | {dec:.2f} | {den:.2f} |")


if __name__ == "__main__":
    main()
