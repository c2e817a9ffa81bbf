"""The teleop heartbeat from a Worker (web_assets/js/beat_worker.js, docs/design.md §10.5).

A busy main thread (a 3D view rendering on a slow laptop) no longer delays the heartbeat; a
hung one still stops the robot as soon as the server's own timeout would: the Worker holds
each command of the page for that timeout and then sends one neutral heartbeat marked
``stalled``. The page-sent heartbeat (``?beat=page``) is the baseline each test checks
against, so the tests fail if the Worker does not carry the heartbeat.
"""

from __future__ import annotations

import time

from tests.browser.test_web_browser import (
    STOP_WITHIN,
    open_console,
    time_until_stopped,
    wait_moving,
)

BUSY = """ms => { const t0 = performance.timeOrigin + performance.now();
  while (performance.now() + performance.timeOrigin - t0 < ms) {}
  return [t0, performance.timeOrigin + performance.now()]; }"""
"""Blocks the page's main thread for ``ms``; returns the block's [start, end] in epoch ms."""


def spy_teleop(c) -> list[tuple[float, object]]:
    """(server monotonic time, message) of every teleop message the gate gets from now on."""
    got: list[tuple[float, object]] = []
    inner = c.gate.handle

    def spy(client, msg):
        if getattr(msg, "type", "") == "teleop":
            got.append((time.monotonic(), msg))
        return inner(client, msg)

    c.gate.handle = spy
    return got


def sends_during_blocks(page, blocks: int = 3, ms: float = 150.0) -> list[int]:
    """Heartbeats the page's sender handed to its socket inside each of ``blocks`` main-thread
    blocks of ``ms`` (the sender's own send times, epoch ms)."""
    spans = []
    for _ in range(blocks):
        spans.append(page.evaluate(BUSY, ms))
        page.wait_for_timeout(300)
    sends = page.evaluate("snakeConsole.sendTimes.slice()")
    return [sum(a < t < b for t in sends) for a, b in spans]


def test_the_worker_keeps_the_heartbeat_while_the_page_is_busy(make_console, new_page):
    c = make_console()
    page = open_console(new_page(), c)
    assert page.evaluate("snakeConsole.beatMode") == "worker"
    page.locator("#status").click()
    page.keyboard.down("w")
    wait_moving(c)
    got = spy_teleop(c)
    counts = sends_during_blocks(page)
    page.keyboard.up("w")
    assert time_until_stopped(c) < STOP_WITHIN
    # 150 ms blocks at 20 Hz: about 3 heartbeats in each, where the page itself sends none
    assert min(counts) >= 1, counts
    assert sum(counts) >= 5, counts
    assert not any(m.stalled for _, m in got)  # 150 ms is well inside the 0.25 s lease


def test_the_page_sent_heartbeat_stops_while_the_page_is_busy(make_console, new_page):
    """The baseline: with ``?beat=page`` nothing goes out while the main thread is blocked."""
    c = make_console()
    page = open_console(new_page(), c, url=c.page_url() + ("&" if "?" in c.page_url() else "?")
                        + "beat=page")
    assert page.evaluate("snakeConsole.beatMode") == "page"
    counts = sends_during_blocks(page, blocks=2)
    assert counts == [0, 0], counts


def test_a_hung_page_stops_the_robot_within_the_timeout(make_console, new_page):
    c = make_console()
    page = open_console(new_page(), c)
    page.locator("#status").click()
    page.keyboard.down("w")
    wait_moving(c)
    got = spy_teleop(c)
    page.evaluate(f"setTimeout(() => ({BUSY})(1500), 0)")  # hangs the page for 1.5 s
    elapsed = time_until_stopped(c)
    status = str(c.loop.snapshot().state.status)
    stalled = [t for t, m in got if m.stalled]
    time.sleep(1.0)  # still hung: the Worker says nothing more
    quiet = [m for t, m in got if stalled and t > stalled[0] + 0.05]
    assert elapsed < STOP_WITHIN + 0.05, elapsed
    assert status == "stale_command", status
    assert len(stalled) == 1 and not quiet, (stalled, quiet)
    # the page comes back with W still held: the Worker's next heartbeats drive again
    wait_moving(c, timeout=5.0)
    page.keyboard.up("w")
    assert time_until_stopped(c) < STOP_WITHIN


def test_a_worker_that_cannot_load_leaves_the_page_sending(make_console, new_page):
    """The Worker's script refused (here: its request aborted): the page sends the heartbeat
    itself, and drives."""
    c = make_console()
    page = new_page()
    page.route("**/js/beat_worker.js", lambda route: route.abort())
    page = open_console(page, c)
    assert page.evaluate("snakeConsole.beatMode").startswith("page"), \
        page.evaluate("snakeConsole.beatMode")
    page.locator("#status").click()
    page.keyboard.down("w")
    wait_moving(c)
    page.keyboard.up("w")
    assert time_until_stopped(c) < STOP_WITHIN
