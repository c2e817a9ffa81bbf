"""The operator page in headless Chromium (Playwright), against a real served console.

Timing tests run with the 3D view off: in headless Chromium WebGL is software-rendered
(SwiftShader), and each viser frame takes tens of milliseconds of a loaded test machine's CPU.
The page embeds the view cross-site, in its own renderer process (docs/design.md §10.2);
``bench/page_bench.py`` measures the heartbeats with it on. The scene test runs with the 3D
view on.
"""

from __future__ import annotations

import io
import json
import math
import os
import time
from pathlib import Path

import httpx
import numpy as np
from mcap.reader import make_reader
from PIL import Image
from playwright.sync_api import expect

ROOT = Path(__file__).resolve().parents[2]
ARTIFACTS = ROOT / "artifacts"
STOP_WITHIN = 0.3  # s, docs/design.md §10 (0.25 s staleness + one tick + polling)


# -- helpers --------------------------------------------------------------------------------
_http = httpx.Client(timeout=5)  # one client: a new one per call costs ~0.1 s (TLS setup)


def state(c) -> dict:
    return _http.get(c.url + "/api/state").json()


def progress(c, q0) -> float:
    """Head travel (m) along its initial forward direction −e_1 since ``q0``."""
    q = state(c)["q"]
    th = q0[2]
    return -((q[0] - q0[0]) * math.cos(th) + (q[1] - q0[1]) * math.sin(th))


def open_console(page, c, owner: bool | None = True, url: str | None = None):
    page.goto(url or c.page_url())
    page.wait_for_function("() => window.snakeConsole && snakeConsole.controlOpen"
                           " && snakeConsole.lastState !== null")
    if owner is not None:
        page.wait_for_function(f"() => snakeConsole.owner === {str(owner).lower()}")
    return page


def joystick_press(page, up: float = 0.8, right: float = 0.0):
    box = page.locator("#joystick").bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    r = box["width"] / 2 * 0.8
    page.mouse.move(cx, cy)
    page.mouse.down()
    page.mouse.move(cx + right * r, cy - up * r, steps=4)


def loop_cmd(c) -> tuple[list[float], str]:
    """The command of the loop's latest tick, read from its snapshot in-process (an HTTP round
    trip can take ~0.1 s when the loop thread holds the GIL: too coarse to time a stop)."""
    snap = c.loop.snapshot()
    return [float(v) for v in snap.state.cmd], str(snap.state.status)


