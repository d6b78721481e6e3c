#!/usr/bin/env python3
"""Input, novel and relit RMSE of two `surface_diag` curves at equal file sizes.

Usage: at_bytes.py BEFORE.txt AFTER.txt BYTES...
Each value is interpolated linearly in ln(bytes) between the neighbouring keeps of its curve
('nan' outside a curve's range).
"""
import math
import sys


def load(path):
    pts = []
    for line in open(path):
        f = line.split()
        if len(f) > 6 and f[0] in ("surface", "patches"):
            pts.append((int(f[2]), float(f[3]), float(f[4]), float(f[5])))
    return sorted(pts)


def at(pts, b, k):
    for lo, hi in zip(pts, pts[1:]):
        if lo[0] <= b <= hi[0] and hi[0] > lo[0]:
            t = (math.log(b) - math.log(lo[0])) / (math.log(hi[0]) - math.log(lo[0]))
            return lo[k] * (1 - t) + hi[k] * t
    return float("nan")


def main():
    before, after = load(sys.argv[1]), load(sys.argv[2])
    for b in (int(x) for x in sys.argv[3:]):
        cols = ", ".join(
            f"{name} {at(before, b, k):.2f} -> {at(after, b, k):.2f}"
            for k, name in ((1, "input"), (2, "novel"), (3, "relit"))
        )
        print(f"{b} B: {cols}")


if __name__ == "__main__":
    main()
