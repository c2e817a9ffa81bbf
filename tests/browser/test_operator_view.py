"""The operator's view in headless Chromium: the head camera's frames arrive and change, the
E-stop stays at hand (sticky header at phone and tablet sizes, Esc from the 3D view), the 3D
view is cross-site (its own renderer process), and a fresh page says ``idle``."""

from __future__ import annotations

import io
import time

import numpy as np
from PIL import Image
from test_web_browser import open_console, state, wait_estopped, wait_moving


def canvas_pixels(page) -> np.ndarray:
    png = page.locator("#cam-canvas").screenshot(timeout=60000)
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def test_camera_frames_arrive_change_and_are_recorded(make_console, new_page):
    c = make_console(camera=True)
    page = open_console(new_page(1400, 860), c)
    page.wait_for_function("() => snakeConsole.camera.frames >= 3", timeout=60000)
    close = ("() => { const m = snakeConsole.lastState;"
             " return typeof m.min_d === 'number' && m.min_d < m.params.d0; }")
    before = page.evaluate(close)
    first = canvas_pixels(page)
    after = page.evaluate(close)
    assert first.std() > 10  # a picture (floor, walls, sky), not a blank canvas
    top = first[2:8, :, :].reshape(-1, 3).mean(axis=0)  # the warning bar and frame are red
    warned = bool(top[0] > 150 and top[1] < 60 and top[2] < 60)
    if before == after:  # (the state may change while the screenshot is taken)
        assert warned == before, (top, before)
    c.loop.start_recording()
    page.keyboard.down("w")
    wait_moving(c)
    page.wait_for_function("() => snakeConsole.camera.frames >= 15", timeout=60000)
    time.sleep(1.5)
    moved = canvas_pixels(page)
    page.keyboard.up("w")
    diff = np.abs(moved - first).sum(axis=2) > 40
    assert diff.mean() > 0.02, diff.mean()  # the robot moved: the view changed
    s = state(c)
    assert s["camera"]["problem"] is None and s["camera"]["frames"] >= 15
    assert s["status"] != "degraded"
    path = c.loop.stop_recording()
    from console.record.recording import read_messages
    frames = [m for t, m in read_messages(path, ["/snake/camera"])]
    assert len(frames) >= 3 and all(m["format"] == "jpeg" for m in frames)
    img = Image.open(io.BytesIO(__import__("base64").b64decode(frames[-1]["data"])))
    assert img.size == (320, 240)


def test_fresh_page_is_idle_and_the_view_is_cross_site(make_console, new_page):
    c = make_console(scene=True)
    page = new_page(1400, 860)
    page.goto(c.page_url())
    page.wait_for_function("() => snakeConsole.lastState !== null && snakeConsole.view", timeout=30000)
    src = page.evaluate("document.getElementById('viser').src")
    assert src.startswith("http://localhost:") and "/viser/" in src  # the page is on 127.0.0.1
    page.wait_for_function("() => document.getElementById('st-status').textContent === 'idle'",
                           timeout=30000)


GL_FRAMES = """
window.__glFrames = 0;
let tick = 0, drawn = -1;
const raf = window.requestAnimationFrame.bind(window);  // the browser's, before embed.js caps it
(function count() { tick += 1; raf(count); })();
for (const C of [window.WebGLRenderingContext, window.WebGL2RenderingContext]) {
  for (const m of ["drawElements", "drawArrays", "drawElementsInstanced", "drawArraysInstanced"]) {
    const f = C && C.prototype[m];
    if (!f) continue;
    C.prototype[m] = function (...args) {
      if (drawn !== tick) { drawn = tick; window.__glFrames += 1; }
      return f.apply(this, args);
    };
  }
}
"""
"""Counts the animation frames in which a page drew anything with WebGL."""


def _view_fps(page, seconds: float = 3.0) -> float:
    page.frame_locator("#viser").locator("canvas").first.wait_for(state="attached", timeout=60000)
    view = next(f for f in page.frames if "/viser/" in f.url)
    view.wait_for_function("() => window.__glFrames > 0", timeout=60000)
    page.keyboard.down("w")  # a moving robot: viser draws when its scene changes
    page.wait_for_timeout(1000)
    n0 = view.evaluate("window.__glFrames")
    page.wait_for_timeout(seconds * 1000)
    n = view.evaluate("window.__glFrames") - n0
    page.keyboard.up("w")
    return n / seconds


def test_cross_site_view_renders_at_its_capped_frame_rate(make_console, new_page):
    # viser redraws when its scene changes, as fast as the machine lets it (on software WebGL
    # each frame costs a core for tens to hundreds of ms); the cap (embed.js) leaves the cores
    # to the page and the server. On a loaded 2-core machine uncapped frames came at 2.3/s, so
    # the test cannot tell a missing cap there; on a quiet one it can.
    cap = 5.0
    c = make_console(scene=True, settings={"view_fps_cross_site": cap})
    page = new_page(1400, 860)
    page.add_init_script(GL_FRAMES)
    page = open_console(page, c)
    page.wait_for_function("() => snakeConsole.view")
    assert "fps=5" in page.evaluate("document.getElementById('viser').src")
    fps = _view_fps(page)
    assert 0 < fps <= cap + 1, fps


def test_escape_inside_the_3d_view_latches_the_estop(make_console, new_page):
    c = make_console(scene=True)
    page = open_console(new_page(1400, 860), c)
    page.wait_for_function("() => snakeConsole.view")
    page.frame_locator("#viser").locator("canvas").first.wait_for(state="attached", timeout=60000)
    page.locator("#viser").click(timeout=60000)  # the focus is inside the iframe now
    assert page.evaluate("document.activeElement.id") == "viser"
    page.keyboard.press("Escape")
    wait_estopped(c)


def test_escape_in_a_form_input_latches_the_estop(make_console, new_page):
    c = make_console()
    page = open_console(new_page(), c)
    page.locator("#param-a_o").focus()
    page.keyboard.press("Escape")
    wait_estopped(c)


def test_estop_stays_at_hand_when_scrolled(make_console, new_page):
    for width, height in ((390, 844), (800, 1200)):
        c = make_console()
        page = open_console(new_page(width, height, has_touch=True, is_mobile=True), c)
        page.evaluate("window.scrollTo(0, document.body.scrollHeight)")
        page.wait_for_function("() => window.scrollY > 300")
        box = page.locator("#estop").bounding_box()
        assert box is not None and 0 <= box["y"] and box["y"] + box["height"] <= height, box
        # a real tap at its place on screen (not a scripted click)
        page.touchscreen.tap(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
        wait_estopped(c)
        assert page.evaluate("window.scrollY") > 300  # still scrolled: the header came along
        c.close()


def test_viewport_allows_zoom_and_status_is_announced(make_console, new_page):
    c = make_console()
    page = open_console(new_page(), c)
    assert "user-scalable" not in page.get_attribute("meta[name=viewport]", "content")
    assert page.get_attribute("#banner", "aria-live") == "assertive"
    live = page.locator("#st-status").locator("xpath=..")
    assert live.get_attribute("aria-live") == "polite"
