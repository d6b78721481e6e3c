#!/usr/bin/env python3
"""The Table 1 comparison from the report.json of `wavetex eval --codec ...`.

Usage: table1.py REPORT.json [REPORT.json ...] [--merge] --sizes BYTES[,BYTES...]
Per codec (of every report; with several reports each curve is labelled with its report's
folder, or with --merge the points of equal codec names form one curve) and file size: the input, novel and relit RMSE (8-bit sRGB, object pixels) at that
many bytes, interpolated linearly in ln(bytes) between the two neighbouring points of the codec's
curve ('-' outside the curve: no extrapolation). Then every measured point as it is.
"""
import json
import math
import sys


def interp(points, b):
    """points: [(bytes, value)], ascending bytes; value at b, or None outside."""
    pts = sorted(p for p in points if p[1] is not None)
    for (b0, v0), (b1, v1) in zip(pts, pts[1:]):
        if b0 <= b <= b1 and b1 > b0:
            t = (math.log(b) - math.log(b0)) / (math.log(b1) - math.log(b0))
            return v0 * (1 - t) + v1 * t
    return None


def score(p, key):
    s = p.get(key)
    return None if s is None else s["rmse8"]


def fmt(v):
    return "-" if v is None else f"{v:.2f}"


def main():
    args = sys.argv[1:]
    if "--sizes" not in args:
        sys.exit(__doc__)
    i = args.index("--sizes")
    paths, sizes = args[:i], [float(x) for x in args[i + 1].split(",")]
    merge = "--merge" in paths
    paths = [p for p in paths if p != "--merge"]
    curves = []
    report = None
    for path in paths:
        r = json.load(open(path))
        report = report or r
        tag = path.rstrip("/").split("/")[-2] if len(paths) > 1 and not merge else None
        for c in r.get("codecs", []):
            name = f"{c['codec']} [{tag}]" if tag else c["codec"]
            same = [d for d in curves if d["codec"] == name]
            if same:
                same[0]["points"] = sorted(same[0]["points"] + c["points"], key=lambda p: p["bytes"])
            else:
                curves.append(dict(c, codec=name))
    head = "| codec | " + " | ".join(f"{int(s):,} B: input / novel / relit" for s in sizes) + " |"
    print(head)
    print("|---" * (len(sizes) + 1) + "|")
    for c in curves:
        cells = []
        for s in sizes:
            vals = [
                interp([(p["bytes"], score(p, k)) for p in c["points"]], s)
                for k in ("input", "heldout_novel", "heldout_relit")
            ]
            cells.append(" / ".join(fmt(v) for v in vals))
        print(f"| {c['codec']} | " + " | ".join(cells) + " |")
    print()
    print("| codec | keep % | bytes | RESD | residual RMSE | input | novel | relit |")
    print("|---|---|---|---|---|---|---|---|")
    for c in curves:
        for p in c["points"]:
            res = p.get("residual_rmse_coded")
            print(
                f"| {c['codec']} | {p['keep']} | {p['bytes']:,} | {p['sections'].get('RESD', 0):,} "
                f"| {fmt(res)} | {fmt(score(p, 'input'))} | {fmt(score(p, 'heldout_novel'))} "
                f"| {fmt(score(p, 'heldout_relit'))} |"
            )
    m = report.get("model_only")
    if m:
        print()
        print(
            f"reflection model alone: input {m['rmse8']:.2f}, "
            f"novel {fmt(score(report, 'model_only_novel'))}, "
            f"relit {fmt(score(report, 'model_only_relit'))}"
        )


if __name__ == "__main__":
    main()
