"""Tests of scripts/av1_curve.py on tiny synthetic captures written here (seeded numpy).

Run: ``python3 -m pytest scripts/test_av1_curve.py`` or ``python3 scripts/test_av1_curve.py``.
The tests that encode skip with a message when ffmpeg or its libaom encoder is absent.
"""

from __future__ import annotations

import json
import math
import shutil
import struct
import sys
import tempfile
import unittest
from pathlib import Path

import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parent))
import av1_curve as av1  # noqa: E402


def ffmpeg_missing() -> str | None:
    try:
        av1.require_ffmpeg()
    except av1.CurveError as e:
        return f"skipped: {e}"
    return None


def write_capture(root: Path, views: int = 6, size: int = 48, seed: int = 7,
                  masks: bool = True) -> Path:
    """A turntable-like capture: a textured disc that moves a little from view to view, 8-bit
    sRGB PNGs, a mask per view (the disc), a noisy background outside it."""
    rng = np.random.default_rng(seed)
    for sub in ("unfiltered", "filtered", "mask"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float64)
    texture = rng.uniform(0, 1, (size, size, 3))
    spec = {"format": "wavetex-capture/1", "mesh": "mesh.obj", "encoding": "srgb",
            "filtered_gain": [1, 1, 1], "views": []}
    for k in range(views):
        cx = size / 2 + 2 * math.sin(k)
        disc = (xx - cx) ** 2 + (yy - size / 2) ** 2 < (0.35 * size) ** 2
        shade = 0.5 + 0.4 * np.cos((xx - cx) / size * 6 + k)[:, :, None]
        img = 255 * (0.6 * shade + 0.4 * np.roll(texture, k, axis=1))
        img = np.where(disc[:, :, None], img, rng.uniform(0, 255, (size, size, 3)))
        img = np.clip(img, 0, 254).astype(np.uint8)
        name = f"{k:03d}"
        Image.fromarray(img).save(root / "unfiltered" / f"{name}.png")
        Image.fromarray(img).save(root / "filtered" / f"{name}.png")
        if masks:
            Image.fromarray((disc * 255).astype(np.uint8)).save(root / "mask" / f"{name}.png")
        spec["views"].append({
            "name": name,
            "camera": {"width": size, "height": size, "fx": 50, "fy": 50, "cx": size / 2,
                       "cy": size / 2, "world_to_camera": np.eye(4).tolist()},
            "light": {"type": "point", "position": [0, 0, 0]},
            "unfiltered": f"unfiltered/{name}.png", "filtered": f"filtered/{name}.png",
        })
    (root / "capture.json").write_text(json.dumps(spec))
    return root


class Conversions(unittest.TestCase):
    def test_srgb8_of_8bit_codes_is_identity(self):
        lut = av1.code_lut("srgb", 8)
        self.assertTrue(np.array_equal(lut, np.arange(256, dtype=np.uint8)))

    def test_16bit_srgb_and_linear_codes(self):
        srgb = av1.code_lut("srgb", 16)
        self.assertEqual(srgb[0], 0)
        self.assertEqual(srgb[65535], 255)
        self.assertEqual(srgb[257 * 100], 100)  # an exact 8-bit code survives
        lin = av1.code_lut("linear", 16)
        # linear 0.5 is sRGB 0.7354 -> 187.5 -> rounded half away from zero to 188
        self.assertEqual(lin[32768], av1.linear_to_srgb8(np.float32(32768 / 65535)))
        self.assertIn(int(lin[32768]), (187, 188))
        self.assertTrue(np.all(np.diff(lin.astype(int)) >= 0))

    def test_linear_to_srgb8_edge_values(self):
        v = np.array([np.nan, -1.0, 0.0, 1.0, 2.0, np.inf], dtype=np.float32)
        self.assertEqual(av1.linear_to_srgb8(v).tolist(), [0, 0, 0, 255, 255, 255])

    def test_16bit_png_reads_all_bits(self):
        with tempfile.TemporaryDirectory() as tmp:
            import png

            path = Path(tmp) / "x.png"
            rows = [[0, 1000, 65535, 257 * 200, 30000, 12]]
            with open(path, "wb") as f:
                png.Writer(2, 1, greyscale=False, bitdepth=16).write(f, rows)
            got = av1.read_srgb8(path, "srgb")
            want = av1.code_lut("srgb", 16)[np.array(rows[0]).reshape(1, 2, 3)]
            self.assertTrue(np.array_equal(got, want))
            self.assertEqual(got[0, 1, 0], 200)


class Bytes(unittest.TestCase):
    def test_bytes_at_rmse_interpolates_log_bytes(self):
        pts = [(1000, 6.0), (4000, 2.0), (2000, 4.0)]
        self.assertAlmostEqual(av1.bytes_at_rmse(pts, 3.0), math.sqrt(2000 * 4000), places=6)
        self.assertAlmostEqual(av1.bytes_at_rmse(pts, 4.0), 2000, places=6)
        self.assertIsNone(av1.bytes_at_rmse(pts, 1.0))
        self.assertIsNone(av1.bytes_at_rmse(pts, 7.0))

    def test_ivf_counting_skips_headers_and_temporal_delimiters(self):
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "s.ivf"
            head = b"DKIF" + struct.pack("<HHIHHIIII", 0, 32, 0x31305641, 8, 8, 25, 1, 2, 0)
            td = bytes([0x12, 0x00])
            seq = bytes([0x0A, 0x03, 1, 2, 3])  # sequence header, 3 payload bytes
            frame = bytes([0x32, 0x81, 0x01]) + bytes(129)  # frame OBU, leb128 size 129
            body = b""
            for payload in (td + seq + frame, td + frame):
                body += struct.pack("<IQ", len(payload), 0) + payload
            path.write_bytes(head + body)
            coded, frames, seqs, total = av1.ivf_stream_bytes(path)
            self.assertEqual(frames, 2)
            self.assertEqual(seqs, 1)
            self.assertEqual(coded, len(seq) + 2 * len(frame))
            self.assertEqual(total, len(head) + len(body))


