#!/usr/bin/env python3
"""AV1 reference rate-distortion curve for a wavetex capture (issue #11, deliverable 5).

Usage:
    python3 scripts/av1_curve.py CAPTURE_DIR [-o curve.json] [--csv curve.csv]
        [--crf 20,28,36] [--cpu-used 1] [--targets DUMP_DIR] [--label TEXT]

What it does, per capture folder (``docs/CAPTURE.md``):

1. Reads every view's UNFILTERED image, in ``capture.json`` order (PNG 8/16 bit, TIFF 8/16 bit,
   OpenEXR), and converts it to 8-bit sRGB exactly as wavetex does (``wavetex-capture``
   ``image.rs``: integer codes -> linear f32 through the sRGB curve or plain scaling as
   ``encoding`` says, EXR always linear; then ``linear_to_srgb8``: clamp, IEC 61966-2-1 curve,
   x255, round half away from zero, NaN -> 0). Gray images are replicated to RGB, alpha ignored.
2. Object masks, the rule of ``wavetex eval`` (``crates/wavetex/src/eval.rs`` ``object_mask``):
   the file ``mask/NAME`` beside the view's image folder (``<image>/../../mask/<image file
   name>``), decoded to 8-bit gray, object where > 127. A view without that file gets the mesh's
   centre-sample silhouette; this script then runs the example
   ``cargo run --release -p wavetex --example eval_targets -- CAPTURE DUMP`` (which calls
   ``wavetex::eval::capture_targets``, the very function eval uses) and reads its masks, or reads
   an existing dump given with ``--targets DUMP``. Every pixel outside the mask is set to black.
3. Encodes the views in order as one AV1 video with libaom, all frames one GOP (one key frame),
   for several CRF values, then decodes it and scores it. The exact command lines::

       ffmpeg -hide_banner -loglevel error -y -f rawvideo -pix_fmt rgb24 -s WxH -r 25 -i - \
           -sws_flags accurate_rnd+full_chroma_int \
           -c:v libaom-av1 -usage good -cpu-used 1 -threads 1 -row-mt 0 -crf CRF -b:v 0 \
           -g N+1 -keyint_min N+1 -lag-in-frames 35 -auto-alt-ref 1 -aq-mode 0 -tune psnr \
           -pix_fmt yuv420p -f ivf OUT.ivf
       ffmpeg -hide_banner -loglevel error -c:v libdav1d -i OUT.ivf \
           -sws_flags accurate_rnd+full_chroma_int -f rawvideo -pix_fmt rgb24 -

   (N = number of views; the frames are piped in as raw RGB.) RGB <-> YUV: swscale, BT.601
   limited range, 4:2:0 (Main profile, what a player decodes). ``full_chroma_int`` matters:
   with swscale's default flags the 4:2:0 round trip alone costs RMSE 2.52 on spot-36
   (1.65 with these flags; 4:4:4 0.62). One thread, so the stream is the same on every run.
   ``--cpu-used``, ``--pix-fmt`` change the two settings worth trying.
4. Bytes = the AV1 OBUs a decoder needs: the IVF container (32-byte file header and 12-byte
   frame headers) is NOT counted, nor the 2-byte temporal-delimiter OBUs (one per frame), which
   a decoder of a stored stream can do without; sequence header, frame headers and tile data
   are counted. ``ivf_bytes`` in the CSV is the whole file.
5. RMSE = sqrt(mean of squared 8-bit sRGB differences over the R, G, B values of the object
   pixels of all views pooled), the definition of ``wavetex eval`` (``eval.rs`` ``score``);
   PSNR = 20 log10(255 / RMSE), capped at 99 dB like ``psnr_from_rmse8``.

Output: JSON in the format ``wavetex eval --reference FILE`` reads (a list of
``{"label", "bytes", "rmse8"}``, one per CRF, ascending bytes), an optional CSV with every
measurement, and on stdout the curve plus the bytes at RMSE 5.0 and 3.3 (``bytes_at_rmse``:
linear interpolation of ln(bytes) against RMSE between the two measured points around the
target; no extrapolation: outside the measured range it reports "not reached").

Validation on ``../shared/fixtures/spot-36`` against ``docs/av1-spot36.json``: see
``docs/av1/README.md``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import shutil
import struct
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
PSNR_CAP_DB = 99.0


class CurveError(Exception):
    """Bad input or a failing tool, with the file and field it concerns."""

    def __init__(self, path: Path | str, what: str, message: str):
        super().__init__(f"{path}: {what}: {message}")


# ---------------------------------------------------------------------------------------------
# Parameters


@dataclass
class Params:
    """Encoder and sweep settings."""

    crfs: list[int] | None = None  # None: automatic sweep covering RMSE ~2..8
    cpu_used: int = 1
    pix_fmt: str = "yuv420p"
    sws_flags: str = "accurate_rnd+full_chroma_int"  # RGB <-> YUV conversion (swscale)
    lag_in_frames: int = 35
    fps: int = 25
    label: str | None = None
    rmse_low: float = 2.0  # the automatic sweep goes down to at most this RMSE ...
    rmse_high: float = 8.0  # ... and up to at least this one
    crf_step: int = 6  # spacing of the automatic sweep
    targets: Path | None = None  # a dump of the eval_targets example (masks)
    extra_args: list[str] = field(default_factory=list)  # more ffmpeg encoder options


# ---------------------------------------------------------------------------------------------
# sRGB conversion, identical to wavetex-capture's image.rs


def srgb_to_linear(v: np.ndarray) -> np.ndarray:
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def linear_to_srgb8(lin: np.ndarray) -> np.ndarray:
    """wavetex's ``linear_to_srgb8`` of f32 values: NaN -> 0, clamp, encode, x255, round."""
    x = np.asarray(lin, dtype=np.float32).astype(np.float64)
    nan = np.isnan(x)
    x = np.clip(np.where(nan, 0.0, x), 0.0, 1.0)
    enc = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)
    # Rust's f64::round rounds half away from zero; every value here is >= 0.
    out = np.floor(enc * 255.0 + 0.5)
    return np.where(nan, 0, out).astype(np.uint8)


