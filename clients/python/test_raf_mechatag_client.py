"""raf_mechatag_client against a running raf-mechatag (started here on a free
loopback port): status, configure, detect from the simulated camera, an
independent ray-traced image with its calibration (centres against its truth),
expired deadlines, busy under a flood, bad input, configure only with an
operator's key on the operators' endpoint, and the client's own timeout when
no service answers.

    RAF_MECHATAG_BIN=build/services/mechatag/raf-mechatag \
    RAF_SOURCE_DIR=. python3 clients/python/test_raf_mechatag_client.py
"""

import json
import math
import os
import random
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import unittest
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import raf_mechatag_client as mt  # noqa: E402
import zmq  # noqa: E402

SOURCE = Path(os.environ.get("RAF_SOURCE_DIR", Path(__file__).resolve().parents[2]))
BINARY = os.environ.get("RAF_MECHATAG_BIN", str(SOURCE / "build/services/mechatag/raf-mechatag"))
SHARED_DEV = SOURCE / ".." / "shared" / "data" / "mechatag-dev"
COPY_DEV = SOURCE / "tests" / "mechatag" / "data" / "mechatag-dev"  # a checkout without ../shared
DEV = Path(os.environ.get("RAF_MECHATAG_DEV") or (SHARED_DEV if (SHARED_DEV / "truth.json").exists() else COPY_DEV))


def free_port() -> int:
    """A free 127.0.0.1 port below the kernel's ephemeral range, where no outgoing connection
    can take it before the service binds it."""
    low = int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    rng = random.SystemRandom()
    for _ in range(1000):
        port = rng.randrange(10000, max(low, 11000))
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
        return port
    raise RuntimeError("no free port below the ephemeral range")


def calibration(path: Path) -> dict:
    """fx, fy, cx, cy and dist from an OpenCV YAML file (camera.yaml)."""
    text = path.read_text()

    def data(name):
        block = re.search(name + r":.*?data:\s*\[(.*?)\]", text, re.S).group(1)
        return [float(x) for x in block.replace("\n", " ").split(",")]

    k = data("camera_matrix")
    return mt.intrinsics_payload(k[0], k[4], k[2], k[5], data("distortion_coefficients"))


def write_key_pair(pair_file: Path, public_file: Path) -> None:
    """A CurveZMQ key pair in the keys folder's format (what raf-ctl keygen writes)."""
    public, secret = zmq.curve_keypair()
    pair_file.write_text(json.dumps({"public": public.decode(), "secret": secret.decode()}))
    public_file.write_text(public.decode() + "\n")


def config_with_keys(work: Path, operator_endpoint: str) -> Path:
    """The shipped config with a keys folder of its own: MechaTag's server key and one operator."""
    cfg = work / "config"
    shutil.copytree(SOURCE / "config", cfg)
    keys = work / "keys"
    (keys / "servers").mkdir(parents=True)
    (keys / "clients").mkdir()
    write_key_pair(keys / "servers" / "mechatag.key", keys / "servers" / "mechatag.pub")
    write_key_pair(keys / "clients" / "operator.key", keys / "clients" / "operator.pub")
    services = json.loads((cfg / "services.json").read_text())
    services["auth"] = {"keys_dir": str(keys), "insecure": False}
    services["mechatag"]["operator_bind"] = operator_endpoint
    (cfg / "services.json").write_text(json.dumps(services))
    return cfg


class ServiceTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.port = free_port()
        cls.endpoint = f"tcp://127.0.0.1:{cls.port}"
        cls.operator_endpoint = f"tcp://127.0.0.1:{free_port()}"
        cls.work = Path(tempfile.mkdtemp(prefix="mechatag_py_"))
        cfg = config_with_keys(cls.work, cls.operator_endpoint)
        cls.config = cfg
        cls.log = tempfile.NamedTemporaryFile(prefix="mechatag_py_", suffix=".log", delete=False)
        cls.proc = subprocess.Popen(
            [BINARY, "--config", str(cfg), "--bind", cls.endpoint,
             "--camera", "sim:PTI", "--workers", "1"],
            stdout=subprocess.DEVNULL, stderr=cls.log)
        cls.client = mt.MechaTagClient(cls.endpoint, name="pytest")
        cls.operator = mt.MechaTagClient(cls.operator_endpoint, name="op",
                                         curve=mt.load_curve_keys(cls.work / "keys", "operator"))
        until = time.monotonic() + 20
        while True:  # the service is up when it answers status
            try:
                if cls.client.status(timeout_s=0.5).ok:
                    break
            except mt.MechaTagTimeout:
                pass
            if cls.proc.poll() is not None or time.monotonic() > until:
                raise RuntimeError("raf-mechatag did not start; see " + cls.log.name)

    @classmethod
    def tearDownClass(cls):
        cls.client.close()
        cls.operator.close()
        cls.proc.terminate()
        try:
            cls.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            cls.proc.kill()
        os.unlink(cls.log.name)
        shutil.rmtree(cls.work, ignore_errors=True)

    def test_status(self):
        reply = self.client.status()
        self.assertEqual(reply.status, "ok")
        self.assertTrue(reply.request_id.startswith("pytest-"))

    def test_detect_from_the_simulated_camera(self):
        reply = self.client.detect(deadline_s=10)
        self.assertEqual(reply.status, "ok", reply.error)
        self.assertTrue(reply.found, reply.failure)
        self.assertEqual({h["role"] for h in reply.holes}, {"small", "large"})
        self.assertGreater(reply.confidence, 0)

    def test_detect_image_of_an_independent_render(self):
        truth = json.loads((DEV / "truth.json").read_text())
        image = next(i for i in truth["images"] if i["image"] == "STI/001.png")
        data = (DEV / image["image"]).read_bytes()
        reply = self.client.detect_image(data, intrinsics=calibration(DEV / "camera.yaml"),
                                         deadline_s=10)
        self.assertTrue(reply.found, reply.failure)
        for hole in image["holes"]:
            got = reply.hole(hole["role"])
            self.assertIsNotNone(got)
            err = math.dist(got["center_px"], hole["center_px"])
            self.assertLess(err, 2.0, hole["role"])
        self.assertIsNotNone(reply.pose)

    def test_several_in_flight_are_matched_by_id(self):
        ids = [self.client.send("status") for _ in range(3)]
        ids.append(self.client.send("detect", deadline_s=10))
        # Collected in reverse order: earlier replies wait in the client.
        for request_id in reversed(ids):
            self.assertEqual(self.client.receive_for(request_id, 15).request_id, request_id)

    def test_a_past_deadline_is_expired(self):
        reply = self.client.detect(deadline_s=-1, timeout_s=5)
        self.assertTrue(reply.expired, reply.status)
        self.assertFalse(reply.found)

    def test_a_flood_gets_busy_and_every_request_an_answer(self):
        ids = [self.client.send("detect", deadline_s=60) for _ in range(30)]
        replies = [self.client.receive_for(i, 120) for i in ids]
        statuses = [r.status for r in replies]
        self.assertIn("busy", statuses)
        self.assertIn("ok", statuses)
        self.assertTrue(all(s in ("ok", "busy") for s in statuses), statuses)

    def test_configure_refuses_a_bad_key_and_takes_a_good_one(self):
        bad = self.operator.configure({"no_such_parameter": 1})
        self.assertEqual(bad.status, "error")
        self.assertIn("no_such_parameter", bad.error or "")
        good = self.operator.configure({"min_confidence": 0.1})
        self.assertEqual(good.status, "ok", good.error)

    def test_configure_needs_an_operator_key(self):
        # A robot's plain connection: refused, and nothing changed.
        before = self.client.status().info["detector"]
        refused = self.client.configure({"min_area_px": 1e12})
        self.assertEqual(refused.status, "error")
        self.assertIn("operator key", refused.error or "")
        self.assertEqual(self.client.status().info["detector"], before)
        # A key that is not in the keys folder cannot even connect.
        public, secret = zmq.curve_keypair()
        stranger_keys = mt.CurveKeys(public.decode(), secret.decode(),
                                     (self.work / "keys" / "servers" / "mechatag.pub").read_text().strip())
        with mt.MechaTagClient(self.operator_endpoint, name="x", curve=stranger_keys) as stranger:
            with self.assertRaises(mt.MechaTagTimeout):
                stranger.configure({"min_area_px": 1e12}, timeout_s=1.0)
        self.assertEqual(self.client.status().info["detector"], before)

    def test_the_cpp_command_line_client_configures_with_an_operator_key(self):
        # raf-mechatag-client, beside raf-mechatag: --as NAME takes the key from the keys folder.
        cli = str(Path(BINARY).parent / "raf-mechatag-client")
        common = [cli, "--config", str(self.config)]
        change = '{"min_confidence": 0.05}'
        plain = subprocess.run(common + ["--endpoint", self.endpoint, "configure", change],
                               capture_output=True, text=True, timeout=20)
        self.assertEqual(plain.returncode, 1, plain.stdout + plain.stderr)
        self.assertIn("operator key", plain.stdout)
        keyed = subprocess.run(common + ["--as", "operator", "--endpoint", self.operator_endpoint,
                                         "configure", change],
                               capture_output=True, text=True, timeout=20)
        self.assertEqual(keyed.returncode, 0, keyed.stdout + keyed.stderr)
        self.assertEqual(json.loads(keyed.stdout)["status"], "ok")
        unknown = subprocess.run(common + ["--as", "nobody", "configure", change],
                                 capture_output=True, text=True, timeout=20)
        self.assertEqual(unknown.returncode, 2, unknown.stdout + unknown.stderr)
        self.assertIn("nobody", unknown.stderr)

    def test_bad_input_is_an_error_not_a_crash(self):
        self.client.send_raw(b"{not json")
        reply = self.client.receive(5)
        self.assertIsNotNone(reply)
        self.assertEqual(reply.status, "error")
        self.assertTrue(self.client.status().ok)  # still serving
        with self.assertRaises(ValueError):
            self.client.detect_image(b"not a png")


class NoServiceTest(unittest.TestCase):
    def test_the_clients_timeout_when_nothing_answers(self):
        with mt.MechaTagClient(f"tcp://127.0.0.1:{free_port()}", name="lonely") as client:
            start = time.monotonic()
            with self.assertRaises(mt.MechaTagTimeout):
                client.detect(deadline_s=0.2, timeout_s=0.3)
            self.assertLess(time.monotonic() - start, 2.0)


if __name__ == "__main__":
    unittest.main(verbosity=2)
