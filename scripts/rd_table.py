#!/usr/bin/env python3
"""Bytes at equal input RMSE from `surface_diag` output, beside an AV1 curve.

Usage: rd_table.py DIAG_OUTPUT.txt AV1_CURVE.json [RMSE ...]   (default RMSE 5.0 3.3)
Interpolates ln(bytes) linearly in RMSE between neighbouring points of each curve (no
extrapolation: '-' when the RMSE is outside a curve's range); novel and relit RMSE at those
bytes, linear in ln(bytes).
"""
import json
import math
import sys


def interp(points, r):
    pts = sorted(points, key=lambda p: p[1])
    for (b0, r0), (b1, r1) in zip(pts, pts[1:]):
        if r0 <= r <= r1 and r1 > r0:
            t = (r - r0) / (r1 - r0)
            return math.exp(math.log(b0) * (1 - t) + math.log(b1) * t)
    return None


def at_bytes(points, b):
    """The value at `b` bytes, linear in ln(bytes) between the neighbouring points."""
    pts = sorted(points)
    for (b0, y0), (b1, y1) in zip(pts, pts[1:]):
        if b0 <= b <= b1 and b1 > b0:
            t = (math.log(b) - math.log(b0)) / (math.log(b1) - math.log(b0))
            return y0 * (1 - t) + y1 * t
    return float("nan")


def main():
    diag, av1 = sys.argv[1], sys.argv[2]
    targets = [float(x) for x in sys.argv[3:]] or [5.0, 3.3]
    curves = {}
    extra = {}
    rows = []
    for line in open(diag):
        f = line.split()
        if len(f) > 6 and f[0] in ("patches", "surface"):
            b, rin = int(f[2]), float(f[3])
            curves.setdefault(f[0], []).append((b, rin))
            extra.setdefault(f[0], []).append((b, float(f[4]), float(f[5])))
            rows.append(line.rstrip())
    ref = [(p["bytes"], p["rmse8"]) for p in json.load(open(av1))]
    for t in targets:
        a = interp(ref, t)
        out = [f"RMSE {t}: AV1 {a:.0f}" if a else f"RMSE {t}: AV1 -"]
        for k, pts in curves.items():
            v = interp(pts, t)
            if v and a:
                nov = at_bytes([(b, n) for b, n, _ in extra[k]], v)
                rel = at_bytes([(b, r) for b, _, r in extra[k]], v)
                out.append(f"{k} {v:.0f} ({v / a:.2f}x), novel {nov:.2f}, relit {rel:.2f}")
            else:
                out.append(f"{k} -")
        print(" | ".join(out))


if __name__ == "__main__":
    main()