def time_until_stopped(c, timeout: float = 2.0) -> float:
    """Seconds until the loop's tick carries a zero command, polled every ~5 ms."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        cmd, status = loop_cmd(c)
        if cmd == [0.0, 0.0]:
            elapsed = time.monotonic() - t0
            c.age_at_stop = c.gate.state()["age"]  # since the last message the server got
            # /api/state says so too (its payload may be up to 20 ms old: a shared cache)
            deadline = time.monotonic() + 0.2
            while state(c)["cmd"] != [0.0, 0.0]:
                assert time.monotonic() < deadline, "/api/state disagrees with the loop"
                time.sleep(0.01)
            return elapsed
        time.sleep(0.005)
    raise AssertionError(f"still moving {timeout} s later: {cmd} {status}")


def assert_stationary(c, dt: float = 0.3):
    """Head pose unchanged (1 mm, 0.01 rad) and joints within encoder noise (a few ticks).

    /api/state is served from a cache up to 20 ms old, so the first reading waits that long:
    otherwise it can predate the stop by a tick or two of full joint speed."""
    time.sleep(0.05)
    q1 = state(c)["q"]
    time.sleep(dt)
    q2 = state(c)["q"]
    assert math.dist(q1[:2], q2[:2]) < 1e-3 and abs(q1[2] - q2[2]) < 1e-2, (q1, q2)
    assert max(abs(a - b) for a, b in zip(q1[3:], q2[3:], strict=True)) < 0.01, (q1, q2)


def wait_estopped(c, timeout: float = 2.0) -> None:
    """The E-stop travels over the control socket: wait for the gate to latch it."""
    t0 = time.monotonic()
    while not c.gate.estopped:
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"E-stop not latched after {timeout} s: {c.gate.state()}")
        time.sleep(0.01)


def wait_moving(c, timeout: float = 3.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        cmd, status = loop_cmd(c)
        if cmd[0] > 0.0:
            return state(c)
        time.sleep(0.01)
    raise AssertionError(f"not moving: {status} {c.gate.state()}")


def assert_progress(c, q0, at_least: float) -> float:
    moved = progress(c, q0)
    s = state(c)
    assert moved > at_least, (moved, s["status"], s["status_message"], s["cmd"], s["lifted"])
    return moved


# -- tests ----------------------------------------------------------------------------------
def test_page_loads_with_scene_and_screenshot(make_console, new_page):
    c = make_console(scene=True, camera=True)
    page = new_page(1400, 860)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    open_console(page, c)
    page.frame_locator("#viser").locator("canvas").first.wait_for(state="attached", timeout=60000)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        sc = httpx.get(c.url + "/api/scene").json()
        if sc["viser_clients"] >= 1 and sc["frames"] > 5:
            break
        time.sleep(0.2)
    n = c.loop.robot.n
    nodes = set(sc["nodes"])
    assert sc["viser_clients"] >= 1, sc
    assert {f"/snake/link_{i}" for i in range(1, n + 1)} <= nodes
    assert {"/snake/link_2/wheel_l", "/snake/link_2/wheel_r", "/obstacles/points",
            "/map/occupancy", "/field/path", "/field/goal"} <= nodes
    assert sc["errors"] == 0
    q0 = state(c)["q"]
    joystick_press(page, up=0.9, right=0.3)  # drive a little so the picture has a trail
    time.sleep(2.0)
    page.mouse.up()
    assert progress(c, q0) > 0.01
    time.sleep(1.5)
    page.wait_for_function("() => snakeConsole.camera.frames >= 3", timeout=60000)
    ARTIFACTS.mkdir(exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "console.png"), timeout=90000)
    if os.environ.get("SNAKE_UPDATE_DOCS"):  # refresh the README's pictures on request
        page.screenshot(path=str(ROOT / "docs" / "img" / "console.png"), timeout=90000)
        phone = new_page(390, 844, has_touch=True, is_mobile=True, device_scale_factor=2)
        open_console(phone, c, owner=False)
        phone.wait_for_function("() => snakeConsole.camera.frames >= 3", timeout=60000)
        phone.screenshot(path=str(ROOT / "docs" / "img" / "console_phone.png"), timeout=90000)
    assert not errors, errors


def test_joystick_drives_forward_and_release_stops(make_console, new_page):
    c = make_console()
    page = open_console(new_page(), c)
    # on a laptop screen the joystick is in view without scrolling (the camera, state and
    # autonomy cards come after it)
    box, view = page.locator("#joystick").bounding_box(), page.viewport_size
    assert 0 <= box["y"] and box["y"] + box["height"] <= view["height"], (box, view)
    q0 = state(c)["q"]
    joystick_press(page, up=0.8)
    wait_moving(c)
    time.sleep(0.2)
    s = state(c)
    assert s["cmd"][0] > 0.05 and abs(s["cmd"][1]) < 0.02  # straight up: forward, no turn
    time.sleep(1.0)
    moved = progress(c, q0)
    assert moved > 0.04, moved  # ~0.08 m/s for ~1 s
    page.mouse.up()
    assert time_until_stopped(c) < STOP_WITHIN
    assert_stationary(c)
    q1 = state(c)["q"]
    joystick_press(page, up=0.0, right=-0.9)  # pure left: turns counter-clockwise in place
    time.sleep(0.5)
    s = state(c)
    assert s["cmd"][0] == 0.0 and s["cmd"][1] > 0.3 and s["q"][2] > q1[2] + 0.1
    page.mouse.up()
    assert time_until_stopped(c) < STOP_WITHIN


def test_paused_page_stops(make_console, new_page):
    c = make_console()
    page = open_console(new_page(), c)
    joystick_press(page)
    wait_moving(c)
    cdp = page.context.new_cdp_session(page)
    cdp.send("Debugger.enable")
    cdp.send("Debugger.pause")
    try:
        elapsed = time_until_stopped(c)
        since_last = c.age_at_stop  # since the last heartbeat the server got from the page
        # The server stops 0.25 s after the last heartbeat (+ one tick); the page's last one
        # went out up to one heartbeat period (50 ms) before the pause took effect.
        assert since_last < STOP_WITHIN, since_last
        assert elapsed < STOP_WITHIN + 0.05, elapsed
        s = state(c)
        assert s["status"] == "stale_command"
        assert s["control"]["clients"] == 1 and s["control"]["owner"]  # socket still open
        assert_stationary(c)
    finally:
        cdp.send("Debugger.resume")
    page.mouse.up()


def test_keyboard_drives_and_escape_estops(make_console, new_page):
    c = make_console()
    page = open_console(new_page(), c)
    page.locator("#status").click()  # focus the parent page, not the 3D view
    q0 = state(c)["q"]
    page.keyboard.down("w")
    wait_moving(c)
    time.sleep(0.5)
    page.keyboard.up("w")
    assert time_until_stopped(c) < STOP_WITHIN
    assert_progress(c, q0, 0.02)
    page.keyboard.press("Escape")
    page.wait_for_function("() => snakeConsole.lastState && snakeConsole.lastState.estop")
    wait_estopped(c)


def test_estop_latches_until_cleared(make_console, new_page):
    c = make_console()
    page = open_console(new_page(), c)
    page.locator("#estop").click()
    wait_estopped(c)
    page.wait_for_function("() => snakeConsole.lastState && snakeConsole.lastState.status"
                           " === 'e_stop'")
    expect(page.locator("#estop")).to_have_class("latched")
    joystick_press(page)  # pushing the stick does nothing while latched
    time.sleep(0.6)
    s = state(c)
    assert s["cmd"] == [0.0, 0.0] and s["status"] == "e_stop"
    page.mouse.up()
    page.locator("#clear").click()
    page.wait_for_function("() => snakeConsole.lastState && !snakeConsole.lastState.estop")
    assert not c.gate.estopped
    joystick_press(page)
    wait_moving(c)
    # E-stop while driving: stop within the limit, and stays stopped with the stick held
    page.keyboard.press("Escape")
    assert time_until_stopped(c) < STOP_WITHIN
    time.sleep(0.4)
    assert state(c)["cmd"] == [0.0, 0.0]
    page.mouse.up()


def test_second_page_cannot_drive_until_it_takes_over(make_console, new_page):
    c = make_console()
    a = open_console(new_page(), c, owner=True)
    b = open_console(new_page(), c, owner=False)
    expect(b.locator("#take")).to_be_visible()
    expect(a.locator("#take")).to_be_hidden()
    b.wait_for_function("() => /another/.test(document.getElementById('control').textContent)")
    joystick_press(b)
    time.sleep(0.6)
    assert state(c)["cmd"] == [0.0, 0.0]
    b.mouse.up()
    b.locator("#take").click()
    b.wait_for_function("() => snakeConsole.owner === true")
    a.wait_for_function("() => snakeConsole.owner === false")
    expect(a.locator("#take")).to_be_visible()
    q0 = state(c)["q"]
    joystick_press(b)
    wait_moving(c)
    time.sleep(0.5)
    assert_progress(c, q0, 0.02)
    joystick_press(a)  # the old owner cannot interfere
    b.mouse.up()
    assert time_until_stopped(c) < STOP_WITHIN
    time.sleep(0.3)
    assert state(c)["cmd"] == [0.0, 0.0]
    a.mouse.up()


def test_closing_the_drivers_page_stops(make_console, new_page):
    c = make_console()
    page = open_console(new_page(), c)
    joystick_press(page)
    wait_moving(c)
    page.close()
    assert time_until_stopped(c) < STOP_WITHIN
    assert state(c)["status"] in ("stale_command", "idle")


def test_without_token_a_non_loopback_server_refuses_control(make_console, new_page):
    token = "browser-token-0123456789"
    c = make_console(host="0.0.0.0", token=token)
    page = new_page()
    page.goto(c.url + "/")
    page.wait_for_function("() => !document.getElementById('banner').classList"
                           ".contains('hidden')")
    assert "token" in page.locator("#banner").text_content()
    page.wait_for_function("() => snakeConsole.lastState !== null")  # watching still works
    assert page.evaluate("snakeConsole.owner") is False
    joystick_press(page)
    time.sleep(0.6)
    page.mouse.up()
    assert state(c)["cmd"] == [0.0, 0.0]
    assert c.gate.owner() is None
    good = open_console(new_page(), c, url=c.page_url())
    # the token leaves the address once the page has its cookie, and the page still drives,
    # lists the recordings and downloads them on the cookie alone
    assert "token" not in good.url and good.url.rstrip("/") == c.url
    joystick_press(good)
    wait_moving(c)
    good.mouse.up()
    good.wait_for_function("() => snakeConsole.lastState && snakeConsole.owner")
    listed = good.evaluate("fetch('/api/recordings').then((r) => r.status)")
    assert listed == 200
    good.reload()  # a reload without the token in the address: the cookie still holds
    good.wait_for_function("() => snakeConsole.controlOpen && snakeConsole.lastState")
    assert good.evaluate("fetch('/api/recordings').then((r) => r.status)") == 200


def test_recording_toggle_gives_an_mcap_file(make_console, new_page):
    c = make_console()
    page = open_console(new_page(), c)
    page.locator("#record").click()
    page.wait_for_function("() => snakeConsole.lastState.recording !== null")
    page.wait_for_function("() => document.getElementById('record').textContent"
                           " === 'Stop recording'")
    time.sleep(0.6)
    page.locator("#record").click()
    page.wait_for_function("() => snakeConsole.lastState.recording === null")
    link = page.locator("#recordings a").first
    link.wait_for()
    with page.expect_download() as dl:
        link.click()
    data = Path(dl.value.path()).read_bytes()
    reader = make_reader(io.BytesIO(data))
    topics: dict[str, int] = {}
    for _, channel, message in reader.iter_messages():
        topics[channel.topic] = topics.get(channel.topic, 0) + 1
        assert message.data.startswith(b"{")
    assert topics.get("/snake/meta") == 1 and topics.get("/snake/state", 0) > 10


def test_panel_controls_reach_the_loop(make_console, new_page):
    c = make_console()
    page = open_console(new_page(), c)
    page.locator("input[name=case][value='1']").check()
    page.select_option("#modeset", "full")
    page.fill("#param-a_o", "12.5")
    page.locator("#apply").click()
    page.wait_for_function("() => document.getElementById('params-msg').textContent"
                           " === 'applied'")
    page.fill("#param-alpha", "2")  # α must be < 0
    page.locator("#apply").click()
    page.wait_for_function("() => document.getElementById('params-msg').classList"
                           ".contains('err')")
    assert "alpha" in page.locator("#params-msg").text_content()
    page.locator("#reset").click()
    deadline = time.monotonic() + 3
    while time.monotonic() < deadline:
        kinds = [a["type"] for a in c.loop.actions_posted]
        if len(kinds) >= 4:
            break
        time.sleep(0.05)
    # case and mode_set go out as two concurrent requests: either may arrive first
    assert sorted(kinds[:3]) == ["case", "mode_set", "params"] and kinds[3:] == ["reset"], kinds
    s = state(c)
    assert s["case"] == 1 and s["mode_set"] == "full" and s["params"]["a_o"] == 12.5
    page.wait_for_function("() => document.getElementById('st-mode').textContent"
                           ".includes('full')")


def test_tablet_layout_and_touch_drive(make_console, new_page):
    c = make_console()
    page = new_page(800, 1200, has_touch=True, is_mobile=True)
    open_console(page, c)
    view = page.locator("#view").bounding_box()
    panel = page.locator("#panel").bounding_box()
    assert panel["y"] >= view["y"] + view["height"] - 1  # stacked: the panel under the view
    expect(page.locator("#estop")).to_be_visible()
    page.locator("#joystick").scroll_into_view_if_needed()
    box = page.locator("#joystick").bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    cdp = page.context.new_cdp_session(page)

    def touch(kind: str, y: float) -> None:
        points = [] if kind == "touchEnd" else [{"x": cx, "y": y, "id": 1}]
        cdp.send("Input.dispatchTouchEvent", {"type": kind, "touchPoints": points})

    q0 = state(c)["q"]
    touch("touchStart", cy)
    for k in range(1, 6):
        touch("touchMove", cy - k * box["height"] * 0.08)
    wait_moving(c)
    time.sleep(0.5)
    assert_progress(c, q0, 0.02)
    touch("touchEnd", cy)
    assert time_until_stopped(c) < STOP_WITHIN


GAMEPAD_STUB = """
window.__pad = {connected: true, index: 0, id: "stub", mapping: "standard",
  axes: [0, 0, 0, 0], buttons: Array.from({length: 17}, () => ({pressed: false, value: 0}))};
