#!/usr/bin/env python3
"""Where the checkerboard photographs put their corners, measured without a corner detector.

Usage: calib_truth_check.py FIXTURE_DIR [BLUR_SIGMA [HALF_WINDOW]]   (defaults 0.4, 5)

FIXTURE_DIR holds `calib.json`, `calib/boardNN.png` and `truth.json` (`calibration`: fx, fy, cx,
cy, k1, k2 in OpenCV's convention and each board's `board_to_camera`), as
`../shared/fixtures/spot-scans` does. Each board is rendered from `truth.json` alone (8 x 8
sub-samples per pixel, box filter, a Gaussian blur of BLUR_SIGMA pixels in linear light, sRGB),
and the photograph is registered to that rendering around every inner corner: the
least-squares shift, gain and offset of a (2 HALF_WINDOW + 1)^2 window, linearized on the
rendering's gradient. A photograph made with truth.json's model gives shifts of zero whatever
the blur; the mean radial shift by distance from the principal point is what the photographs
say the truth projections miss. The registered corners are then calibrated (Gauss-Newton over
fx, fy, cx, cy, k1, k2 and every board's pose, started at the truth), with k2 free and held at
0: what an unbiased corner detector would give on these images.

Needs numpy and Pillow (scripts/requirements.txt).
"""
import json
import sys

import numpy as np
from numpy.fft import fft2, ifft2
from PIL import Image

SS = 8  # sub-samples per pixel axis of the rendering


def srgb(lin):
    lin = np.clip(lin, 0.0, 1.0)
    return np.where(lin <= 0.0031308, 12.92 * lin, 1.055 * lin ** (1 / 2.4) - 0.055) * 255


def blur(a, sigma):
    if sigma <= 0:
        return a
    h, w = a.shape
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.fftfreq(w)[None, :]
    return np.real(ifft2(fft2(a) * np.exp(-2 * (np.pi * sigma) ** 2 * (fx**2 + fy**2))))


def project(k, rot, t, pts):
    fx, fy, cx, cy, k1, k2 = k
    p = pts @ rot.T + t
    x, y = p[:, 0] / p[:, 2], p[:, 1] / p[:, 2]
    r2 = x * x + y * y
    f = 1 + k1 * r2 + k2 * r2 * r2
    return np.stack([fx * x * f + cx, fy * y * f + cy], 1)


def rodrigues(w):
    th = np.linalg.norm(w)
    if th < 1e-12:
        return np.eye(3)
    k = w / th
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(th) * kx + (1 - np.cos(th)) * kx @ kx


def render(k, rot, t, cols, rows, sq, w, h, sigma):
    """Linear coverage of the white squares (and the white surround), blurred, in sRGB."""
    fx, fy, cx, cy, k1, k2 = k
    s = (np.arange(SS) + 0.5) / SS - 0.5
    v, u, sy, sx = np.meshgrid(np.arange(h), np.arange(w), s, s, indexing="ij")
    xd, yd = (u + sx - cx) / fx, (v + sy - cy) / fy
    x, y = xd.copy(), yd.copy()
    for _ in range(20):  # undistort by fixed point
        r2 = x * x + y * y
        f = 1 + k1 * r2 + k2 * r2 * r2
        x, y = x + (xd - x * f), y + (yd - y * f)
    d = np.stack([x, y, np.ones_like(x)], -1)
    n = rot[:, 2]
    q = (d * ((n @ t) / (d @ n))[..., None] - t) @ rot  # board-plane coordinates
    bx, by = q[..., 0] / sq, q[..., 1] / sq
    inside = (bx >= -1) & (by >= -1) & (bx <= cols) & (by <= rows)
    white = np.where(inside, ((np.floor(bx) + np.floor(by)) % 2 == 0) * 1.0, 1.0)
    return srgb(blur(white.mean(axis=(2, 3)), sigma) * 0.8228)


