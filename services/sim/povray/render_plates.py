#!/usr/bin/python3
"""Renders MechaTag plates with POV-Ray (mechatag_plate.pov) at seeded poses
in the paper's sweep ranges and writes them in the development sample's
layout: CASE/NNN.png, truth.json and camera.yaml (the calibration handed to
the detector, slightly off the true camera as in the sample's README).

POV-Ray renders a pinhole image (a margin around the frame, 16-bit); this
script defocuses it by the plate's distance and maps it through the true
lens (OpenCV's k1 k2 p1 p2 model): each output pixel is undistorted and the
pinhole render sampled there. Truth is the true lens's projection of each
hole's top rim centre; the rim ellipse is fitted to projected rim points.

Needs povray and Debian's python3-numpy and python3-pil (hence the
interpreter's path: a virtualenv's python3 may lack them).
"""
import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from PIL import Image

HERE = os.path.dirname(os.path.abspath(__file__))
SCENE = os.path.join(HERE, "mechatag_plate.pov")
CASES = ["PTNI", "PTI", "PBNI", "PBI", "STNI", "STI", "SBNI", "SBI"]
W, H = 1920, 1200
# the true camera: f = 2048 px (fy 0.04 % longer, a non-square pixel), the
# principal point off centre, k1 -0.085 k2 0.11 and a slight decentring
TRUE = dict(fx=2048.0, fy=2048.0 * 1.0004, cx=962.8, cy=597.1,
            k1=-0.085, k2=0.11, p1=0.0003, p2=-0.0002)
# the calibration handed over: fx, fy +0.1 %, cx +0.8 px, cy -0.6 px
CALIB = dict(TRUE, fx=TRUE["fx"] * 1.001, fy=TRUE["fy"] * 1.001,
             cx=TRUE["cx"] + 0.8, cy=TRUE["cy"] - 0.6)
HOLES = [("small", -7.5, 8.0), ("large", 7.5, 10.0)]
MARGIN = 40  # pinhole render margin (px): barrel distortion pulls it in
FOCUS_MM = 150.0
# the development sample's poses (sweep, value): never drawn again
DEV_POSES = {("distance", 165.0), ("x", -7.0), ("y", 8.0), ("z", 12.0)}


def rodrigues(r):
    r = np.asarray(r, float)
    th = np.linalg.norm(r)
    if th < 1e-15:
        return np.eye(3)
    k = r / th
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(th) * kx + (1 - math.cos(th)) * kx @ kx


def rvec_of(R):
    th = math.acos(max(-1.0, min(1.0, (np.trace(R) - 1) / 2)))
    if th < 1e-12:
        return np.zeros(3)
    if math.pi - th < 1e-6:  # a half turn: the axis from R + I
        m = (R + np.eye(3)) / 2
        k = np.sqrt(np.maximum(np.diag(m), 0))
        i = int(np.argmax(k))
        k = m[:, i] / k[i]
        return k / np.linalg.norm(k) * th
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return w / (2 * math.sin(th)) * th


def axis_rotation(axis, deg):
    v = {"x": [1, 0, 0], "y": [0, 1, 0], "z": [0, 0, 1]}[axis]
    return rodrigues(np.array(v, float) * math.radians(deg))


SWEEPS = ["distance", "x", "y", "z"]


def draw_poses(n, rng, sweeps=SWEEPS):
    """n poses cycling through the sweeps; values drawn from the paper's
    ranges (distance 150..225 mm; x, y tilt +-10 deg, z +-15 deg at 150..180
    mm), the plate centre up to 2 mm off the optical axis."""
    out = []
    while len(out) < n:
        sweep = sweeps[len(out) % len(sweeps)]
        if sweep == "distance":
            value = round(float(rng.uniform(150, 225)), 1)
            dist, axis, angle = value, "x", 0.0
        else:
            lim = 15 if sweep == "z" else 10
            value = round(float(rng.uniform(-lim, lim)), 1)
            dist, axis, angle = round(float(rng.uniform(150, 180)), 1), sweep, value
        if any(s == sweep and abs(v - value) < 1.0 for s, v in DEV_POSES):
            continue
        # the plate faces the camera (a half turn about x), then turns about
        # its own axis
        R = axis_rotation("x", 180) @ axis_rotation(axis, angle)
        t = np.array([rng.uniform(-2, 2), rng.uniform(-2, 2), dist])
        out.append(dict(sweep=sweep, distance_mm=dist, axis=axis, angle_deg=angle, R=R, t=t))
    return out


