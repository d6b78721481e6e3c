#!/usr/bin/env python3
"""Rewrites the `format` key of model files' META to the current model format, CRCs recomputed,
so seeds and regression inputs keep reaching the section decoders after a format bump (the
decoders of the other sections are unchanged by a bump that only changes a channel's meaning).

    python3 fuzz/bump_format.py wavetex-model/3 FILE.wtex...
"""
import json, struct, sys, zlib


def main():
    fmt, files = sys.argv[1], sys.argv[2:]
    for path in files:
        b = open(path, "rb").read()
        n = struct.unpack_from("<I", b, 8)[0]
        secs = []
        for k in range(n):
            tag, off, ln, _ = struct.unpack_from("<4sQQI", b, 12 + 24 * k)
            secs.append([tag, b[off:off + ln]])
        meta = json.loads(secs[0][1])
        meta["format"] = fmt
        secs[0][1] = json.dumps(meta, separators=(",", ":")).encode()
        head = bytearray(b"WTEX" + struct.pack("<HHI", 1, 0, n))
        off = 12 + 24 * n + 4
        for tag, data in secs:
            head += tag + struct.pack("<QQI", off, len(data), zlib.crc32(data))
            off += len(data)
        head += struct.pack("<I", zlib.crc32(bytes(head)))
        open(path, "wb").write(bytes(head) + b"".join(s[1] for s in secs))
        print(f"{path}: {fmt}")


main()
