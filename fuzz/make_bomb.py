#!/usr/bin/env python3
"""Writes the issue-18 atlas bomb: a model whose ATLS size runs are all set to SIZE x SIZE texels
per patch (patches unchanged), META's texel count agreeing, CRCs recomputed.

    python3 fuzz/make_bomb.py IN.wtex OUT.wtex [SIZE]

Needs the `zstd` command-line tool. The input's ATLS must be run-coded (a zstd frame: the
fuzz corpus models; the writer now emits class-coded atlases, whose bombs
`wavetex::sections` tests build directly).
"""
import json, os, subprocess, sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from wtex import read_sections, write_container  # noqa: E402


def varint(b, i):
    v = s = 0
    while True:
        x = b[i]; i += 1
        v |= (x & 0x7F) << s; s += 7
        if not x & 0x80:
            return v, i


def put(v):
    out = bytearray()
    while True:
        x = v & 0x7F; v >>= 7
        if v == 0:
            out.append(x); return bytes(out)
        out.append(x | 0x80)


def main():
    src, dst = sys.argv[1], sys.argv[2]
    size = int(sys.argv[3]) if len(sys.argv) > 3 else 256
    secs = read_sections(open(src, "rb").read())
    d = dict((t, i) for i, (t, _) in enumerate(secs))
    raw = subprocess.run(["zstd", "-dc"], input=secs[d[b"ATLS"]][1], capture_output=True, check=True).stdout
    runs, i = varint(raw, 0)
    out, texels = bytearray(put(runs)), 0
    for _ in range(runs):
        _, i = varint(raw, i)
        cnt, i = varint(raw, i)
        out += put(size) + put(cnt)
        texels += cnt * size * size
    out += raw[i:]
    secs[d[b"ATLS"]][1] = subprocess.run(["zstd", "-19", "-c"], input=bytes(out), capture_output=True, check=True).stdout
    meta = json.loads(secs[0][1])
    meta["texels"] = texels
    secs[0][1] = json.dumps(meta, separators=(",", ":")).encode()
    out_bytes = write_container(secs)
    open(dst, "wb").write(out_bytes)
    print(f"{dst}: {len(out_bytes)} bytes, {texels} texels")


main()