def poses_from(truth_json, cases):
    """Per case, the poses of a truth.json's images of that case, in its
    order."""
    try:
        with open(truth_json) as f:
            images = json.load(f)["images"]
        out = {}
        for case in cases:
            out[case] = [dict(sweep=im["sweep"], distance_mm=im["distance_mm"], axis=im["axis"],
                              angle_deg=im["angle_deg"],
                              R=rodrigues(np.array(im["rvec"], dtype=float)),
                              t=np.array(im["tvec_mm"], dtype=float))
                         for im in images if im.get("case") == case]
    except (OSError, ValueError, KeyError, TypeError) as e:
        sys.exit(f"--poses-from {truth_json}: {e}")
    missing = [c for c in cases if not out[c]]
    if missing:
        sys.exit(f"--poses-from {truth_json}: no image of {missing}")
    return out


def distort(x, y, c):
    r2 = x * x + y * y
    rad = 1 + c["k1"] * r2 + c["k2"] * r2 * r2
    xd = x * rad + 2 * c["p1"] * x * y + c["p2"] * (r2 + 2 * x * x)
    yd = y * rad + c["p1"] * (r2 + 2 * y * y) + 2 * c["p2"] * x * y
    return xd, yd


def undistort(xd, yd, c, iters=30):
    """Newton-free fixed point: x = (xd - tangential(x)) / radial(x); the
    lens is mild, so it converges to 1e-12 in a few tens of steps."""
    x, y = xd.copy(), yd.copy()
    for _ in range(iters):
        r2 = x * x + y * y
        rad = 1 + c["k1"] * r2 + c["k2"] * r2 * r2
        dx = 2 * c["p1"] * x * y + c["p2"] * (r2 + 2 * x * x)
        dy = c["p1"] * (r2 + 2 * y * y) + 2 * c["p2"] * x * y
        x, y = (xd - dx) / rad, (yd - dy) / rad
    return x, y


def project(points_cam, c):
    x = points_cam[:, 0] / points_cam[:, 2]
    y = points_cam[:, 1] / points_cam[:, 2]
    xd, yd = distort(x, y, c)
    return np.c_[c["fx"] * xd + c["cx"], c["fy"] * yd + c["cy"]]


def fit_ellipse(p):
    """Least-squares conic through points (all on one ellipse): centre,
    full axes (major first) and angle in degrees."""
    m = p.mean(axis=0)
    s = np.abs(p - m).max()
    q = (p - m) / s
    x, y = q[:, 0], q[:, 1]
    A = np.c_[x * x, x * y, y * y, x, y, np.ones_like(x)]
    _, _, vt = np.linalg.svd(A)
    a, b, cc, d, e, f = vt[-1]
    M = np.array([[a, b / 2], [b / 2, cc]])
    ctr = np.linalg.solve(2 * M, [-d, -e])
    f0 = f + 0.5 * (d * ctr[0] + e * ctr[1])
    w, v = np.linalg.eigh(M)
    axes = 2 * np.sqrt(-f0 / w) * s
    order = np.argsort(-axes)
    major = v[:, order[0]]
    angle = math.degrees(math.atan2(major[1], major[0])) % 180
    return ctr * s + m, axes[order], angle


def truth_holes(R, t):
    holes = []
    phi = np.linspace(0, 2 * math.pi, 720, endpoint=False)
    for role, x, d in HOLES:
        centre = R @ np.array([x, 0, 0]) + t
        rim = np.c_[x + d / 2 * np.cos(phi), d / 2 * np.sin(phi), np.zeros_like(phi)]
        rim_px = project(rim @ R.T + t, TRUE)
        ec, ea, ang = fit_ellipse(rim_px)
        holes.append(dict(role=role, center_px=project(centre[None, :], TRUE)[0].tolist(),
                          diameter_mm=d, ellipse_center_px=ec.tolist(),
                          ellipse_axes_px=ea.tolist(), ellipse_angle_deg=ang))
    return holes


