#!/usr/bin/python3
"""Makes data/match/ from a demo output folder (scripts/demo --out DIR, whose
raf-report match has rendered the frames at the events): a thinned copy that
keeps what the match report plots.

  referee.jsonl     every referee.event; the referee.state lines where the score,
                    a part's colour, state or zone changed, the run started or
                    stopped, and every 20th other state
  detections.jsonl  every 10th detections message and those of the frames kept, without
                    their markers
  report.json       the demo's speed and score (no scenario: nothing to render)
  annotated/        the first three event frames, halved, as JPEG

  tests/report/data/make_match_input.py out/demo-DATE tests/report/data/match
"""
import json
import pathlib
import shutil
import sys

from PIL import Image


def key(state):
    return (state.get("score"), state.get("run_active"),
            tuple((p["id"], p["color"], p["state"], p.get("zone")) for p in state.get("parts", [])))


def main(src, dst):
    src, dst = pathlib.Path(src), pathlib.Path(dst)
    shutil.rmtree(dst, ignore_errors=True)
    (dst / "annotated").mkdir(parents=True)
    kept, last, n = [], None, 0
    for line in open(src / "referee.jsonl"):
        r = json.loads(line)
        if r["topic"] == "referee.state":
            n += 1
            if key(r["msg"]) == last and n % 20:
                continue
            last = key(r["msg"])
        kept.append(json.dumps(r))
    (dst / "referee.jsonl").write_text("\n".join(kept) + "\n")
    frames = sorted((src / "report-frames" / "annotated").glob("*.png"))[:3]
    shown = {int("".join(c for c in f.stem if c.isdigit())) for f in frames}
    dets = []
    for i, line in enumerate(open(src / "detections.jsonl")):
        if i % 10 == 0 or json.loads(line)["msg"].get("frame") in shown:
            r = json.loads(line)
            r["msg"].pop("markers", None)
            dets.append(json.dumps(r))
    (dst / "detections.jsonl").write_text("\n".join(dets) + "\n")
    report = json.loads((src / "report.json").read_text())
    (dst / "report.json").write_text(json.dumps({"speed": report["speed"], "score": report["score"]}) + "\n")
    for f in frames:
        im = Image.open(f).convert("RGB")
        im.resize((im.width // 2, im.height // 2)).save(dst / "annotated" / (f.stem + ".jpg"), quality=80)


if __name__ == "__main__":
    main(*sys.argv[1:3])
