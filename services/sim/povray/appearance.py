#!/usr/bin/python3
"""How the holes look, per case, in sample folders of the development
sample's layout (CASE/NNN.png and truth.json): a realism check of our
POV-Ray scene against the independent renders, on what the detector meets.

Per hole, from the clean image and the true rim ellipse: the mean grey
profile across the rim over rays every 2 degrees (from 8 px inside to 6 px
outside), and of it
  face    the grey 4 to 6 px outside the rim;
  inside  the grey 6 to 8 px inside it;
  line    how far the profile dips below both (a dark line at the rim: the
          wall seen edge-on), between 4 px inside and 2 px outside;
  step    |face - inside| over (|face - inside| + line): 1 a clean step,
          0 a line on a face as bright as the hole's inside;
  edge    the steepest grey change of the mean profile (grey / px);
  crescent the spread (max - min) of the inside grey over twelve 30-degree
          sectors (a side light shades a blind hole's inside unevenly).
Printed as medians over a case's images, one row per case and hole, each
folder's figures side by side. With --same-poses, the later folders hold
the first's poses (render_plates.py --poses-from its truth.json), and what
is printed is how far apart the looks are image by image: the rms
difference of the twelve sectors' mean profiles across the true rim, grey
levels, the mean over a case's images.

    services/sim/povray/appearance.py ../shared/data/mechatag-dev /tmp/pv
    services/sim/povray/appearance.py --cases PBI,SBI --max-distance 185 A B
    services/sim/povray/appearance.py --same-poses --cases PBI,PBNI ../shared/data/mechatag-dev /tmp/dv

Needs Debian's python3-numpy and python3-pil.
"""
import argparse
import json
import math
import os
import sys

import numpy as np
from PIL import Image

from render_plates import bilinear

OFFSETS = np.arange(-8.0, 6.0001, 0.5)  # px along the ray, positive outside
RAY_STEP_DEG = 2
SECTORS = 12


def rim_profiles(img, hole):
    """Profiles across the true rim (rays x OFFSETS) and each ray's angle."""
    cx, cy = hole["ellipse_center_px"]
    a, b = (v / 2 for v in hole["ellipse_axes_px"])
    phi = math.radians(hole.get("ellipse_angle_deg", 0.0))
    theta = np.radians(np.arange(0, 360, RAY_STEP_DEG))
    c, s = np.cos(theta - phi), np.sin(theta - phi)
    rho = 1 / np.sqrt((c / a) ** 2 + (s / b) ** 2)
    r = rho[:, None] + OFFSETS[None, :]
    x = cx + r * np.cos(theta)[:, None]
    y = cy + r * np.sin(theta)[:, None]
    # render_plates' sampler clamps at the border: rays that leave the image
    # are marked NaN and left out by the caller
    h, w = img.shape
    inside = (x >= 0) & (y >= 0) & (x < w - 1) & (y < h - 1)
    return np.where(inside, bilinear(img, x, y), np.nan), theta