_LUTS: dict[tuple[str, int], np.ndarray] = {}


def code_lut(encoding: str, bits: int) -> np.ndarray:
    """8-bit sRGB output for every integer code of a ``bits``-deep image (via the f32 linear
    value, as wavetex computes it)."""
    key = (encoding, bits)
    if key not in _LUTS:
        top = (1 << bits) - 1
        v = np.arange(top + 1, dtype=np.float64) / top
        lin = srgb_to_linear(v) if encoding == "srgb" else v
        _LUTS[key] = linear_to_srgb8(lin.astype(np.float32))
    return _LUTS[key]


# ---------------------------------------------------------------------------------------------
# Image reading


def _png_bit_depth(path: Path) -> int:
    with open(path, "rb") as f:
        head = f.read(26)
    if len(head) < 26 or head[:8] != b"\x89PNG\r\n\x1a\n":
        raise CurveError(path, "unfiltered", "not a PNG file")
    return head[24]


def _read_png(path: Path) -> tuple[np.ndarray, int]:
    """(H x W x C integer array, bit depth)."""
    depth = _png_bit_depth(path)
    if depth == 16:
        import png  # pypng: Pillow reduces 16-bit RGB PNGs to 8 bits

        w, h, rows, info = png.Reader(filename=str(path)).asDirect()
        planes = info["planes"]
        arr = np.vstack([np.asarray(r, dtype=np.uint16) for r in rows]).reshape(h, w, planes)
        return arr, 16
    from PIL import Image

    with Image.open(path) as im:
        if im.mode in ("P", "1"):
            im = im.convert("RGBA" if "transparency" in im.info else "RGB")
        if im.mode not in ("L", "LA", "RGB", "RGBA"):
            raise CurveError(path, "unfiltered", f"unsupported PNG mode {im.mode}")
        arr = np.asarray(im)
    if arr.ndim == 2:
        arr = arr[:, :, None]
    return arr, 8


