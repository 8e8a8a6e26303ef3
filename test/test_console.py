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

"""The operator console without rclpy or a browser: the pure part (console_core, console_frames) and the web
server (console_http) against a stand-in for the ROS side."""
from __future__ import annotations

import http.client
import json
import socket
import threading
import time
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from suture_perception.tools import console_http
from suture_perception.tools.console_core import (ClickRole, ClickSequencer, NodeState, PageClick, is_node_status,
                                                  node_status, page_to_pixels, parse_page_click, parse_result,
                                                  path_summary)
from suture_perception.tools.console_frames import FrameMeta, FrameStore, Layout, encode_jpeg, stream_factor
from suture_perception.tools.console_http import ConsoleModel, ConsoleServer
from suture_perception.errors import InputError
from suture_perception.params import load_console_params
from suture_perception.stereo.verify import status_document

W, H = 1536, 1024


def image(w=W, h=H, value=0):
    img = np.full((h, w, 3), value, np.uint8)
    cv2.circle(img, (w // 3, h // 2), 40, (255, 255, 255), -1)
    return img


def meta(seq=1, stamp=1_765_000_000_123_456_789, w=W, h=H):
    return FrameMeta(seq, stamp, "left_optical", w, h)


# ---------------------------------------------------------------------------- frames
def test_frame_store_keeps_only_the_newest_and_wakes_waiters():
    store = FrameStore()
    assert store.wait_newer(0, 0.01) is None  # nothing yet: the page gets "no camera"
    got = []
    waiter = threading.Thread(target=lambda: got.append(store.wait_newer(0, 30.0)))
    waiter.start()
    first = store.put(image(), None, 10, "f", 0.0)
    waiter.join(30.0)
    assert got[0].meta == first
    second = store.put(image(value=9), None, 20, "f", 1.0)
    assert second.seq == first.seq + 1 and store.newest().meta == second
    assert store.wait_newer(first.seq, 0.0).meta == second  # a slow page skips to the newest
    assert store.wait_newer(second.seq, 0.01) is None


def test_right_image_joins_its_frame_and_pair_jpegs_are_redone():
    store = FrameStore()
    store.put(image(), None, 10, "f", 0.0)
    frame = store.newest()
    assert frame.right is None
    old_pair = encode_jpeg(frame, Layout.PAIR, 2, 80)  # no right yet: the left alone
    assert cv2.imdecode(np.frombuffer(old_pair, np.uint8), 1).shape == (H // 2, W // 2, 3)
    store.set_right(10, image(value=50))
    pair = cv2.imdecode(np.frombuffer(encode_jpeg(frame, Layout.PAIR, 2, 80), np.uint8), 1)
    assert pair.shape == (H // 2, W, 3)
    store.set_right(11, image(value=99))  # another stamp: kept for the next frame only
    assert frame.right[0, 0, 0] == 50
    store.put(image(), None, 11, "f", 1.0)
    assert store.newest().right[0, 0, 0] == 99


def test_stream_factor_and_jpeg_size():
    assert stream_factor(832, W, 1280) == 2
    assert stream_factor(3000, W, 8192) == 1
    assert stream_factor(3000, W, 1280) == 2  # max_width caps it
    assert stream_factor(832, 2 * W, 1280) == 4  # left | right
    assert stream_factor(0, W, 1280) == W  # a zero-width page gets a tiny frame, no crash
    store = FrameStore()
    store.put(image(), None, 1, "f", 0.0)
    frame = store.newest()
    jpeg = encode_jpeg(frame, Layout.LEFT, 2, 80)
    assert encode_jpeg(frame, Layout.LEFT, 2, 80) is jpeg  # encoded once, shared by pages
    assert cv2.imdecode(np.frombuffer(jpeg, np.uint8), 1).shape == (H // 2, W // 2, 3)


# ---------------------------------------------------------------------------- clicks
@pytest.mark.parametrize("shown_w", [400.0, 832.5, 1536.0, 3000.0])
@pytest.mark.parametrize("layout", [Layout.LEFT, Layout.PAIR])
def test_page_click_maps_to_full_resolution_pixels_at_any_scale(shown_w, layout):
    left_w = shown_w / 2 if layout is Layout.PAIR else shown_w
    shown_h = left_w * H / W
    for u, v in ((0.0, 0.0), (W - 1.0, H - 1.0), (321.4, 987.25), (1000.0, 3.5)):
        x, y = (u + 0.5) * left_w / W, (v + 0.5) * shown_h / H  # where the page shows (u, v)
        got = page_to_pixels(PageClick(x, y, shown_w, shown_h, layout, meta()))
        np.testing.assert_allclose(got, (u, v), atol=1e-9)
    # the image's outer half pixel clamps onto the first / last pixel
    assert page_to_pixels(PageClick(0.0, 0.0, shown_w, shown_h, layout, meta())) == (0.0, 0.0)


def test_bad_page_clicks_get_a_message():
    shown = dict(shown_w=768.0, shown_h=512.0, frame=meta())
    with pytest.raises(InputError, match="outside the image"):
        page_to_pixels(PageClick(-3.0, 10.0, layout=Layout.LEFT, **shown))
    with pytest.raises(InputError, match="outside the image"):
        page_to_pixels(PageClick(10.0, 600.0, layout=Layout.LEFT, **shown))
    with pytest.raises(InputError, match="right image is shown for reference"):
        page_to_pixels(PageClick(500.0, 10.0, layout=Layout.PAIR, **shown))
    with pytest.raises(InputError, match="not shown"):
        page_to_pixels(PageClick(1.0, 1.0, 0.0, 0.0, Layout.LEFT, meta()))


def page_body(x=100.0, y=50.0, **frame):
    f = {"seq": 3, "stamp_ns": "1765000000123456789", "frame_id": "left_optical", "width": W, "height": H}
    f.update(frame)
    return {"x": x, "y": y, "shown_w": 768.0, "shown_h": 512.0, "layout": "left", "frame": f}


def test_parse_page_click_keeps_the_nanoseconds_and_names_what_is_wrong():
    click = parse_page_click(page_body())
    assert click.frame == FrameMeta(3, 1_765_000_000_123_456_789, "left_optical", W, H)
    with pytest.raises(InputError, match="no camera frame shown"):
        parse_page_click({"x": 1, "y": 1, "shown_w": 1, "shown_h": 1, "frame": None})
    with pytest.raises(InputError, match="x must be a finite number"):
        parse_page_click(page_body(x="left"))
    with pytest.raises(InputError, match="stamp_ns"):
        parse_page_click(page_body(stamp_ns=-5))
    with pytest.raises(InputError, match="layout"):
        parse_page_click(dict(page_body(), layout="top"))
    with pytest.raises(InputError, match="JSON object"):
        parse_page_click([1, 2])


def test_click_sequencer_holds_the_tip_refuses_double_clicks_and_drops_a_lone_tip():
    seq = ClickSequencer(double_click_s=0.4, double_click_px=8.0)
    click = lambda x, y: PageClick(x, y, 768.0, 512.0, Layout.LEFT, meta())  # noqa: E731
    assert seq.add(click(100, 100), now=0.0) == (ClickRole.TIP, [])
    assert seq.tip.u == pytest.approx(100 * 2 - 0.5)
    with pytest.raises(InputError, match="double click"):
        seq.add(click(102, 101), now=0.2)
    assert seq.tip is not None  # the tip stays
    role, out = seq.add(click(300, 200), now=0.3)  # quick but far: a grasp click
    assert role is ClickRole.GRASP and [(p.u, p.v) for p in out] == [(199.5, 199.5), (599.5, 399.5)]
    assert out[1].frame.stamp_ns == meta().stamp_ns and seq.tip is None
    assert seq.add(click(300, 200), now=1.0)[0] is ClickRole.TIP  # same place, later: a new tip
    assert seq.cancel() and seq.tip is None and not seq.cancel()


def test_a_double_click_is_judged_by_the_page_clock_when_the_clicks_carry_it():
    """A loaded server gets the second click of a double click late: the page's times decide."""
    seq = ClickSequencer(double_click_s=0.4, double_click_px=8.0)

    def click(x, t):
        return PageClick(x, 100, 768.0, 512.0, Layout.LEFT, meta(), t)
    assert seq.add(click(100, 50.0), now=0.0)[0] is ClickRole.TIP
    with pytest.raises(InputError, match="double click"):
        seq.add(click(101, 50.1), now=2.0)  # 0.1 s apart on the page, 2 s apart at the server
    assert seq.add(click(101, 51.0), now=2.1)[0] is ClickRole.GRASP  # 1 s on the page: a click
    assert seq.add(click(101, 60.0), now=3.0)[0] is ClickRole.TIP
    assert seq.add(click(101, None), now=3.1)[0] is ClickRole.GRASP  # clocks differ: not compared
    assert parse_page_click(dict(page_body(), t_ms=1500.0)).page_time_s == pytest.approx(1.5)
    with pytest.raises(InputError, match="t_ms"):
        parse_page_click(dict(page_body(), t_ms="soon"))


# ---------------------------------------------------------------------------- node state, results
def test_node_status_from_diagnostics():
    for state in NodeState:
        if state is not NodeState.UNKNOWN:
            status = node_status(0, "m", {"state": state.value, "last_error": "e"}, 0.5, 5.0)
            assert status.state is state and status.last_error == "e" and status.level == "ok"
    assert node_status(0, "", {"state": "waiting_for_grasp_click"}, 0.1, 5.0).text == "waiting for the grasp click"
    assert node_status(2, "", {"state": "lost"}, 0.1, 5.0).level == "error"
    stale = node_status(0, "", {"state": "tracking"}, 9.0, 5.0)
    assert stale.state is NodeState.UNKNOWN and "9 s ago" in stale.text
    assert "never" in node_status(None, "", {}, None, 5.0).text
    assert "'dancing'" in node_status(0, "", {"state": "dancing"}, 0.1, 5.0).text
    assert is_node_status("suture_perception: pipeline", "", "/suture_perception")
    assert is_node_status("x", "/ns/suture_perception", "/ns/suture_perception")
    assert not is_node_status("other: pipeline", "/other", "/suture_perception")


def test_parse_result_reads_the_nodes_status_document():
    verdict = SimpleNamespace(confidence=0.4213, failed=["right_on_thread", "grasp_end"])
    grasp = SimpleNamespace(to_json=lambda: {"position": [0.1, 0.2, 0.3], "orientation": [0, 0, 0, 1]})
    result = SimpleNamespace(verdict=verdict, grasp_pose=grasp, length=0.039)
    doc = status_document(1_765_000_000_123_456_789, "left", result, "low confidence: right_on_thread 0.41")
    assert parse_result(json.dumps(doc)) == {
        "ok": False, "confidence": 0.4213, "failed": ["right_on_thread", "grasp_end"], "length": 0.039,
        "grasp": [0.1, 0.2, 0.3], "stamp_ns": "1765000000123456789", "error": "low confidence: right_on_thread 0.41"}
    ok = parse_result(json.dumps(status_document(5, "left", result)))
    assert ok["ok"] is True and ok["error"] == "" and ok["stamp_ns"] == "5"
    none = parse_result(json.dumps(status_document(5, "left", None, "no thread at the tip click")))
    assert none["grasp"] is None and none["length"] is None and none["error"] == "no thread at the tip click"


def test_parse_result_is_defensive():
    good = parse_result(json.dumps({"stamp": 12, "ok": False, "confidence": 0.42, "length": 0.039,
                                    "failed_checks": ["reprojection", "length"],
                                    "grasp": {"x": 0.1, "y": 0.2, "z": 0.3}}))
    assert good == {"ok": False, "confidence": 0.42, "failed": ["reprojection", "length"], "length": 0.039,
                    "grasp": [0.1, 0.2, 0.3], "stamp_ns": "12", "error": ""}
    assert parse_result('{"stamp": {"sec": "x"}, "error": 3}')["stamp_ns"] is None
    assert parse_result('{"checks": {"a": true, "b": false, "c": {"ok": false}}}')["failed"] == ["b", "c"]
    assert parse_result('{"grasp": [1, 2, "x"], "confidence": NaN, "ok": "yes"}')["grasp"] is None
    assert parse_result('{"confidence": NaN}')["confidence"] is None
    assert "not JSON" in parse_result("{oops")["error"]
    assert "not an object" in parse_result("[1, 2]")["error"]
    assert parse_result("null")["ok"] is None


def test_path_summary():
    pts = np.array([[0, 0, 0.1], [0.003, 0.004, 0.1], [0.003, 0.004, 0.11]])
    s = path_summary(pts)
    assert s["length"] == pytest.approx(0.015) and s["grasp"] == pts[-1].tolist() and s["tip"] == [0, 0, 0.1]
    assert path_summary(np.zeros((0, 3)))["length"] is None


def test_console_parameters_from_the_package_file_and_overrides(tmp_path):
    cfg = load_console_params()
    assert cfg.host == "127.0.0.1" and 0 < cfg.port < 65536 and cfg.node == "/suture_perception"
    override = tmp_path / "p.yaml"
    override.write_text("suture_perception_console:\n  ros__parameters:\n    console:\n      port: 9000\n")
    assert load_console_params(override).port == 9000
    override.write_text("suture_perception_console:\n  ros__parameters:\n    console:\n      port: 70000\n")
    with pytest.raises(InputError, match="console.port"):
        load_console_params(override)


# ---------------------------------------------------------------------------- web server
class FakeBackend:
    def __init__(self):
        self.published, self.resets = [], 0

    def publish_clicks(self, clicks):
        self.published.extend(clicks)

    def reset(self):
        self.resets += 1
        return True, "reset: done"


@pytest.fixture
def server(monkeypatch):
    monkeypatch.setattr(console_http, "POLL_S", 0.2)
    model = ConsoleModel(load_console_params(), "/left/image_raw")
    backend = FakeBackend()
    srv = ConsoleServer(model, backend, "127.0.0.1", 0)
    thread = threading.Thread(target=srv.serve_forever, daemon=True)
    thread.start()
    yield srv, model, backend
    srv.shutdown()
    srv.server_close()
    thread.join(10.0)


def request(srv, method, path, body=None):
    conn = http.client.HTTPConnection(*srv.server_address[:2], timeout=30)
    conn.request(method, path, body=None if body is None else json.dumps(body),
                 headers={"Content-Type": "application/json"})
    resp = conn.getresponse()
    data = resp.read()
    conn.close()
    return resp.status, dict(resp.getheaders()), data


def put_frame(model, stamp=1_765_000_000_123_456_789):
    meta = model.live.put(image(), None, stamp, "left_optical", time.monotonic())
    model.frame_arrived(time.monotonic())
    return meta


def test_server_without_camera_answers_with_messages(server):
    srv, model, backend = server
    status, _, page = request(srv, "GET", "/")
    assert status == 200 and b'id="live"' in page
    assert request(srv, "GET", "/frame?after=0&w=800")[0] == 204
    state = json.loads(request(srv, "GET", "/state")[2])
    assert not state["camera"]["ok"] and "is the camera running" in state["camera"]["text"]
    assert state["node"]["state"] == "unknown"
    status, _, body = request(srv, "POST", "/click", page_body())
    assert status == 400 and "is the camera running" in json.loads(body)["message"] and not backend.published
    assert request(srv, "GET", "/nothing")[0] == 404


def test_server_streams_frames_and_publishes_clicks(server):
    srv, model, backend = server
    meta = put_frame(model)
    status, headers, jpeg = request(srv, "GET", "/frame?after=0&w=800")
    assert status == 200 and headers["X-Seq"] == str(meta.seq) and headers["X-Stamp-Ns"] == str(meta.stamp_ns)
    assert (headers["X-Frame-Id"], headers["X-Width"], headers["X-Height"]) == ("left_optical", str(W), str(H))
    assert cv2.imdecode(np.frombuffer(jpeg, np.uint8), 1).shape == (H // 2, W // 2, 3)
    assert request(srv, "GET", f"/frame?after={meta.seq}")[0] == 204  # nothing newer
    body = page_body(x=100.0, y=50.0, seq=meta.seq, stamp_ns=str(meta.stamp_ns))
    status, _, answer = request(srv, "POST", "/click", body)
    assert status == 200 and json.loads(answer)["role"] == "tip" and not backend.published
    assert json.loads(request(srv, "GET", "/state")[2])["tip"]["u"] == pytest.approx(199.5)
    status, _, answer = request(srv, "POST", "/click", dict(body, x=500.0, y=400.0))
    assert status == 200 and json.loads(answer)["role"] == "grasp"
    assert [(c.u, c.v, c.frame.stamp_ns, c.frame.frame_id) for c in backend.published] == [
        (199.5, 99.5, meta.stamp_ns, "left_optical"), (999.5, 799.5, meta.stamp_ns, "left_optical")]
    status, _, answer = request(srv, "POST", "/click", dict(body, x=900.0))
    assert status == 400 and "outside the image" in json.loads(answer)["message"]
    assert request(srv, "POST", "/click", None)[0] == 400
    assert json.loads(request(srv, "POST", "/cancel", {})[2])["message"] == "no tip click to drop"
    assert json.loads(request(srv, "POST", "/reset", {})[2]) == {"ok": True, "message": "reset: done"}
    assert backend.resets == 1


def test_two_pages_both_get_the_next_frame_and_a_vanished_page_does_no_harm(server):
    srv, model, _ = server
    first = put_frame(model)
    # a page that asks for a frame and disconnects before the answer
    sock = socket.create_connection(srv.server_address[:2], timeout=10)
    sock.sendall(f"GET /frame?after={first.seq} HTTP/1.1\r\nHost: x\r\n\r\n".encode())
    sock.close()
    results = []

    def page():
        results.append(request(srv, "GET", f"/frame?after={first.seq}&w=400"))

    pages = [threading.Thread(target=page) for _ in range(2)]
    for p in pages:
        p.start()
    # whether the pages are already waiting or ask after it came, both get the new frame
    second = put_frame(model, stamp=first.stamp_ns + 66_000_000)
    for p in pages:
        p.join(30.0)
    assert [(s, h["X-Seq"]) for s, h, _ in results] == [(200, str(second.seq))] * 2
    assert results[0][2] == results[1][2]  # one encoding for both
    assert request(srv, "GET", "/state")[0] == 200  # the server still serves


def test_model_reports_a_stopped_camera_and_the_node_state():
    model = ConsoleModel(load_console_params(), "/left/image_raw")
    now = 1000.0
    model.live.put(image(), None, 5, "f", now - 10.0)  # the last image came 10 s ago
    camera = model.camera(now)
    assert not camera["ok"] and "for 10 s" in camera["text"]
    model.set_diagnostics(1, "tracking frame failed", {"state": "tracking", "last_error": "x"}, now - 1.0)
    model.set_result('{"ok": true, "confidence": 0.9}', now)
    model.set_path(path_summary(np.array([[0, 0, 0.1], [0, 0.01, 0.1]])))
    state = model.state(now, path_after=0)
    assert state["node"] == {"state": "tracking", "level": "warn", "text": "tracking",
                             "message": "tracking frame failed",
                             "last_error": "x", "latency_ms": ""}
    assert state["result"]["confidence"] == 0.9 and state["path"]["length"] == pytest.approx(0.01)
    assert model.state(now, path_after=state["path_seq"])["path"] is None  # sent once per new Path
    assert model.state(now + 60.0, 0)["node"]["state"] == "unknown"  # diagnostics stopped
