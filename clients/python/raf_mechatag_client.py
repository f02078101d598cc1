"""A robot controller's client for raf-mechatag (the MechaTag detector service).

One DEALER socket to the service's ROUTER; several requests may be in flight
and each reply is matched to its request by ``request_id``. Every request can
carry a deadline (wall clock): the service answers ``expired`` instead of
detecting when it cannot finish in time, and ``busy`` when its queue is full.
A reply that never comes is a ``MechaTagTimeout`` after the client's own
timeout, so a controller's loop never blocks on a lost reply.

Detection is open to robots. ``configure`` changes how the service answers
everyone, so it takes an operator's key: connect to the service's operators'
endpoint (services.json ``mechatag.operator_bind``) with a client key of the
keys folder that ``raf-ctl keygen --setup`` makes::

    keys = load_curve_keys("var/keys", client="operator")
    with MechaTagClient("tcp://127.0.0.1:5572", curve=keys) as operator:
        operator.configure({"min_confidence": 0.2})

Only pyzmq (Debian: python3-zmq) and the standard library::

    from raf_mechatag_client import MechaTagClient

    with MechaTagClient("tcp://127.0.0.1:5571", name="arm-1") as client:
        reply = client.detect(deadline_s=0.5)
        if reply.found:              # checked: sizes, spacing, fit residuals
            small, large = reply.hole("small"), reply.hole("large")
        elif reply.busy:             # queue full: retry later
            ...
        elif reply.expired:          # too late to be of use
            ...
        else:                        # ok but not found: reply.failure says why
            ...
"""

from __future__ import annotations

import base64
import json
import struct
import time
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence

import zmq

REQUEST_SCHEMA = "raf.mechatag.request/1"
REPLY_SCHEMA = "raf.mechatag.reply/1"


class MechaTagTimeout(TimeoutError):
    """No reply to a request within the client's timeout."""


@dataclass
class Reply:
    """One reply of the service (``raf.mechatag.reply/1``)."""

    request_id: str
    status: str  # "ok", "error", "busy" or "expired"
    result: Optional[Dict[str, Any]] = None
    error: Optional[str] = None
    info: Dict[str, Any] = field(default_factory=dict)
    raw: Dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def busy(self) -> bool:
        return self.status == "busy"

    @property
    def expired(self) -> bool:
        return self.status == "expired"

    @property
    def found(self) -> bool:
        """True only for an ok reply whose result passed the service's checks."""
        return self.ok and bool(self.result and self.result.get("found"))

    @property
    def failure(self) -> Optional[str]:
        """Why a detection found nothing (or the error of a failed request)."""
        if not self.ok:
            return self.error
        return (self.info or {}).get("failure")

    @property
    def holes(self) -> List[Dict[str, Any]]:
        return list((self.result or {}).get("holes") or []) if self.found else []

    def hole(self, role: str) -> Optional[Dict[str, Any]]:
        return next((h for h in self.holes if h.get("role") == role), None)

    @property
    def pose(self) -> Optional[Dict[str, Any]]:
        return (self.result or {}).get("pose") if self.found else None

    @property
    def confidence(self) -> float:
        return float((self.result or {}).get("confidence") or 0.0)

    @classmethod
    def from_json(cls, doc: Dict[str, Any]) -> "Reply":
        return cls(
            request_id=str(doc.get("request_id", "")),
            status=str(doc.get("status", "")),
            result=doc.get("result"),
            error=doc.get("error"),
            info=doc.get("info") or {},
            raw=doc,
        )


def png_size(data: bytes) -> tuple:
    """(width, height) from a PNG's header."""
    if len(data) < 24 or data[:8] != b"\x89PNG\r\n\x1a\n" or data[12:16] != b"IHDR":
        raise ValueError("not a PNG file")
    return struct.unpack(">II", data[16:24])


def image_payload(data: bytes, width: int, height: int, encoding: str) -> Dict[str, Any]:
    """The request's image object: png/jpeg file bytes or raw gray8 rows."""
    if encoding not in ("png", "jpeg", "gray8"):
        raise ValueError("encoding must be png, jpeg or gray8")
    if encoding == "gray8" and len(data) != width * height:
        raise ValueError("gray8 needs width * height bytes")
    return {
        "encoding": encoding,
        "width": int(width),
        "height": int(height),
        "data_b64": base64.b64encode(data).decode("ascii"),
    }


def intrinsics_payload(fx: float, fy: float, cx: float, cy: float,
                       dist: Sequence[float] = ()) -> Dict[str, Any]:
    return {"fx": fx, "fy": fy, "cx": cx, "cy": cy, "dist": list(dist)}


@dataclass
class CurveKeys:
    """A client's CurveZMQ key pair and the server's public key (Z85 text)."""
    public: str
    secret: str
    server_public: str


def load_curve_keys(keys_dir, client: str = "operator", server: str = "mechatag") -> CurveKeys:
    """The keys folder's clients/CLIENT.key and servers/SERVER.pub (raf-ctl keygen --setup)."""
    from pathlib import Path
    folder = Path(keys_dir)
    pair = json.loads((folder / "clients" / f"{client}.key").read_text())
    server_public = (folder / "servers" / f"{server}.pub").read_text().strip()
    return CurveKeys(pair["public"], pair["secret"], server_public)