def _read_tiff(path: Path) -> tuple[np.ndarray, int]:
    import tifffile

    arr = tifffile.imread(str(path))
    if arr.ndim == 2:
        arr = arr[:, :, None]
    if arr.dtype == np.uint8:
        return arr, 8
    if arr.dtype == np.uint16:
        return arr, 16
    if arr.dtype in (np.float32, np.float64):
        return arr.astype(np.float32), 0
    raise CurveError(path, "unfiltered", f"unsupported TIFF sample type {arr.dtype}")


def _read_exr(path: Path) -> np.ndarray:
    import OpenEXR

    with OpenEXR.File(str(path)) as f:
        ch = f.channels()
    if "RGB" in ch:
        return np.asarray(ch["RGB"].pixels, dtype=np.float32)[:, :, :3]
    if "RGBA" in ch:
        return np.asarray(ch["RGBA"].pixels, dtype=np.float32)[:, :, :3]
    names = {k.upper(): k for k in ch}
    if all(c in names for c in "RGB"):
        return np.stack([np.asarray(ch[names[c]].pixels, np.float32) for c in "RGB"], axis=-1)
    for gray in ("Y", "L"):
        if gray in names:
            y = np.asarray(ch[names[gray]].pixels, np.float32)
            return np.repeat(y[:, :, None], 3, axis=2)
    raise CurveError(path, "unfiltered", f"EXR without R, G, B channels (has {sorted(ch)})")


def _rgb(arr: np.ndarray, path: Path) -> np.ndarray:
    c = arr.shape[2]
    if c in (1, 2):
        return np.repeat(arr[:, :, :1], 3, axis=2)
    if c in (3, 4):
        return arr[:, :, :3]
    raise CurveError(path, "unfiltered", f"{c} channels")


def read_srgb8(path: Path, encoding: str) -> np.ndarray:
    """A view image as H x W x 3 uint8 sRGB, exactly wavetex's reference for scoring."""
    if not path.is_file():
        raise CurveError(path, "unfiltered", "file not found")
    suffix = path.suffix.lower()
    try:
        if suffix == ".exr":
            return linear_to_srgb8(_read_exr(path))
        if suffix in (".tif", ".tiff"):
            arr, bits = _read_tiff(path)
        else:
            arr, bits = _read_png(path)
    except CurveError:
        raise
    except Exception as e:  # decoder errors of the reading libraries
        raise CurveError(path, "unfiltered", f"cannot decode: {e}") from e
    arr = _rgb(arr, path)
    if bits == 0:  # float TIFF: linear
        return linear_to_srgb8(arr)
    return code_lut(encoding, bits)[arr]