def povray_render(case, R, t, seed, out_png, quality, radiosity=False, extra=None):
    steel, blind, ring = case[0] == "S", case[1] == "B", case.endswith("I") and not case.endswith("NI")
    decl = dict(Steel=int(steel), Blind=int(blind), RingLight=int(ring),
                FX=TRUE["fx"], FY=TRUE["fy"], CX=TRUE["cx"] + MARGIN, CY=TRUE["cy"] + MARGIN,
                T0=t[0], T1=t[1], T2=t[2], GrainSeed=seed % 997,
                Radiosity=int(radiosity))
    for i in range(3):
        for j in range(3):
            decl[f"R{i}{j}"] = R[i, j]
    decl.update(extra or {})
    args = ["povray", "+I" + SCENE, "+O" + out_png, f"+W{W + 2 * MARGIN}", f"+H{H + 2 * MARGIN}",
            "-D", "-V", "+FN16", "-GA", "+WT1", "File_Gamma=1.0",
            "Grayscale_Output=on"]
    args += ["+A0.1", "+AM2", "+R3"] if quality == "high" else ["+A0.3", "+AM1", "+R2"]
    # fixed-point: POV-Ray's command line takes no exponents
    args += [f"Declare={k}={float(v):.12f}" for k, v in decl.items()]
    # a loaded machine can make POV-Ray's worker start time out: try again
    for _ in range(3):
        r = subprocess.run(args, capture_output=True, text=True)
        if r.returncode == 0:
            return
    sys.exit(f"povray failed on {case}: {r.stderr[-2000:]}")


def gaussian_blur(img, sigma):
    """Separable Gaussian, edges replicated: a weighted sum of shifted
    copies (the kernel is short: sigma is a few pixels at most)."""
    r = max(1, int(math.ceil(3 * sigma)))
    w = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    w /= w.sum()
    for axis in (0, 1):
        pad = [(0, 0), (0, 0)]
        pad[axis] = (r, r)
        p = np.pad(img, pad, mode="edge")
        n = img.shape[axis]
        img = sum(wk * np.take(p, np.arange(k, k + n), axis=axis) for k, wk in enumerate(w))
    return img


def bilinear(img, u, v):
    """img sampled at (u, v) (pixel centres at integers), edges clamped."""
    u = np.clip(u, 0, img.shape[1] - 1.000001)
    v = np.clip(v, 0, img.shape[0] - 1.000001)
    u0, v0 = np.floor(u).astype(int), np.floor(v).astype(int)
    fu, fv = u - u0, v - v0
    top = img[v0, u0] * (1 - fu) + img[v0, u0 + 1] * fu
    bottom = img[v0 + 1, u0] * (1 - fu) + img[v0 + 1, u0 + 1] * fu
    return top * (1 - fv) + bottom * fv