class BadInput(unittest.TestCase):
    def test_errors_name_file_and_field(self):
        with tempfile.TemporaryDirectory() as tmp:
            root = Path(tmp)
            with self.assertRaisesRegex(av1.CurveError, "capture.json.*not found"):
                av1.load_views(root)
            (root / "capture.json").write_text('{"format": "wavetex-capture/1", "views": []}')
            with self.assertRaisesRegex(av1.CurveError, "capture.json: views"):
                av1.load_views(root)
            write_capture(root, views=2, size=16)
            (root / "unfiltered" / "001.png").write_bytes(b"\x89PNG\r\n\x1a\nbroken")
            views, enc = av1.load_views(root)
            with self.assertRaisesRegex(av1.CurveError, "001.png: unfiltered"):
                av1.read_srgb8(views[1].image, enc)
            bad = Path(tmp) / "mask" / "000.png"
            Image.fromarray(np.zeros((8, 8), np.uint8)).save(bad)
            with self.assertRaisesRegex(av1.CurveError, "000.png: mask: 8x8 but the camera"):
                av1.read_mask_file(bad, 16, 16)


@unittest.skipIf(ffmpeg_missing() is not None, ffmpeg_missing() or "")
class Curve(unittest.TestCase):
    CRFS = [12, 30, 50]

    def curve(self, root: Path) -> list[av1.Point]:
        pts, source = av1.av1_curve(root, av1.Params(crfs=self.CRFS))
        self.assertEqual(source, "mask files beside the images")
        return pts

    def test_rmse_falls_as_rate_rises_and_mask_is_honoured(self):
        with tempfile.TemporaryDirectory() as tmp:
            root = write_capture(Path(tmp) / "cap")
            pts = self.curve(root)
            self.assertEqual([p.crf for p in pts], self.CRFS)
            self.assertEqual({p.frames for p in pts}, {6})
            self.assertEqual({p.sequence_headers for p in pts}, {1})  # one key frame, one GOP
            by_bytes = sorted(pts, key=lambda p: p.bytes)
            self.assertEqual([p.crf for p in by_bytes], sorted(self.CRFS, reverse=True))
            rmses = [p.rmse8 for p in by_bytes]
            self.assertTrue(all(a > b for a, b in zip(rmses, rmses[1:])), rmses)
            for p in pts:
                self.assertAlmostEqual(p.psnr, 20 * math.log10(255 / p.rmse8), places=9)
                self.assertGreater(p.ivf_bytes, p.bytes)

            # A pixel outside every mask changed: same frames, same stream, same score.
            mask0 = np.asarray(Image.open(root / "mask" / "000.png")) > 127
            y, x = np.argwhere(~mask0)[0]
            path = root / "unfiltered" / "000.png"
            img = np.asarray(Image.open(path)).copy()
            img[y, x] = 255 - img[y, x]
            Image.fromarray(img).save(path)
            outside = self.curve(root)
            self.assertEqual([(p.bytes, p.rmse8) for p in outside],
                             [(p.bytes, p.rmse8) for p in pts])

            # A pixel inside the mask changed: the score moves (the check above can fail).
            y, x = np.argwhere(mask0)[len(np.argwhere(mask0)) // 2]
            img[y, x] = 255 - img[y, x]
            Image.fromarray(img).save(path)
            inside = self.curve(root)
            self.assertNotEqual([p.rmse8 for p in inside], [p.rmse8 for p in pts])

    def test_reference_json_reads_as_eval_expects(self):
        with tempfile.TemporaryDirectory() as tmp:
            root = write_capture(Path(tmp) / "cap", views=3, size=32)
            pts = self.curve(root)
            out = Path(tmp) / "out" / "curve.json"
            av1.write_atomic(out, av1.reference_json(pts, "AV1 test"))
            rows = json.loads(out.read_text())
            self.assertEqual(len(rows), len(self.CRFS))
            for r in rows:
                self.assertEqual(set(r), {"label", "bytes", "rmse8"})
                self.assertIsInstance(r["bytes"], int)
                self.assertEqual(r["label"], "AV1 test")
            self.assertEqual([r["bytes"] for r in rows], sorted(r["bytes"] for r in rows))
            self.assertEqual(list(out.parent.iterdir()), [out])  # no temporary left

    def test_missing_masks_need_wavetex(self):
        with tempfile.TemporaryDirectory() as tmp:
            root = write_capture(Path(tmp) / "cap", views=2, size=16, masks=False)
            shutil.rmtree(root / "mask")
            dump = Path(tmp) / "dump"
            # A dump whose view names disagree with the capture is refused, naming the field.
            (dump / "mask").mkdir(parents=True)
            (dump / "targets.json").write_text(json.dumps({"views": [
                {"name": "x", "file": "a.png"}, {"name": "y", "file": "b.png"}]}))
            with self.assertRaisesRegex(av1.CurveError, r"targets.json: views\[\].name"):
                av1.av1_curve(root, av1.Params(crfs=[40], targets=dump))


if __name__ == "__main__":
    unittest.main()