def hole_figures(img, hole):
    prof, theta = rim_profiles(img, hole)
    keep = ~np.isnan(prof).any(axis=1)
    if keep.sum() < len(theta) // 2:
        return None
    prof, theta = prof[keep], theta[keep]
    mean = prof.mean(axis=0)
    face = mean[OFFSETS >= 4].mean()
    inside = mean[OFFSETS <= -6].mean()
    near = (OFFSETS >= -4) & (OFFSETS <= 2)
    line = max(0.0, min(face, inside) - mean[near].min())
    step_height = abs(face - inside)
    step = step_height / (step_height + line) if step_height + line > 0 else 1.0
    edge = np.abs(np.diff(mean)).max() / (OFFSETS[1] - OFFSETS[0])
    sector = (np.degrees(theta) // (360 / SECTORS)).astype(int)
    inner = prof[:, OFFSETS <= -6].mean(axis=1)
    levels = [inner[sector == k].mean() for k in range(SECTORS) if (sector == k).any()]
    return dict(face=face, inside=inside, line=line, step=step, edge=edge,
                crescent=max(levels) - min(levels))


def sector_profiles(img, hole):
    """The mean profile across the true rim per 30-degree sector."""
    prof, theta = rim_profiles(img, hole)
    sector = (np.degrees(theta) // (360 / SECTORS)).astype(int)
    return np.array([np.nanmean(prof[sector == k], axis=0) for k in range(SECTORS)])


def same_pose_differences(reference, folder, cases):
    """Per case and hole, over the images both folders have (the same poses:
    render_plates.py --poses-from), the rms difference of the sectors' mean
    profiles across the true rim, grey levels; the mean over the images."""
    def load(d):
        with open(os.path.join(d, "truth.json")) as f:
            return {e["image"]: e for e in json.load(f)["images"]}
    ref, mine = load(reference), load(folder)
    rows = {}
    for name, entry in mine.items():
        if entry["case"] not in cases or name not in ref:
            continue
        a = np.asarray(Image.open(os.path.join(reference, name)).convert("L"), dtype=float)
        b = np.asarray(Image.open(os.path.join(folder, name)).convert("L"), dtype=float)
        for hole in ref[name]["holes"]:
            d = sector_profiles(b, hole) - sector_profiles(a, hole)
            rows.setdefault((entry["case"], hole["role"]), []).append(
                float(np.sqrt(np.nanmean(d * d))))
    return {k: float(np.mean(v)) for k, v in rows.items()}


def print_same_pose(folders, cases):
    names = [os.path.basename(os.path.normpath(f)) for f in folders]
    diffs = [same_pose_differences(folders[0], f, cases) for f in folders[1:]]
    print(f"| case | hole | profile rms against {names[0]}, grey: " + " / ".join(names[1:]) +
          " |")
    print("|---|---|---|")
    for case in cases:
        for role in ("small", "large"):
            vals = [d.get((case, role)) for d in diffs]
            if any(v is not None for v in vals):
                print(f"| {case} | {role} | " +
                      " / ".join("-" if v is None else "%.1f" % v for v in vals) + " |")


def folder_figures(folder, cases, max_distance):
    with open(os.path.join(folder, "truth.json")) as f:
        images = json.load(f)["images"]
    rows = {}
    for entry in images:
        if entry["case"] not in cases or entry.get("distance_mm", 0) > max_distance:
            continue
        img = np.asarray(Image.open(os.path.join(folder, entry["image"])).convert("L"),
                         dtype=float)
        for hole in entry["holes"]:
            fig = hole_figures(img, hole)
            if fig:
                rows.setdefault((entry["case"], hole["role"]), []).append(fig)
    return {key: {k: float(np.median([f[k] for f in figs])) for k in figs[0]} | {"n": len(figs)}
            for key, figs in rows.items()}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folders", nargs="+", help="sample folders (CASE/NNN.png, truth.json)")
    ap.add_argument("--cases", default="PTNI,PTI,PBNI,PBI,STNI,STI,SBNI,SBI")
    ap.add_argument("--max-distance", type=float, default=1e9,
                    help="only images whose truth distance_mm is at most this")
    ap.add_argument("--same-poses", action="store_true",
                    help="the later folders hold the first's poses (render_plates.py "
                         "--poses-from): print how far each image's rim profiles are from "
                         "the first's instead")
    a = ap.parse_args()
    cases = a.cases.split(",")
    for folder in a.folders:
        if not os.path.isfile(os.path.join(folder, "truth.json")):
            sys.exit(f"appearance.py: no truth.json in {folder}")
    if a.same_poses:
        if len(a.folders) < 2:
            sys.exit("appearance.py: --same-poses wants a reference folder and others")
        print_same_pose(a.folders, cases)
        return
    figures = []
    for folder in a.folders:
        figures.append(folder_figures(folder, cases, a.max_distance))
    names = [os.path.basename(os.path.normpath(f)) for f in a.folders]
    keys = ["face", "inside", "line", "step", "edge", "crescent"]
    print("| case | hole | " + " | ".join(f"{k}: " + " / ".join(names) for k in keys) + " |")
    print("|---|---|" + "---|" * len(keys))
    for case in cases:
        for role in ("small", "large"):
            cells = []
            for k in keys:
                vals = [fig.get((case, role), {}).get(k) for fig in figures]
                fmt = "%.2f" if k == "step" else "%.0f"
                cells.append(" / ".join("-" if v is None else fmt % v for v in vals))
            if any(fig.get((case, role)) for fig in figures):
                print(f"| {case} | {role} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
