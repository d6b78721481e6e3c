#!/usr/bin/env python3
"""Rewrites the `format` key of model files' META to the current model format, CRCs recomputed,
so seeds and regression inputs keep reaching the section decoders after a format bump (the
decoders of the other sections are unchanged by a bump that only changes a channel's meaning).

    python3 fuzz/bump_format.py wavetex-model/3 FILE.wtex...
"""
import json, os, sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from wtex import read_sections, write_container  # noqa: E402


def main():
    fmt, files = sys.argv[1], sys.argv[2:]
    for path in files:
        secs = read_sections(open(path, "rb").read())
        meta = json.loads(secs[0][1])
        meta["format"] = fmt
        secs[0][1] = json.dumps(meta, separators=(",", ":")).encode()
        open(path, "wb").write(write_container(secs))
        print(f"{path}: {fmt}")


main()