navigator.getGamepads = () => [window.__pad];
"""


def test_gamepad_needs_the_dead_man_button(make_console, new_page):
    c = make_console()
    page = new_page()
    page.add_init_script(GAMEPAD_STUB)
    open_console(page, c)
    page.evaluate("window.__pad.axes[1] = -1")  # stick full forward, no enable button
    time.sleep(0.5)
    assert loop_cmd(c)[0] == [0.0, 0.0]
    q0 = state(c)["q"]
    page.evaluate("window.__pad.buttons[4].pressed = true")  # hold LB
    wait_moving(c)
    time.sleep(0.5)
    assert_progress(c, q0, 0.02)
    assert loop_cmd(c)[0][0] == c.gate.limits.v_t_max
    page.evaluate("window.__pad.buttons[4].pressed = false")  # let go of the dead-man
    assert time_until_stopped(c) < STOP_WITHIN


def test_heartbeat_is_20_hz_with_increasing_seq(make_console, new_page):
    c = make_console()
    page = open_console(new_page(), c)
    seen: list[int] = []
    inner = c.gate.handle

    def spy(client, msg):
        if getattr(msg, "type", "") == "teleop":
            seen.append(msg.seq)
        return inner(client, msg)

    c.gate.handle = spy
    time.sleep(2.0)
    c.gate.handle = inner
    assert 30 <= len(seen) <= 50, len(seen)  # 20 Hz, also while idle (zero command)
    assert all(b > a for a, b in zip(seen, seen[1:], strict=False))
    assert page.evaluate("snakeConsole.errors") == 0


def _ink_columns(png: bytes) -> float:
    """Fraction of an element screenshot's columns that hold text (a pixel far from the
    row's background, its most common colour)."""
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    colours, counts = np.unique(img.reshape(-1, 3), axis=0, return_counts=True)
    background = colours[np.argmax(counts)]
    ink = np.abs(img - background).sum(axis=2) > 120
    return float(ink.any(axis=0).mean())


