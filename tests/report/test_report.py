#!/usr/bin/python3
"""raf-report's figures, checked against what they were drawn from.

Each report is made from a small recorded input under data/ (made by the
project's own tools, see data/README.md). The checks recompute the plotted
numbers here, from the input, without the report's code, and compare them
with figures.json (the series every figure plots) and summary.md; they read
each PNG's size from its header and require every axes to hold something.
"""
import argparse
import json
import math
import pathlib
import shutil
import statistics
import struct
import subprocess
import sys
import tempfile
import unittest

ARGS = None


def jsonl(path):
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def png_size(path):
    with open(path, "rb") as f:
        head = f.read(24)
    assert head[:8] == b"\x89PNG\r\n\x1a\n", f"{path}: not a PNG"
    return struct.unpack(">II", head[16:24])


def run_report(*argv):
    r = subprocess.run([ARGS.tool, *map(str, argv)], capture_output=True, text=True, timeout=300,
                       env={"BUILD_DIR": ARGS.build, "PATH": "/usr/bin:/bin"})
    return r


class ReportCase(unittest.TestCase):
    def setUp(self):
        self.tmp = pathlib.Path(tempfile.mkdtemp(prefix="raf-report-test-"))

    def tearDown(self):
        shutil.rmtree(self.tmp, ignore_errors=True)

    def make(self, *argv):
        r = run_report(*argv, "--out", self.tmp / "out")
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertTrue((self.tmp / "out" / "index.html").exists())
        figs = json.loads((self.tmp / "out" / "figures.json").read_text())
        self.summary = (self.tmp / "out" / "summary.md").read_text()
        page = (self.tmp / "out" / "index.html").read_text()
        for name, f in figs["figures"].items():
            w, h = png_size(self.tmp / "out" / f["file"])
            self.assertEqual((w, h), (f["width_px"], f["height_px"]), name)
            self.assertTrue(300 <= w <= 1400 and 200 <= h <= 1000, f"{name}: {w}x{h}")
            self.assertTrue(f["axes"], f"{name}: no axes")
            for ax in f["axes"]:
                self.assertGreater(ax["artists"], 0, f"{name}: empty axes {ax['title']}")
            self.assertIn(f["file"], page)
            self.assertIn(f["file"], self.summary)
        return figs


class Accuracy(ReportCase):
    def test_per_part_errors_match_the_truth(self):
        data = pathlib.Path(ARGS.data) / "accuracy"
        figs = self.make("accuracy", "--detections", data / "detections.jsonl", "--truth", data / "truth",
                         "--config", ARGS.config)
        # Independently: each visible part's raw error against its truth file.
        errs = {}
        for msg in jsonl(data / "detections.jsonl"):
            truth = json.loads((data / "truth" / (pathlib.Path(msg["source_name"]).stem + ".json")).read_text())
            seen = {p["id"]: p for p in msg["parts"]}
            for p in truth["parts"]:
                if p["visible"]:
                    e = errs.setdefault(p["id"], {"x": [], "y": [], "visible": 0})
                    e["visible"] += 1
                    if p["id"] in seen:
                        e["x"].append(seen[p["id"]]["raw_x"] - p["x_mm"])
                        e["y"].append(seen[p["id"]]["raw_y"] - p["y_mm"])
        self.assertGreaterEqual(len(errs), 3)
        raw = figs["numbers"]["per_part"]["raw"]
        for pid, e in errs.items():
            got = raw[str(pid)]
            self.assertEqual(got["samples"], len(e["x"]))
            self.assertEqual(got["visible"], e["visible"])
            self.assertAlmostEqual(got["mean_abs_x"], statistics.fmean(map(abs, e["x"])), places=9)
            self.assertAlmostEqual(got["mean_abs_y"], statistics.fmean(map(abs, e["y"])), places=9)
            self.assertAlmostEqual(got["var_x"], statistics.pvariance(e["x"]), places=9)
        series = figs["figures"]["accuracy_per_part"]["series"]
        ids = series["ids"]
        for i, pid in enumerate(ids):
            e = errs[pid]
            self.assertAlmostEqual(series["raw"]["mean_abs_x"][i], statistics.fmean(map(abs, e["x"])), places=9)
            self.assertAlmostEqual(series["raw"]["var_y"][i], statistics.pvariance(e["y"]), places=9)
            self.assertEqual(series["raw"]["samples"][i], len(e["x"]))
            self.assertAlmostEqual(series["raw"]["detection_rate"][i], len(e["x"]) / e["visible"])
        # The camera recorded with its IIR: the replay through the same smoother gives the same
        # positions (what the accuracy report's IIR column stands on).
        replay = {r["frame"]: r for r in jsonl(self.tmp / "out" / "smoothed.jsonl")}
        compared = 0
        for msg in jsonl(data / "detections.jsonl"):
            for p in msg["parts"]:
                r = next(q for q in replay[msg["frame"]]["parts"] if q["id"] == p["id"])
                self.assertAlmostEqual(r["iir_x"], p["x"], places=6)
                self.assertAlmostEqual(r["iir_y"], p["y"], places=6)
                self.assertEqual(r["iir_state"], p["state"])
                compared += 1
        self.assertGreater(compared, 20)
        total = figs["numbers"]["total"]["raw"]
        self.assertIn(f"| Total | {total['mean_abs_x']:.3f} | {total['mean_abs_y']:.3f} |", self.summary)


