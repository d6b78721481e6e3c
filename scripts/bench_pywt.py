#!/usr/bin/env python3
"""PyWavelets baseline for crates/wavetex-wavelet/benches/dwt3d.rs.

Same shapes as the criterion bench: wavedecn + waverecn, db4, mode periodization, level 2 on
every transformed axis:
  (a) batch of 5856 blocks of 36x8x8 (f32), ONE call on the 4-D array with axes=(1, 2, 3);
  (b) one 64x64x64 block (f64).
Prints seconds per iteration (best of several repeats), wall and process CPU time (CPU time is
the fair figure on an oversubscribed machine). PyWavelets is single-threaded.

Usage: scripts/bench_pywt.sh  (creates a virtualenv with pywavelets + numpy), or run this file
with a Python that has them.
"""
import sys
import time

import numpy as np
import pywt


def best_time(fn, repeats, inner):
    """Best (wall, process CPU) seconds per call over `repeats` rounds of `inner` calls."""
    best, best_cpu = float("inf"), float("inf")
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(inner):
            fn()
        best = min(best, (time.perf_counter() - t0) / inner)
        best_cpu = min(best_cpu, (time.process_time() - c0) / inner)
    return best, best_cpu


def main():
    rng = np.random.default_rng(1)
    batch = rng.uniform(-1, 1, size=(5856, 36, 8, 8)).astype(np.float32)
    block = rng.uniform(-1, 1, size=(64, 64, 64)).astype(np.float64)

    def run_batch():
        c = pywt.wavedecn(batch, "db4", mode="periodization", level=2, axes=(1, 2, 3))
        return pywt.waverecn(c, "db4", mode="periodization", axes=(1, 2, 3))

    def run_block():
        c = pywt.wavedecn(block, "db4", mode="periodization", level=2)
        return pywt.waverecn(c, "db4", mode="periodization")

    # Sanity: round trip and dtype.
    y = run_batch()
    assert y.dtype == np.float32 and y.shape == batch.shape
    assert np.max(np.abs(y - batch)) < 1e-4
    assert np.max(np.abs(run_block() - block)) < 1e-10

    tb = best_time(run_batch, 5, 1)
    tk = best_time(run_block, 5, 10)
    print(f"pywt {pywt.__version__} numpy {np.__version__} python {sys.version.split()[0]}")
    print(f"batch_5856x36x8x8_f32_fwd_inv: wall {tb[0]:.4f} s/iter, cpu {tb[1]:.4f} s/iter")
    print(f"block_64x64x64_f64_fwd_inv: wall {tk[0]:.5f} s/iter, cpu {tk[1]:.5f} s/iter")


if __name__ == "__main__":
    main()
