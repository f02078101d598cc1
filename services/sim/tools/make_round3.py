#!/usr/bin/env python3
"""Writes config/scenarios/round3.json: the paper's round-3 run.

One blue, two green and one red part start in the incoming warehouse and are
carried by a robot (a box that occludes) through machines A and B to the
outgoing warehouse: 8 points in the end (blue 1, greens 2 + 2, red 3); a part
takes its machine's output colour once the processing delay is over. Every
wait at a machine is longer than the processing delay; the delay, the margin
and the robot's speed are written into the scenario so that a test can check
the timing. Usage: make_round3.py [OUT.json]
"""
import json
import math
import sys

PROCESSING_DELAY_S = 30.0   # config/rules.json machine_processing_delay_s
MARGIN_S = 10.0             # dwell beyond the delay before the part is picked again
SPEED_MM_S = 250.0          # robot speed while carrying
HANDLE_S = 2.0              # pick or place
ROBOT_OFFSET = 170.0        # robot centre from the part it pushes
PARK = (-620.0, -420.0)     # where the robot waits, out of the camera's way

SLOTS_IN = {1: (-695, 535), 2: (-545, 535), 3: (-395, 535), 4: (-245, 535)}
SLOTS_OUT = {1: (245, -535), 2: (395, -535), 3: (545, -535), 4: (695, -535)}
A1_IN, B1_IN, B2_IN = (-392.5, 0), (303, 150), (303, 0)
MACHINE_OUTPUT_TYPE = {"A1_in": "G", "B1_in": "B", "B2_in": "B"}


def robot_side(place):
    """Where the robot stands relative to a part at `place`: on the free side."""
    x, y = place
    if y > 400:
        return (0, -ROBOT_OFFSET)
    if y < -400:
        return (0, ROBOT_OFFSET)
    return (-ROBOT_OFFSET, 0)


def yaw_at(place):
    """Parts stand with their 60 mm side towards a machine's wall."""
    return 90 if abs(place[1]) < 400 else 0


class Run:
    def __init__(self):
        self.t = 2.0
        self.parts = {}
        self.robot = [(0.0, *PARK)]
        self.events = []

    def add_part(self, pid, kind, slot):
        x, y = SLOTS_IN[slot]
        # Path entries: (t, x, y, yaw, extra keys of that keyframe).
        self.parts[pid] = {"type": kind, "path": [(0.0, x, y, 0, {})]}

    def move(self, pid, dest, label):
        path = self.parts[pid]["path"]
        _, x0, y0, yaw0, _ = path[-1]
        ox0, oy0 = robot_side((x0, y0))
        # Robot drives (empty) to the part.
        rt, rx, ry = self.robot[-1]
        start = (x0 + ox0, y0 + oy0)
        self.t = max(self.t, rt)
        self.robot.append((self.t, rx, ry))
        self.t += math.dist((rx, ry), start) / SPEED_MM_S
        self.robot.append((self.t, *start))
        self.t += HANDLE_S
        self.robot.append((self.t, *start))
        path.append((self.t, x0, y0, yaw0, {}))
        # Carry: part and robot move together; the robot lifts it over the
        # walls and dividers its straight way crosses ("carried").
        x1, y1 = dest
        ox1, oy1 = robot_side(dest)
        self.t += math.dist((x0, y0), (x1, y1)) / SPEED_MM_S
        path.append((self.t, x1, y1, yaw_at(dest), {"carried": True}))
        self.robot.append((self.t, x1 + ox1, y1 + oy1))
        self.events.append({"t_s": round(self.t, 3), "part": pid, "placed": label})
        # A machine turns the part into its next type after its delay
        # (Raw red -> A -> Intermediate green -> B -> Final blue).
        if label in MACHINE_OUTPUT_TYPE:
            path.append((self.t + PROCESSING_DELAY_S, x1, y1, yaw_at(dest),
                         {"type": MACHINE_OUTPUT_TYPE[label]}))
        self.t += HANDLE_S
        self.robot.append((self.t, x1 + ox1, y1 + oy1))
        # Back to its parking place, so that it does not hide the parts while they wait.
        self.robot.append((self.t + math.dist((x1 + ox1, y1 + oy1), PARK) / SPEED_MM_S, *PARK))

    def wait_until(self, t):
        self.t = max(self.t, t)

    def placed_at(self, pid):
        return max(k[0] for k in self.parts[pid]["path"] if k[4].get("carried"))


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else "config/scenarios/round3.json"
    run = Run()
    run.add_part(40, "B", 1)
    run.add_part(41, "G", 2)
    run.add_part(42, "G", 3)
    run.add_part(43, "R", 4)
    run.move(43, A1_IN, "A1_in")
    run.move(41, B1_IN, "B1_in")
    run.move(42, B2_IN, "B2_in")
    run.move(40, SLOTS_OUT[1], "out1")
    run.wait_until(run.placed_at(41) + PROCESSING_DELAY_S + MARGIN_S)
    run.move(41, SLOTS_OUT[2], "out2")
    run.wait_until(run.placed_at(42) + PROCESSING_DELAY_S + MARGIN_S)
    run.move(42, SLOTS_OUT[3], "out3")
    run.wait_until(run.placed_at(43) + PROCESSING_DELAY_S + MARGIN_S)
    run.move(43, B1_IN, "B1_in")
    run.wait_until(run.placed_at(43) + PROCESSING_DELAY_S + MARGIN_S)
    run.move(43, SLOTS_OUT[4], "out4")
    duration = math.ceil(run.robot[-1][0] + 5)

    def keys(path):
        out, last_t = [], -1.0
        for t, x, y, yaw, extra in sorted(path, key=lambda k: k[0]):
            t = round(t, 3)
            if t <= last_t:
                continue
            out.append({"t_s": t, "x_mm": round(x, 2), "y_mm": round(y, 2), "yaw_deg": yaw, **extra})
            last_t = t
        return out

    robot_path, last_t = [], -1.0
    for t, x, y in run.robot:
        t = round(t, 3)
        if t <= last_t:
            continue
        robot_path.append({"t_s": t, "x_mm": round(x, 2), "y_mm": round(y, 2), "yaw_deg": 0})
        last_t = t
    scenario = {
        "schema": "raf.sim.scenario/1",
        "name": "round3",
        "description": "The paper's round-3 run: blue 40, greens 41 and 42, red 43 from the incoming "
                       "warehouse through machines A and B to the outgoing warehouse, 8 points. "
                       "Generated by services/sim/tools/make_round3.py.",
        "seed": 3,
        "fps": 10,
        "duration_s": duration,
        "timing": {"machine_processing_delay_s": PROCESSING_DELAY_S, "dwell_margin_s": MARGIN_S,
                   "robot_speed_mm_s": SPEED_MM_S, "expected_points": 8, "placements": run.events},
        "camera": {"profile": "pi-v2-binned", "eye_mm": [-450, -450, 1750], "target_mm": [0, 20, 0]},
        "parts": [{"id": pid, "type": p["type"], "path": keys(p["path"])} for pid, p in run.parts.items()],
        "clutter": [{"name": "robot", "size_mm": [180, 180, 140], "color_bgr": [60, 62, 66],
                     "path": robot_path}],
        "photometry": {"preset": "realistic"},
        "image": {"format": "png"},
    }
    with open(out, "w") as f:
        json.dump(scenario, f, indent=1)
        f.write("\n")
    print(f"{out}: {duration} s, {len(run.events)} placements")


if __name__ == "__main__":
    main()