class Match(ReportCase):
    def test_score_events_latency_and_frames(self):
        data = pathlib.Path(ARGS.data) / "match"
        figs = self.make("match", data, "--no-render")
        rows = jsonl(data / "referee.jsonl")
        states = [r["msg"] for r in rows if r["topic"] == "referee.state"]
        events = [r["msg"] for r in rows if r["topic"] == "referee.event" and r["msg"]["type"] != "run_started"]
        self.assertEqual(figs["numbers"]["score"], states[-1]["score"])
        self.assertEqual(figs["numbers"]["score"], 8)
        self.assertIn("final score 8", self.summary)
        tl = figs["figures"]["match_timeline"]["series"]
        self.assertEqual(tl["score"][-1], 8)
        self.assertEqual(len(tl["events"]), len(events))
        self.assertEqual(sorted(e["type"] for e in tl["events"]), sorted(e["type"] for e in events))
        # Every part ends white and Done (all four delivered).
        for pid, bands in tl["bands"].items():
            self.assertEqual((bands[-1]["color"], bands[-1]["state"]), ("White", "Done"), pid)
        # Latency: first state per captured frame.
        seen, lat = set(), []
        for s in states:
            t = s.get("last_t_capture_ns")
            if t and t not in seen:
                seen.add(t)
                lat.append((s["stamp_ns"] - t) / 1e6)
        self.assertEqual(figs["figures"]["match_latency"]["series"]["latency_ms"], lat)
        self.assertAlmostEqual(figs["numbers"]["latency_ms"]["median"], statistics.median(lat))
        # Camera: every recorded frame with a pose is plotted.
        dets = [r["msg"] for r in jsonl(data / "detections.jsonl") if r["topic"] == "detections"]
        cam = figs["figures"]["match_camera"]["series"]
        self.assertEqual(len(cam["reprojection_error_px"]), sum(1 for d in dets if d["pose_valid"]))
        # Parts on the field: every position the camera kept (not invalid).
        traj = figs["figures"]["match_trajectories"]["series"]
        for pid in ("40", "41", "42", "43"):
            kept = [(p["x"], p["y"]) for d in dets for p in d["parts"]
                    if str(p["id"]) == pid and p["state"] != "invalid"]
            self.assertEqual(list(zip(traj[pid]["x_mm"], traj[pid]["y_mm"])), kept, pid)
        # The frames beside the clock grid: the grid shows the state at the event.
        shown = [f for n, f in figs["figures"].items() if n.startswith("match_event_")]
        self.assertGreaterEqual(len(shown), 2)
        for f in shown:
            at = next(s for s in states if s["stamp_ns"] >= f["series"]["event_stamp_ns"])
            self.assertEqual(f["series"]["score"], at["score"])
            self.assertEqual(f["series"]["parts"],
                             [{"id": p["id"], "color": p["color"], "state": p["state"]} for p in at["parts"]])


