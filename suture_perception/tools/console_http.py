# Copyright 2026 suture_perception maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""The operator console's web server (standard library only; no rclpy).

``ConsoleModel`` holds what the page shows (filled by the ROS side, ``console.py``) and the
click sequencer; ``ConsoleServer`` serves the page and a small JSON/JPEG API on it:

* ``GET /`` the page (``console_page.html``, no build step);
* ``GET /frame?after=SEQ&w=PX&layout=left|pair`` the newest camera frame newer than ``SEQ`` as
  a JPEG (its seq, stamp, frame id and full size in ``X-*`` headers), or 204 after a second
  without one: a page polls it once per shown frame, so it never builds a backlog;
* ``GET /debug?after=SEQ&w=PX`` the same for the node's debug overlay;
* ``GET /state?path=SEQ`` camera, node state, pending tip, result, the Path when newer than SEQ;
* ``POST /click`` (JSON, see ``console_core.parse_page_click``), ``POST /cancel``, ``POST /reset``.
"""
from __future__ import annotations

import collections
import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any, Callable, Protocol
from urllib.parse import parse_qs, urlparse

from .console_core import ClickSequencer, PixelClick, node_status, parse_page_click, parse_result
from .console_frames import FrameStore, Layout, encode_jpeg, stream_factor
from ..errors import InputError

PAGE = Path(__file__).resolve().parent / "console_page.html"
POLL_S = 1.0            # a frame request waits at most this long for a new frame
MAX_BODY = 64 * 1024    # bytes of a POST body


class Backend(Protocol):
    """What the web server needs from ROS (``console.ConsoleNode``; a fake in tests)."""

    def publish_clicks(self, clicks: list[PixelClick]) -> None: ...

    def reset(self) -> tuple[bool, str]: ...


class ConsoleModel:
    """Thread-safe state shown by the page; the ROS callbacks write, the HTTP threads read."""

    def __init__(self, cfg: Any, image_topic: str = "left/image_raw"):
        self.cfg = cfg
        self.image_topic = image_topic
        self.live, self.debug = FrameStore(), FrameStore()
        self.clicks = ClickSequencer(cfg.double_click_s, cfg.double_click_px)
        self._lock = threading.Lock()
        self._arrivals: collections.deque[float] = collections.deque(maxlen=60)
        self._diag: tuple[int, str, dict, float] | None = None
        self._result: tuple[str, float] | None = None
        self._path: dict | None = None
        self._path_seq = 0
        self._grasp: list[float] | None = None
        self._events: collections.deque[dict] = collections.deque(maxlen=20)
        self._event_id = 0

    # ---- written by the ROS side
    def frame_arrived(self, now: float) -> None:
        with self._lock:
            self._arrivals.append(now)

    def set_diagnostics(self, level: int, message: str, values: dict, now: float) -> None:
        with self._lock:
            self._diag = (level, message, dict(values), now)

    def set_result(self, text: str, now: float) -> None:
        with self._lock:
            self._result = (text, now)

    def set_path(self, summary: dict) -> None:
        with self._lock:
            self._path_seq += 1
            self._path = dict(summary, seq=self._path_seq)

    def set_grasp(self, xyz: list[float]) -> None:
        with self._lock:
            self._grasp = list(xyz)

    def event(self, level: str, text: str) -> None:
        """A message for every open page (reset answers, node errors)."""
        with self._lock:
            self._event_id += 1
            self._events.append({"id": self._event_id, "level": level, "text": text})

    # ---- read by the pages
    def camera(self, now: float) -> dict:
        frame = self.live.newest()
        with self._lock:
            times = list(self._arrivals)
        rate = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 and times[-1] > times[0] else 0.0
        if frame is None:
            return {"ok": False, "text": f"no image received on {self.image_topic}: is the camera running?"}
        age = now - frame.received
        if age > self.cfg.camera_timeout:
            return {"ok": False, "text": f"no image on {self.image_topic} for {age:.0f} s: is the camera running?"}
        m = frame.meta
        return {"ok": True, "text": f"{m.width}x{m.height} at {rate:.1f} Hz", "rate_hz": rate,
                "width": m.width, "height": m.height}

    def state(self, now: float, path_after: int) -> dict:
        with self._lock:
            diag, result, path, grasp = self._diag, self._result, self._path, self._grasp
            events = list(self._events)
        timeout = self.cfg.node_timeout
        status = (node_status(None, "", {}, None, timeout) if diag is None else
                  node_status(diag[0], diag[1], diag[2], now - diag[3], timeout))
        tip = self.clicks.tip
        return {
            "camera": self.camera(now),
            "node": {"state": status.state.value, "level": status.level, "text": status.text,
                     "message": status.message, "last_error": status.last_error,
                     "latency_ms": status.latency_ms},
            "tip": None if tip is None else {"u": tip.u, "v": tip.v, "seq": tip.frame.seq},
            "result": None if result is None else dict(parse_result(result[0]), age_s=now - result[1]),
            "path": path if path is not None and path["seq"] > path_after else None,
            "path_seq": 0 if path is None else path["seq"],
            "grasp": grasp,
            "events": events,
            "max_rate": self.cfg.max_rate,
        }


class _Handler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"  # keep-alive: a page's polls reuse one connection
    server: "ConsoleServer"

    def log_message(self, format: str, *args) -> None:  # noqa: A002 - the base class's name
        pass  # one line per frame request would flood the terminal

    # ---- plumbing
    def _send(self, status: int, body: bytes, ctype: str, headers: dict | None = None) -> None:
        try:
            self.send_response(status)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            for key, value in (headers or {}).items():
                self.send_header(key, value)
            self.end_headers()
            self.wfile.write(body)
        except (BrokenPipeError, ConnectionResetError, ConnectionAbortedError, TimeoutError):
            self.close_connection = True  # the page went away mid-answer: nothing to do

    def _json(self, status: int, doc: dict) -> None:
        self._send(status, json.dumps(doc).encode(), "application/json")

    def _query(self) -> dict[str, str]:
        return {k: v[-1] for k, v in parse_qs(urlparse(self.path).query).items()}

    @staticmethod
    def _int(query: dict, key: str, default: int) -> int:
        try:
            return int(query.get(key, default))
        except ValueError:
            return default

    # ---- routes
    def do_GET(self) -> None:  # noqa: N802 - http.server's naming
        route = urlparse(self.path).path
        query = self._query()
        model = self.server.model
        if route in ("/", "/index.html"):
            self._send(200, self.server.page(), "text/html; charset=utf-8")
        elif route == "/frame":
            layout = Layout.PAIR if query.get("layout") == "pair" else Layout.LEFT
            self._image(model.live, query, layout)
        elif route == "/debug":
            self._image(model.debug, query, Layout.LEFT)
        elif route == "/state":
            self._json(200, model.state(time.monotonic(), self._int(query, "path", 0)))
        else:
            self._json(404, {"ok": False, "message": f"no such page {route}"})

    def _image(self, store: FrameStore, query: dict, layout: Layout) -> None:
        frame = store.wait_newer(self._int(query, "after", 0), POLL_S)
        if frame is None:
            self._send(204, b"", "image/jpeg")
            return
        cfg = self.server.model.cfg
        source_w = frame.meta.width * (2 if layout is Layout.PAIR and frame.right is not None else 1)
        factor = stream_factor(self._int(query, "w", cfg.max_width), source_w, cfg.max_width)
        try:
            jpeg = encode_jpeg(frame, layout, factor, cfg.jpeg_quality)
        except InputError as exc:
            self._json(500, {"ok": False, "message": str(exc)})
            return
        m = frame.meta
        self._send(200, jpeg, "image/jpeg", {
            "X-Seq": str(m.seq), "X-Stamp-Ns": str(m.stamp_ns), "X-Frame-Id": m.frame_id,
            "X-Width": str(m.width), "X-Height": str(m.height),
            "X-Layout": layout.value if frame.right is not None else Layout.LEFT.value})

    def do_POST(self) -> None:  # noqa: N802
        route = urlparse(self.path).path
        try:
            length = int(self.headers.get("Content-Length") or 0)
            if length > MAX_BODY:
                raise InputError(f"request body of {length} bytes is too large")
            raw = self.rfile.read(length) if length else b""
            body = json.loads(raw) if raw else {}
        except (ValueError, InputError) as exc:
            self._json(400, {"ok": False, "message": f"bad request: {exc}"})
            return
        handler = {"/click": self._click, "/cancel": self._cancel, "/reset": self._reset}.get(route)
        if handler is None:
            self._json(404, {"ok": False, "message": f"no such action {route}"})
            return
        try:
            self._json(200, handler(body))
        except InputError as exc:
            self._json(400, {"ok": False, "message": str(exc)})

    def _click(self, body: Any) -> dict:
        model = self.server.model
        camera = model.camera(time.monotonic())
        if not camera["ok"]:
            raise InputError(f"{camera['text']} (click ignored)")
        click = parse_page_click(body)
        role, ready = model.clicks.add(click, time.monotonic())
        if ready:
            self.server.backend.publish_clicks(ready)
        u, v = (ready[-1].u, ready[-1].v) if ready else (model.clicks.tip.u, model.clicks.tip.v)
        text = (f"tip at ({u:.0f}, {v:.0f}): now click the grasp point (Esc drops the tip)" if not ready else
                f"grasp at ({u:.0f}, {v:.0f}): tip and grasp sent, detecting")
        return {"ok": True, "role": role.value, "u": u, "v": v, "message": text}

    def _cancel(self, body: Any) -> dict:
        dropped = self.server.model.clicks.cancel()
        return {"ok": True, "message": "tip click dropped" if dropped else "no tip click to drop"}

    def _reset(self, body: Any) -> dict:
        self.server.model.clicks.cancel()
        ok, message = self.server.backend.reset()
        return {"ok": ok, "message": message}


class ConsoleServer(ThreadingHTTPServer):
    """HTTP server of the console; ``serve_forever`` in a thread, ``shutdown`` to stop."""

    daemon_threads = True  # a page that never closes its connection does not hold the exit

    def __init__(self, model: ConsoleModel, backend: Backend, host: str, port: int,
                 page: Callable[[], bytes] | None = None):
        self.model, self.backend = model, backend
        self.page = page or PAGE.read_bytes
        try:
            super().__init__((host, port), _Handler)
        except OSError as exc:
            raise InputError(f"cannot serve on {host}:{port}: {exc.strerror or exc}") from None

    @property
    def url(self) -> str:
        host, port = self.server_address[:2]
        return f"http://{host}:{port}/"

    def handle_error(self, request, client_address) -> None:
        """A page that disconnects mid-request is normal; anything else is printed once."""
        import sys
        import traceback

        exc = sys.exc_info()[1]
        if isinstance(exc, (BrokenPipeError, ConnectionResetError, ConnectionAbortedError, TimeoutError)):
            return
        print(f"console: error serving {client_address[0]}: {exc!r}", file=sys.stderr)
        traceback.print_exc(limit=3)