def read_mask_file(path: Path, width: int, height: int) -> np.ndarray:
    """``image::open(p).to_luma8() > 127``, as eval.rs reads a mask."""
    try:
        if path.suffix.lower() == ".png" and _png_bit_depth(path) == 16:
            arr, _ = _read_png(path)
            arr = ((arr.astype(np.uint32) + 128) // 257).astype(np.uint8)  # u16 -> u8
        else:
            from PIL import Image

            with Image.open(path) as im:
                arr = np.asarray(im.convert("RGBA" if im.mode == "P" else im.mode))
            if arr.dtype != np.uint8:
                raise CurveError(path, "mask", f"unsupported sample type {arr.dtype}")
    except CurveError:
        raise
    except Exception as e:
        raise CurveError(path, "mask", f"cannot decode: {e}") from e
    if arr.ndim == 2:
        luma = arr
    elif arr.shape[2] in (1, 2):
        luma = arr[:, :, 0]
    else:  # the image crate's luma: (2126 R + 7152 G + 722 B) / 10000
        a = arr[:, :, :3].astype(np.uint32)
        luma = (2126 * a[:, :, 0] + 7152 * a[:, :, 1] + 722 * a[:, :, 2]) // 10000
    if luma.shape != (height, width):
        raise CurveError(
            path, "mask", f"{luma.shape[1]}x{luma.shape[0]} but the camera is {width}x{height}"
        )
    return luma > 127


# ---------------------------------------------------------------------------------------------
# Capture


@dataclass
class View:
    name: str
    image: Path
    width: int
    height: int


def load_views(capture: Path) -> tuple[list[View], str]:
    """Views (in capture order) and the encoding of a capture folder."""
    file = capture / "capture.json"
    try:
        spec = json.loads(file.read_text())
    except FileNotFoundError:
        raise CurveError(file, "capture.json", "not found") from None
    except (OSError, ValueError) as e:
        raise CurveError(file, "capture.json", f"cannot parse: {e}") from e
    if not isinstance(spec, dict) or spec.get("format") != "wavetex-capture/1":
        raise CurveError(file, "format", "must be \"wavetex-capture/1\"")
    encoding = spec.get("encoding", "srgb")
    if encoding not in ("srgb", "linear"):
        raise CurveError(file, "encoding", f"{encoding!r}: expected \"srgb\" or \"linear\"")
    views = spec.get("views")
    if not isinstance(views, list) or not views:
        raise CurveError(file, "views", "missing or empty")
    out = []
    for k, v in enumerate(views):
        where = f"views[{k}]"
        try:
            cam = v["camera"]
            w, h = int(cam["width"]), int(cam["height"])
            rel = v["unfiltered"]
        except (KeyError, TypeError, ValueError) as e:
            raise CurveError(file, where, f"missing or invalid field {e}") from None
        if not isinstance(rel, str):
            raise CurveError(file, f"{where}.unfiltered", "not a path")
        out.append(View(str(v.get("name", k)), capture / rel, w, h))
    sizes = {(v.width, v.height) for v in out}
    if len(sizes) != 1:
        raise CurveError(file, "views[].camera", f"views differ in size {sorted(sizes)}: "
                         "one video needs one frame size")
    return out, encoding


def mask_path(image: Path) -> Path:
    """eval.rs ``mask_path``: ``<image folder>/../mask/<image file name>``."""
    return image.parent.parent / "mask" / image.name


def dump_targets(capture: Path, out: Path) -> Path:
    """Runs the eval_targets example (wavetex's own masks) into ``out``."""
    cmd = ["cargo", "run", "--release", "-q", "-p", "wavetex", "--example", "eval_targets",
           "--", str(capture), str(out)]
    try:
        r = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
    except FileNotFoundError:
        raise CurveError(capture, "mask", "no mask files and cargo not found to compute the "
                         "mesh silhouette (give --targets DUMP)") from None
    if r.returncode != 0:
        raise CurveError(capture, "mask", f"eval_targets failed: {r.stderr.strip()}")
    return out


def load_masks(capture: Path, views: list[View], targets: Path | None,
               work: Path) -> tuple[list[np.ndarray], str]:
    """Object masks per view and a note saying where they came from."""
    if targets is None and all(mask_path(v.image).is_file() for v in views):
        return [read_mask_file(mask_path(v.image), v.width, v.height) for v in views], \
            "mask files beside the images"
    if targets is None:
        targets = dump_targets(capture, work / "targets")
        source = "wavetex eval_targets (mask files where present, else mesh silhouette)"
    else:
        source = f"eval_targets dump {targets}"
    listing = targets / "targets.json"
    try:
        entries = json.loads(listing.read_text())["views"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise CurveError(listing, "views", f"cannot read the dump: {e}") from e
    if len(entries) != len(views):
        raise CurveError(listing, "views", f"{len(entries)} views but the capture has "
                         f"{len(views)}")
    masks = []
    for v, e in zip(views, entries):
        if e.get("name") != v.name:
            raise CurveError(listing, "views[].name", f"{e.get('name')!r} but the capture "
                             f"has {v.name!r} here")
        masks.append(read_mask_file(targets / "mask" / e["file"], v.width, v.height))
    return masks, source


# ---------------------------------------------------------------------------------------------
# AV1


def require_ffmpeg() -> None:
    """Raises CurveError unless ffmpeg with the libaom encoder and an AV1 decoder is present."""
    if shutil.which("ffmpeg") is None:
        raise CurveError("ffmpeg", "PATH", "not found (Debian: apt-get install ffmpeg)")
    r = subprocess.run(["ffmpeg", "-hide_banner", "-encoders"], capture_output=True, text=True)
    if "libaom-av1" not in r.stdout:
        raise CurveError("ffmpeg", "encoders", "no libaom-av1 encoder")
    r = subprocess.run(["ffmpeg", "-hide_banner", "-decoders"], capture_output=True, text=True)
    if "libdav1d" not in r.stdout and "libaom-av1" not in r.stdout:
        raise CurveError("ffmpeg", "decoders", "no AV1 decoder (libdav1d or libaom-av1)")


def _decoder() -> str:
    r = subprocess.run(["ffmpeg", "-hide_banner", "-decoders"], capture_output=True, text=True)
    return "libdav1d" if "libdav1d" in r.stdout else "libaom-av1"


def encode_command(width: int, height: int, frames: int, crf: int, out: Path,
                   p: Params) -> list[str]:
    gop = str(frames + 1)  # longer than the sequence: one key frame, one GOP
    return [
        "ffmpeg", "-hide_banner", "-loglevel", "error", "-y",
        "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{width}x{height}", "-r", str(p.fps),
        "-i", "-", "-sws_flags", p.sws_flags,
        "-c:v", "libaom-av1", "-usage", "good", "-cpu-used", str(p.cpu_used),
        "-threads", "1", "-row-mt", "0",
        "-crf", str(crf), "-b:v", "0", "-g", gop, "-keyint_min", gop,
        "-lag-in-frames", str(p.lag_in_frames), "-auto-alt-ref", "1", "-aq-mode", "0",
        "-tune", "psnr", *p.extra_args,
        "-pix_fmt", p.pix_fmt, "-f", "ivf", str(out),
    ]


def decode_command(ivf: Path, p: Params) -> list[str]:
    return ["ffmpeg", "-hide_banner", "-loglevel", "error", "-c:v", _decoder(), "-i", str(ivf),
            "-sws_flags", p.sws_flags, "-f", "rawvideo", "-pix_fmt", "rgb24", "-"]


def _leb128(buf: bytes, pos: int) -> tuple[int, int]:
    value = 0
    for i in range(8):
        if pos >= len(buf):
            raise ValueError("truncated leb128")
        b = buf[pos]
        pos += 1
        value |= (b & 0x7F) << (7 * i)
        if not b & 0x80:
            return value, pos
    raise ValueError("leb128 longer than 8 bytes")


def ivf_stream_bytes(path: Path) -> tuple[int, int, int, int]:
    """(OBU bytes without temporal delimiters and padding, frames, sequence-header OBUs, whole
    file bytes) of an IVF file."""
    data = path.read_bytes()
    if len(data) < 32 or data[:4] != b"DKIF":
        raise CurveError(path, "ivf", "not an IVF file")
    header_len = struct.unpack_from("<H", data, 6)[0]
    pos, frames, coded, seq_headers = header_len, 0, 0, 0
    while pos + 12 <= len(data):
        size = struct.unpack_from("<I", data, pos)[0]
        payload = data[pos + 12:pos + 12 + size]
        if len(payload) != size:
            raise CurveError(path, "ivf", f"frame {frames} truncated")
        pos += 12 + size
        frames += 1
        q = 0
        while q < len(payload):
            start = q
            h = payload[q]
            obu_type = (h >> 3) & 0xF
            q += 2 if (h >> 2) & 1 else 1
            if not (h >> 1) & 1:
                raise CurveError(path, "obu", "OBU without size field")
            try:
                n, q = _leb128(payload, q)
            except ValueError as e:
                raise CurveError(path, "obu", str(e)) from None
            q += n
            if obu_type == 1:
                seq_headers += 1
            if obu_type not in (2, 15):  # temporal delimiter, padding
                coded += q - start
    return coded, frames, seq_headers, len(data)


@dataclass
class Point:
    crf: int
    bytes: int
    rmse8: float
    psnr: float
    ivf_bytes: int
    frames: int
    sequence_headers: int  # libaom repeats it at every key frame: 1 = one GOP


def psnr_from_rmse8(rmse: float) -> float:
    if rmse <= 0.0:
        return PSNR_CAP_DB
    return min(20.0 * math.log10(255.0 / rmse), PSNR_CAP_DB)


def pooled_rmse(decoded: np.ndarray, reference: np.ndarray, masks: np.ndarray) -> float:
    """RMSE over the R, G, B values of every object pixel of every view (eval.rs ``score``)."""
    d = decoded.astype(np.float64) - reference.astype(np.float64)
    se = float(np.sum((d * d)[masks]))
    n = int(masks.sum()) * 3
    return math.sqrt(se / n) if n else 0.0


def code_point(frames: np.ndarray, reference: np.ndarray, masks: np.ndarray, crf: int,
               p: Params, work: Path) -> Point:
    """Encodes the masked frames at one CRF, decodes and scores them."""
    n, h, w, _ = frames.shape
    ivf = work / f"crf{crf:02d}.ivf"
    enc = subprocess.run(encode_command(w, h, n, crf, ivf, p), input=frames.tobytes(),
                         capture_output=True)
    if enc.returncode != 0:
        raise CurveError(ivf, "ffmpeg encode", enc.stderr.decode(errors="replace").strip())
    dec = subprocess.run(decode_command(ivf, p), capture_output=True)
    if dec.returncode != 0:
        raise CurveError(ivf, "ffmpeg decode", dec.stderr.decode(errors="replace").strip())
    got = np.frombuffer(dec.stdout, dtype=np.uint8)
    if got.size != frames.size:
        raise CurveError(ivf, "decoded frames", f"{got.size // (h * w * 3)} frames, expected {n}")
    coded, nframes, seq, total = ivf_stream_bytes(ivf)
    if nframes != n:
        raise CurveError(ivf, "ivf frames", f"{nframes} frames, expected {n}")
    rmse = pooled_rmse(got.reshape(frames.shape), reference, masks)
    return Point(crf, coded, rmse, psnr_from_rmse8(rmse), total, nframes, seq)


def auto_crfs(measure, p: Params) -> list[Point]:
    """A CRF sweep covering RMSE p.rmse_low..p.rmse_high: steps of p.crf_step from CRF 32 down
    until RMSE <= rmse_low (or CRF 0), and up until RMSE >= rmse_high (or CRF 63)."""
    pts = {32: measure(32)}
    crf = 32
    while pts[crf].rmse8 > p.rmse_low and crf > 0:
        crf = max(0, crf - p.crf_step)
        pts[crf] = measure(crf)
    crf = 32
    while pts[crf].rmse8 < p.rmse_high and crf < 63:
        crf = min(63, crf + p.crf_step)
        pts[crf] = measure(crf)
    return [pts[c] for c in sorted(pts)]


def prepare(capture: Path, p: Params, work: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """(masked frames, 8-bit references, masks, mask source) of a capture, N x H x W (x 3)."""
    views, encoding = load_views(capture)
    masks, source = load_masks(capture, views, p.targets, work)
    reference = np.stack([read_srgb8(v.image, encoding) for v in views])
    for v, r in zip(views, reference):
        if r.shape[:2] != (v.height, v.width):
            raise CurveError(v.image, "unfiltered",
                             f"{r.shape[1]}x{r.shape[0]} but the camera is {v.width}x{v.height}")
    m = np.stack(masks)
    frames = np.where(m[:, :, :, None], reference, 0).astype(np.uint8)
    return frames, reference, m, source


def prepare_dump(dump: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """Frames, references and masks of a dump (``targets.json``, ``ref/``, ``mask/``), as the
    eval_targets and texel_video examples write it: the frames are the 8-bit ``ref`` images."""
    listing = dump / "targets.json"
    try:
        entries = json.loads(listing.read_text())["views"]
        files = [(str(e["file"]), int(e["width"]), int(e["height"])) for e in entries]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise CurveError(listing, "views", f"cannot read the dump: {e}") from e
    if not files:
        raise CurveError(listing, "views", "empty")
    if len({(w, h) for _, w, h in files}) != 1:
        raise CurveError(listing, "views[].width", "frames differ in size")
    refs, masks = [], []
    for f, w, h in files:
        r = read_srgb8(dump / "ref" / f, "srgb")
        if r.shape[:2] != (h, w):
            raise CurveError(dump / "ref" / f, "ref", f"not {w}x{h}")
        refs.append(r)
        masks.append(read_mask_file(dump / "mask" / f, w, h))
    reference, m = np.stack(refs), np.stack(masks)
    frames = np.where(m[:, :, :, None], reference, 0).astype(np.uint8)
    return frames, reference, m, f"dump {dump}"


def av1_curve(capture: Path | None, p: Params | None = None,
              dump: Path | None = None) -> tuple[list[Point], str]:
    """The AV1 curve of a capture (or of a dump's frames): points in ascending CRF, and where
    the masks came from."""
    p = p or Params()
    require_ffmpeg()
    with tempfile.TemporaryDirectory(prefix="av1_curve_") as tmp:
        work = Path(tmp)
        if dump is not None:
            frames, reference, masks, source = prepare_dump(dump)
        elif capture is not None:
            frames, reference, masks, source = prepare(capture, p, work)
        else:
            raise CurveError("av1_curve", "capture", "neither a capture nor a dump given")

        def measure(crf: int) -> Point:
            pt = code_point(frames, reference, masks, crf, p, work)
            print(f"  crf {crf:2d}: {pt.bytes:8d} B  rmse {pt.rmse8:.3f}  psnr {pt.psnr:.2f} dB",
                  file=sys.stderr)
            return pt

        if p.crfs:
            pts = [measure(c) for c in sorted(set(p.crfs))]
        else:
            pts = auto_crfs(measure, p)
    return pts, source


def bytes_at_rmse(points: list[tuple[float, float]], rmse: float) -> float | None:
    """Bytes at ``rmse`` on a curve of (bytes, rmse8) points: ln(bytes) linear in RMSE between
    the two measured points that bracket it; None outside the measured RMSE range."""
    pts = sorted((float(r), float(b)) for b, r in points)
    for (r0, b0), (r1, b1) in zip(pts, pts[1:]):
        if r0 <= rmse <= r1:
            if r1 == r0:
                return min(b0, b1)
            t = (rmse - r0) / (r1 - r0)
            return math.exp(math.log(b0) + t * (math.log(b1) - math.log(b0)))
    if pts and any(r == rmse for r, _ in pts):
        return min(b for r, b in pts if r == rmse)
    return None


# ---------------------------------------------------------------------------------------------
# Output


def write_atomic(path: Path, text: str) -> None:
    """Temporary file in the target folder, fsync, rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def reference_json(points: list[Point], label: str) -> str:
    """The curve as ``wavetex eval --reference`` reads it, ascending bytes."""
    rows = [{"label": label, "bytes": pt.bytes, "rmse8": round(pt.rmse8, 4)}
            for pt in sorted(points, key=lambda q: q.bytes)]
    return "[\n" + ",\n".join("  " + json.dumps(r) for r in rows) + "\n]\n"


def points_csv(points: list[Point]) -> str:
    from io import StringIO

    s = StringIO()
    w = csv.writer(s, lineterminator="\n")
    w.writerow(["crf", "bytes", "ivf_bytes", "frames", "sequence_headers", "rmse8", "psnr_db"])
    for pt in points:
        w.writerow([pt.crf, pt.bytes, pt.ivf_bytes, pt.frames, pt.sequence_headers,
                    f"{pt.rmse8:.4f}", f"{pt.psnr:.3f}"])
    return s.getvalue()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("capture", type=Path, nargs="?", help="capture folder (with capture.json)")
    ap.add_argument("--dump", type=Path, help="code the frames of a dump instead (targets.json, "
                    "ref/, mask/: e.g. the texel_video example's atlas sheets)")
    ap.add_argument("-o", "--output", type=Path, help="reference JSON for wavetex eval")
    ap.add_argument("--csv", type=Path, help="CSV with every measurement")
    ap.add_argument("--crf", help="comma-separated CRF values (default: automatic sweep "
                    "covering RMSE 2..8 from CRF 32 in steps of --crf-step)")
    ap.add_argument("--crf-step", type=int, default=Params.crf_step,
                    help="CRF spacing of the automatic sweep")
    ap.add_argument("--cpu-used", type=int, default=Params.cpu_used)
    ap.add_argument("--pix-fmt", default=Params.pix_fmt, help="yuv420p (default) or yuv444p")
    ap.add_argument("--label", help="curve label (default: 'AV1 (libaom, N views)')")
    ap.add_argument("--targets", type=Path, help="dump of the eval_targets example to take the "
                    "masks from")
    ap.add_argument("--at", default="5.0,3.3", help="RMSE values to report bytes at")
    a = ap.parse_args(argv)
    if not 1 <= a.crf_step <= 63:
        print("error: --crf-step: must be in 1..63", file=sys.stderr)
        return 1
    p = Params(cpu_used=a.cpu_used, pix_fmt=a.pix_fmt, label=a.label, targets=a.targets,
               crf_step=a.crf_step)
    try:
        if a.crf:
            try:
                p.crfs = [int(c) for c in a.crf.split(",")]
            except ValueError:
                raise CurveError("--crf", "value", f"{a.crf!r}: expected integers") from None
            if any(not 0 <= c <= 63 for c in p.crfs):
                raise CurveError("--crf", "value", "CRF must be in 0..63")
        try:
            at = [float(x) for x in a.at.split(",")]
        except ValueError:
            raise CurveError("--at", "value", f"{a.at!r}: expected numbers") from None
        if (a.capture is None) == (a.dump is None):
            raise CurveError("arguments", "capture", "give a capture folder or --dump DIR")
        points, source = av1_curve(a.capture, p, dump=a.dump)
        nviews = points[0].frames
        label = p.label or f"AV1 (libaom, {nviews} views)"
        print(f"capture {a.capture or a.dump}: {nviews} views, masks: {source}")
        print(f"{'crf':>4} {'bytes':>9} {'rmse8':>8} {'psnr':>7}")
        for pt in points:
            print(f"{pt.crf:4d} {pt.bytes:9d} {pt.rmse8:8.3f} {pt.psnr:7.2f}")
        pairs = [(pt.bytes, pt.rmse8) for pt in points]
        for r in at:
            b = bytes_at_rmse(pairs, r)
            print(f"bytes at RMSE {r}: " + (f"{b:.0f}" if b is not None else "not reached"))
        if a.output:
            write_atomic(a.output, reference_json(points, label))
        if a.csv:
            write_atomic(a.csv, points_csv(points))
    except CurveError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