class MechaTag(ReportCase):
    def score(self, lines, truth_of):
        per_case = {}
        for d in lines:
            t = truth_of(d["image"])
            c = per_case.setdefault(t["case"], [0, 0])
            for role, centre in t["holes"].items():
                c[1] += 1
                if d.get("found"):
                    for h in d["holes"]:
                        if h["role"] == role and math.dist(h["center_px"], centre) <= 2.0:
                            c[0] += 1
        return {k: 100.0 * a / b for k, (a, b) in per_case.items()}

    def test_sim_plates(self):
        data = pathlib.Path(ARGS.data) / "mechatag"
        figs = self.make("mechatag", "--detect", data / "sim-detect.jsonl", "--truth", data / "sim-truth")

        def truth_of(image):
            t = json.loads((data / "sim-truth" / (pathlib.Path(image).stem + ".json")).read_text())
            return {"case": t["case"], "holes": {h["role"]: h["center_px"] for h in t["holes"]}}
        expected = self.score(jsonl(data / "sim-detect.jsonl"), truth_of)
        self.assertGreaterEqual(len(expected), 2)
        for case, rr in expected.items():
            self.assertAlmostEqual(figs["numbers"]["per_case"][case]["rr"], rr)
        sweeps = figs["figures"]["mechatag_centre_error"]["series"]
        self.assertTrue(any(len(s["step"]) >= 5 for s in sweeps.values()))

    def test_independent_sample(self):
        truth_path = pathlib.Path(ARGS.shared) / "data" / "mechatag-dev" / "truth.json"
        if not truth_path.exists():  # a checkout without ../shared: the copy beside the tests
            truth_path = pathlib.Path(ARGS.source) / "tests" / "mechatag" / "data" / "mechatag-dev" / "truth.json"
        data = pathlib.Path(ARGS.data) / "mechatag"
        figs = self.make("mechatag", "--detect", data / "dev-detect.jsonl", "--truth", truth_path)
        truth = {i["image"]: i for i in json.loads(truth_path.read_text())["images"]}

        def truth_of(image):
            key = "/".join(pathlib.Path(image).parts[-2:])
            t = truth[key]
            return {"case": t["case"], "holes": {h["role"]: h["center_px"] for h in t["holes"]}}
        expected = self.score(jsonl(data / "dev-detect.jsonl"), truth_of)
        self.assertEqual(len(expected), 8)
        for case, rr in expected.items():
            self.assertAlmostEqual(figs["numbers"]["per_case"][case]["rr"], rr)
            self.assertIn(f"| {case} | 4 | {rr:.1f} % |", self.summary)