def camera_image(pinhole16, distance_mm):
    """The pinhole render (linear 16-bit) -> 8-bit camera image: exposure
    with a display gamma, defocus growing away from FOCUS_MM, the lens."""
    lin = pinhole16.astype(np.float64) / 65535.0
    grey = 255.0 * np.clip(lin, 0, 1) ** (1 / 2.2)
    sigma = 0.45 + 6.0 * abs(1.0 - FOCUS_MM / distance_mm)
    grey = gaussian_blur(grey, sigma)
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    xu, yu = undistort((u - TRUE["cx"]) / TRUE["fx"], (v - TRUE["cy"]) / TRUE["fy"], TRUE)
    src_u = TRUE["fx"] * xu + TRUE["cx"] + MARGIN
    src_v = TRUE["fy"] * yu + TRUE["cy"] + MARGIN
    out = bilinear(grey, src_u, src_v)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def write_calibration(path):
    c = CALIB
    with open(path, "w") as f:
        f.write("%YAML:1.0\n---\n")
        f.write(f"image_width: {W}\nimage_height: {H}\n")
        f.write("camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n")
        f.write(f"   data: [ {c['fx']!r}, 0., {c['cx']!r}, 0., {c['fy']!r}, {c['cy']!r}, 0., 0., 1. ]\n")
        f.write("distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n")
        f.write(f"   data: [ {c['k1']!r}, {c['k2']!r}, {c['p1']!r}, {c['p2']!r}, 0. ]\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated, e.g. PTI,SBNI")
    ap.add_argument("--poses", type=int, default=4, help="poses per case (the same for every case)")
    ap.add_argument("--seed", type=int, default=1, help="seeds the poses and the surface grain")
    ap.add_argument("--out", required=True, help="output folder (the development sample's layout)")
    ap.add_argument("--quality", choices=["fast", "high"], default="fast",
                    help="antialiasing: fast (+A0.3 depth 2) or high (+A0.1 depth 3)")
    ap.add_argument("--radiosity", action="store_true",
                    help="diffuse interreflection: light scattered by the face and the hole's "
                         "bottom lights its wall (a fainter rim, as on the development sample)")
    ap.add_argument("--sweeps", default=",".join(SWEEPS),
                    help="the sweeps the poses cycle through, e.g. distance (the far plates, "
                         "smaller and more defocused); the default draws the same poses as before")
    ap.add_argument("--declare", action="append", default=[], metavar="NAME=VALUE",
                    help="a scene parameter (mechatag_plate.pov's #ifndef block), e.g. "
                         "SteelDiffuse=0.05; repeatable")
    ap.add_argument("--poses-from", metavar="TRUTH_JSON",
                    help="render the poses of a folder's truth.json (e.g. the development "
                         "sample's, to set its look beside ours image by image) instead of "
                         "drawing them; --poses and --sweeps are then ignored")
    ap.add_argument("--resume", action="store_true",
                    help="keep images already in --out (same --seed and --poses): render the rest")
    a = ap.parse_args()
    cases = [c for c in a.cases.split(",") if c]
    bad = [c for c in cases if c not in CASES]
    sweeps = [s for s in a.sweeps.split(",") if s]
    bad_sweeps = [s for s in sweeps if s not in SWEEPS]
    if bad or a.poses < 1:
        sys.exit(f"unknown case(s) {bad}; known: {CASES}" if bad else "--poses must be >= 1")
    if bad_sweeps or not sweeps:
        sys.exit(f"unknown sweep(s) {bad_sweeps}; known: {SWEEPS}")
    extra = {}
    for d in a.declare:
        name, _, value = d.partition("=")
        try:
            extra[name] = float(value)
        except ValueError:
            sys.exit(f"--declare wants NAME=NUMBER, got {d!r}")
    rng = np.random.default_rng(a.seed)
    if a.poses_from:
        poses_of = poses_from(a.poses_from, cases)
    else:
        drawn = draw_poses(a.poses, rng, sweeps)
        poses_of = {case: drawn for case in cases}
    os.makedirs(a.out, exist_ok=True)
    write_calibration(os.path.join(a.out, "camera.yaml"))
    images = []
    with tempfile.TemporaryDirectory() as tmp:
        for case in cases:
            os.makedirs(os.path.join(a.out, case), exist_ok=True)
            for i, p in enumerate(poses_of[case]):
                t0 = time.monotonic()
                name = f"{case}/{i:03d}.png"
                kept = a.resume and os.path.exists(os.path.join(a.out, name))
                if not kept:
                    raw = os.path.join(tmp, "raw.png")
                    povray_render(case, p["R"], p["t"], a.seed * 1000 + i, raw, a.quality,
                                  a.radiosity, extra)
                    img = camera_image(np.asarray(Image.open(raw)), p["distance_mm"])
                    Image.fromarray(img).save(os.path.join(a.out, name))
                images.append(dict(image=name, case=case, sweep=p["sweep"],
                                   distance_mm=p["distance_mm"], axis=p["axis"],
                                   angle_deg=p["angle_deg"], rvec=rvec_of(p["R"]).tolist(),
                                   tvec_mm=p["t"].tolist(), holes=truth_holes(p["R"], p["t"])))
                print(f"{name}: {p['sweep']} d {p['distance_mm']} {p['axis']} {p['angle_deg']}"
                      f" deg, " + ("kept" if kept else f"{time.monotonic() - t0:.1f} s"), flush=True)
    with open(os.path.join(a.out, "truth.json"), "w") as f:
        json.dump(dict(images=images), f, indent=1)


if __name__ == "__main__":
    main()