def test_the_page_shows_each_devices_status_with_the_masked_self_readings(make_console, new_page,
                                                                         tmp_path):
    """The body curled into a U from the start (joints 1-4 at 45°, as in test_self_view): the
    link sensors read the robot itself, the driver masks it, and the page's devices row says
    so with the count the backend reports. Looked at in the pixels: the row is drawn, and its
    text grows as the count does."""
    field = {"name": "hook", "bounds": [-1.0, -1.0, 1.0, 1.0],
             "robot": {"head": [0.0, 0.0, math.pi], "phi": [math.pi / 4] * 4 + [0.0] * 4},
             "obstacles": [], "goal": {"center": [0.5, 0.5], "radius": 0.1},
             "path": [[0.0, 0.0], [0.5, 0.5]]}
    path = tmp_path / "hook.json"
    path.write_text(json.dumps(field))
    c = make_console(field=str(path))
    page = new_page(1400, 860)
    open_console(page, c)
    row = page.locator("#st-devices")
    expect(row).to_contain_text("readings of the robot itself masked", timeout=30000)
    text = row.text_content()
    served = httpx.get(c.url + "/api/state").json()["health"]["devices"]
    assert "range sensors: ok; " in text and "laser: ok" in text, text
    count = int(text.split("range sensors: ok; ")[1].split(" ")[0])
    assert count >= 2 and served["range_sensors"].startswith("ok; "), (text, served)
    ink = _ink_columns(row.screenshot())
    assert ink > 0.3, ink  # the row is drawn: text across most of its width
    # The count keeps rising while the loop reads (30 Hz): the page follows it.
    page.wait_for_function(
        f"() => parseInt(document.querySelector('#st-devices').textContent"
        f".split('range sensors: ok; ')[1]) > {count}", timeout=30000)