def main():
    d = sys.argv[1]
    sigma = float(sys.argv[2]) if len(sys.argv) > 2 else 0.4
    half = int(sys.argv[3]) if len(sys.argv) > 3 else 5
    calib = json.load(open(f"{d}/calib.json"))
    cols, rows = calib["checkerboard"]["inner_corners"]
    sq = calib["checkerboard"]["square_m"]
    truth = json.load(open(f"{d}/truth.json"))["calibration"]
    k0 = np.array([truth[n] for n in ["fx", "fy", "cx", "cy", "k1", "k2"]])
    grid = np.array([[i * sq, j * sq, 0.0] for j in range(rows) for i in range(cols)])
    boards = []  # (rot, t, board points, truth projections, registered corners)
    for b, name in enumerate(calib["images"]):
        m = np.array(truth["boards"][b]["board_to_camera"])
        rot, t = m[:3, :3], m[:3, 3]
        img = np.asarray(Image.open(f"{d}/{name}").convert("L")).astype(float)
        h, w = img.shape
        mine = render(k0, rot, t, cols, rows, sq, w, h, sigma)
        gy, gx = np.gradient(mine)
        pts, tru, reg = [], [], []
        for q, (pu, pv) in zip(grid, project(k0, rot, t, grid)):
            iu, iv = int(round(pu)), int(round(pv))
            if iu - half < 1 or iv - half < 1 or iu + half >= w - 1 or iv + half >= h - 1:
                continue
            win = (slice(iv - half, iv + half + 1), slice(iu - half, iu + half + 1))
            a = np.stack(
                [mine[win].ravel(), -gx[win].ravel(), -gy[win].ravel(), np.ones(gx[win].size)], 1
            )
            c = np.linalg.lstsq(a, img[win].ravel(), rcond=None)[0]
            pts.append(q)
            tru.append((pu, pv))
            reg.append((pu + c[1] / c[0], pv + c[2] / c[0]))
        boards.append((rot, t, np.array(pts), np.array(tru), np.array(reg)))
    tru = np.vstack([b[3] for b in boards])
    shift = np.vstack([b[4] for b in boards]) - tru
    rv = tru - k0[2:4]
    rad = np.linalg.norm(rv, axis=1)
    radial = (shift * rv).sum(1) / np.maximum(rad, 1e-9)
    print(f"blur {sigma} px, window {2 * half + 1} px: {len(tru)} corners, "
          f"mean shift ({shift[:, 0].mean():+.4f}, {shift[:, 1].mean():+.4f}) px, "
          f"rms {np.sqrt((shift ** 2).sum(1).mean()):.4f} px")
    for lo in range(0, 240, 40):
        sel = (rad >= lo) & (rad < lo + 40)
        if sel.any():
            print(f"  radius {lo}-{lo + 40} px: mean radial shift {radial[sel].mean():+.4f} px "
                  f"({sel.sum()} corners)")
    for nk in (6, 5):
        x = np.concatenate([k0[:nk], np.zeros(6 * len(boards))])

        def resid(x):
            k = np.concatenate([x[:nk], np.zeros(6 - nk)])
            out = []
            for i, (rot, t, pts, _, reg) in enumerate(boards):
                p = x[nk + 6 * i:nk + 6 * i + 6]
                out.append((project(k, rodrigues(p[:3]) @ rot, t + p[3:], pts) - reg).ravel())
            return np.concatenate(out)

        for _ in range(8):
            r = resid(x)
            jac = np.zeros((len(r), len(x)))
            for c in range(len(x)):
                e = np.zeros(len(x))
                e[c] = 1e-6 * max(abs(x[c]), 1e-2)
                jac[:, c] = (resid(x + e) - resid(x - e)) / (2 * e[c])
            x = x - np.linalg.lstsq(jac, r, rcond=None)[0]
        r = resid(x)
        e = np.concatenate([x[:nk], np.zeros(6 - nk)]) - k0
        print(f"  calibrated on the registered corners, k2 {'free' if nk == 6 else 'held at 0'}: "
              f"rms {np.sqrt((r ** 2).sum() / (len(r) / 2)):.4f} px, fx {100 * e[0] / k0[0]:+.4f}% "
              f"fy {100 * e[1] / k0[1]:+.4f}% cx {e[2]:+.3f} cy {e[3]:+.3f} px "
              f"k1 {e[4]:+.4f} k2 {e[5]:+.4f} (errors against truth.json)")


if __name__ == "__main__":
    main()