class Calibration(ReportCase):
    def check(self, calib, figs):
        used = [v for v in calib["views"] if v["used"]]
        res = [math.hypot(*d) for v in used for d in v["residuals_px"]]
        # OpenCV's overall RMS is the residuals' RMS over the used views.
        self.assertAlmostEqual(math.sqrt(statistics.fmean([r * r for r in res])), calib["rms"], places=4)
        cells = {(min(15, int(u * 16 / calib["image_width"])), min(11, int(v * 12 / calib["image_height"])))
                 for view in used for u, v in view["corners_px"]}
        self.assertAlmostEqual(figs["numbers"]["coverage"], len(cells) / 192)
        self.assertEqual(figs["figures"]["calibration_views"]["series"]["rms_px"],
                         [v["rms_px"] for v in calib["views"]])
        names = [p["name"] for p in calib["parameters"]]
        self.assertEqual(names, ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"])
        for p in calib["parameters"]:
            self.assertGreater(p["std"], 0, p["name"])
        self.assertIn(f"RMS {calib['rms']:.3f} px over {len(used)} views", self.summary)

    def test_recorded_calibration(self):
        path = pathlib.Path(ARGS.data) / "calibration" / "calibration.json"
        figs = self.make("calibration", path)
        self.check(json.loads(path.read_text()), figs)

    def test_raf_calibrate_writes_its_report(self):
        images = pathlib.Path(ARGS.shared) / "data" / "opencv-samples" / "chessboard"
        if not images.exists():
            images = pathlib.Path(ARGS.source) / "tests" / "camera" / "data" / "opencv-samples" / "chessboard"
        calibrate = next(pathlib.Path(ARGS.build).glob("services/camera/raf-calibrate"))
        out = self.tmp / "report"
        r = subprocess.run([str(calibrate), "--pattern", "chessboard", "--board", "9x6", "--square-mm", "25",
                            "--images", str(images), "--out", str(self.tmp / "cam.yml"), "--report", str(out)],
                           capture_output=True, text=True, timeout=120, env={"RAF_REPORT": ARGS.tool})
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIn("report: " + str(out / "index.html"), r.stderr)
        calib = json.loads((out / "calibration.json").read_text())
        self.summary = (out / "summary.md").read_text()
        figs = json.loads((out / "figures.json").read_text())
        self.check(calib, figs)
        self.assertEqual([v["name"] for v in calib["views"] if not v["used"]], ["left02.jpg"])
        # A folder that cannot be made is refused before any image is read.
        blocker = self.tmp / "file"
        blocker.write_text("")
        r = subprocess.run([str(calibrate), "--pattern", "chessboard", "--board", "9x6", "--square-mm", "25",
                            "--images", str(images), "--out", str(self.tmp / "cam2.yml"), "--report",
                            str(blocker / "sub")], capture_output=True, text=True, timeout=60)
        self.assertEqual(r.returncode, 2)
        self.assertIn("--report", r.stderr)
        self.assertFalse((self.tmp / "cam2.yml").exists())


class Errors(ReportCase):
    def test_bad_inputs_are_named(self):
        r = run_report("calibration", self.tmp / "missing.json")
        self.assertEqual(r.returncode, 1)
        self.assertIn("missing.json", r.stderr)
        (self.tmp / "empty").mkdir()
        r = run_report("match", self.tmp / "empty")
        self.assertEqual(r.returncode, 1)
        self.assertIn("no referee.jsonl", r.stderr)
        bad = self.tmp / "other.json"
        bad.write_text('{"rms": 1}')
        r = run_report("calibration", bad)
        self.assertEqual(r.returncode, 1)
        self.assertIn("raf.calibration.report/1", r.stderr)

    def test_smoothing_replay_skips_what_is_not_a_frame(self):
        smooth = next(pathlib.Path(ARGS.build).glob("services/report/raf-report-smooth"))
        rec = self.tmp / "rec.jsonl"
        rec.write_text('not json\n'
                       '{"topic": "detections", "msg": {"frame": "x", "parts": [{"id": "a"}]}}\n'
                       '{"topic": "camera.status", "msg": {}}\n'
                       # An old recording's line (raf.detections/1) and a current one (/2):
                       # both are read, through the wire's codec.
                       '{"schema": "raf.detections/1", "seq": 1, "stamp_ns": 6, "t_capture_ns": 5, '
                       '"camera_id": "cam0", "frame": 3, "pose_valid": true, "markers": [], '
                       '"parts": [{"id": 40, "x": 1.4, "y": 2.4, "z": 65, "yaw_deg": 0, "state": "new", '
                       '"raw_x": 1.5, "raw_y": 2.5}]}\n'
                       '{"schema": "raf.detections/2", "seq": 2, "stamp_ns": 40000006, '
                       '"t_capture_ns": 40000005, "camera_id": "cam0", "frame": 4, "pose_valid": true, '
                       '"markers": [], "parts": [{"id": 40, "x_mm": 1.4, "y_mm": 2.4, "z_mm": 65, '
                       '"yaw_deg": 0, "smoothing": "stationary", "raw_x_mm": 1.5, "raw_y_mm": 2.5}]}\n')
        r = subprocess.run([str(smooth), "--config", ARGS.config, str(rec)], capture_output=True, text=True,
                           timeout=30)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIn("2 frames replayed, 3 other lines skipped", r.stderr)
        out = [json.loads(line) for line in r.stdout.splitlines()]
        self.assertEqual([o["frame"] for o in out], [3, 4])
        self.assertEqual((out[0]["parts"][0]["iir_x"], out[0]["parts"][0]["kalman_y"]), (1.5, 2.5))
        self.assertEqual((out[1]["parts"][0]["recorded_x"], out[1]["parts"][0]["recorded_state"]),
                         (1.4, "stationary"))
        rec.write_text("garbage\n")
        r = subprocess.run([str(smooth), "--config", ARGS.config, str(rec)], capture_output=True, text=True,
                           timeout=30)
        self.assertEqual(r.returncode, 1)
        self.assertIn("0 frames replayed", r.stderr)


def main():
    global ARGS
    ap = argparse.ArgumentParser()
    for name in ("tool", "build", "data", "config", "shared", "source"):
        ap.add_argument(f"--{name}", required=True)
    ARGS, rest = ap.parse_known_args()
    unittest.main(argv=[sys.argv[0], *rest], verbosity=2)


if __name__ == "__main__":
    main()