class MechaTagClient:
    """Requests to raf-mechatag; replies matched by request id. With ``curve``
    the connection is CurveZMQ, as the operators' endpoint wants."""

    def __init__(self, endpoint: str = "tcp://127.0.0.1:5571", name: str = "py",
                 context: Optional[zmq.Context] = None, curve: Optional[CurveKeys] = None):
        self._context = context or zmq.Context.instance()
        self._socket = self._context.socket(zmq.DEALER)
        self._socket.setsockopt(zmq.LINGER, 0)
        if curve is not None:
            self._socket.curve_publickey = curve.public.encode()
            self._socket.curve_secretkey = curve.secret.encode()
            self._socket.curve_serverkey = curve.server_public.encode()
        self._socket.connect(endpoint)
        self._name = name
        self._seq = 0
        self._pending: Dict[str, Reply] = {}

    def close(self) -> None:
        self._socket.close(0)

    def __enter__(self) -> "MechaTagClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- sending and receiving ------------------------------------------------

    def send(self, op: str, *, deadline_s: Optional[float] = None,
             image: Optional[Dict[str, Any]] = None,
             intrinsics: Optional[Dict[str, Any]] = None,
             config: Optional[Dict[str, Any]] = None,
             request_id: Optional[str] = None) -> str:
        """Sends one request and returns its id at once (several may be in
        flight). deadline_s: seconds from now by which the answer is of use."""
        self._seq += 1
        now_ns = time.time_ns()
        request: Dict[str, Any] = {
            "schema": REQUEST_SCHEMA,
            "seq": self._seq,
            "stamp_ns": now_ns,
            "request_id": request_id or f"{self._name}-{self._seq}",
            "op": op,
        }
        if deadline_s is not None:
            request["deadline_ns"] = max(0, now_ns + int(deadline_s * 1e9))
        if image is not None:
            request["image"] = image
        if intrinsics is not None:
            request["intrinsics"] = intrinsics
        if config is not None:
            request["config"] = config
        self._socket.send(json.dumps(request).encode("utf-8"))
        return request["request_id"]

    def send_raw(self, body: bytes) -> None:
        """Bytes as they are (to see how the service answers bad input)."""
        self._socket.send(body)

    def receive(self, timeout_s: float) -> Optional[Reply]:
        """The next reply in arrival order, or None after timeout_s. Frames
        that are not a reply of this schema are skipped."""
        until = time.monotonic() + timeout_s
        while True:
            left_ms = max(0, int((until - time.monotonic()) * 1000))
            if not self._socket.poll(left_ms, zmq.POLLIN):
                return None
            frames = self._socket.recv_multipart(zmq.NOBLOCK)
            try:
                doc = json.loads(frames[-1].decode("utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError):
                doc = None
            if isinstance(doc, dict) and doc.get("schema") == REPLY_SCHEMA:
                return Reply.from_json(doc)
            if time.monotonic() >= until:
                return None

    def receive_for(self, request_id: str, timeout_s: float) -> Reply:
        """The reply to request_id; replies to other requests are kept for
        their own receive_for(). Raises MechaTagTimeout."""
        if request_id in self._pending:
            return self._pending.pop(request_id)
        until = time.monotonic() + timeout_s
        while True:
            left = until - time.monotonic()
            reply = self.receive(left) if left > 0 else None
            if reply is None:
                raise MechaTagTimeout(
                    f"no reply to {request_id} within {timeout_s * 1000:.0f} ms")
            if reply.request_id == request_id:
                return reply
            self._pending[reply.request_id] = reply

    def call(self, op: str, *, timeout_s: Optional[float] = None,
             deadline_s: Optional[float] = None, **kwargs) -> Reply:
        """Sends and waits for the reply. Without timeout_s the client waits
        the deadline plus a second for the reply to travel (5 s without)."""
        if timeout_s is None:
            timeout_s = 5.0 if deadline_s is None else max(0.0, deadline_s) + 1.0
        return self.receive_for(self.send(op, deadline_s=deadline_s, **kwargs), timeout_s)

    # --- the operations ---------------------------------------------------------

    def status(self, timeout_s: float = 2.0) -> Reply:
        return self.call("status", timeout_s=timeout_s)

    def configure(self, changes: Dict[str, Any], timeout_s: float = 2.0) -> Reply:
        """Changes detector parameters; refused (error) as a whole on any bad key."""
        return self.call("configure", timeout_s=timeout_s, config=changes)

    def detect(self, deadline_s: Optional[float] = 1.0, timeout_s: Optional[float] = None,
               intrinsics: Optional[Dict[str, Any]] = None) -> Reply:
        """A frame from the service's camera."""
        return self.call("detect", deadline_s=deadline_s, timeout_s=timeout_s,
                         intrinsics=intrinsics)

    def detect_image(self, data: bytes, *, encoding: str = "png",
                     width: Optional[int] = None, height: Optional[int] = None,
                     intrinsics: Optional[Dict[str, Any]] = None,
                     deadline_s: Optional[float] = 2.0,
                     timeout_s: Optional[float] = None) -> Reply:
        """An image the controller has: PNG or JPEG file bytes, or gray8 rows
        (width and height needed; a PNG's are read from its header)."""
        if encoding == "png" and (width is None or height is None):
            width, height = png_size(data)
        if width is None or height is None:
            raise ValueError("width and height are needed for this encoding")
        return self.call("detect_image", deadline_s=deadline_s, timeout_s=timeout_s,
                         image=image_payload(data, width, height, encoding),
                         intrinsics=intrinsics)
