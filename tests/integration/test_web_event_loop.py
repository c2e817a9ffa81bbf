"""The web process's event loop, which receives the heartbeats, never waits for the loop
process (docs/design.md §10.1): requests that need an answer from it (an action, the map)
wait in a thread. Against the console of ``snake-console demo``: the loop in its own process,
reached through a pipe."""

from __future__ import annotations

import asyncio
import json
import time

import httpx
import pytest
import websockets

from console.operator.teleop import TeleopGate
from console.runtime.process import LoopProcess
from console.web import ConsoleServer, ConsoleSettings, create_app

HOLD = 0.6
"""How long (s) the test holds the loop's pipe, as a loop process busy or starved of CPU
would keep its answer."""


@pytest.fixture(scope="module")
def console(tmp_path_factory):
    gate = TeleopGate()
    loop = LoopProcess(gate, field="A", case=3, pose="truth",
                       recordings_dir=str(tmp_path_factory.mktemp("rec"))).start()
    settings = ConsoleSettings(port=0, scene=False)
    server = ConsoleServer(create_app(loop, gate, settings, on_shutdown=[loop.stop]),
                           settings).start()
    yield server, loop, gate
    server.stop()
    loop.stop()


@pytest.mark.parametrize("method, path, body", [("GET", "/api/map", None),
                                                ("POST", "/api/case", {"case": 2}),
                                                ("POST", "/api/goal", {"x": 1.0, "y": 0.0})])
def test_a_slow_loop_answer_never_holds_up_the_heartbeats(console, run_async, method, path,
                                                          body):
    server, loop, gate = console
    handled: list[float] = []
    inner = gate.handle

    def spy(client, msg):
        if getattr(msg, "type", "") == "teleop":
            handled.append(time.monotonic())
        return inner(client, msg)

    gate.handle = spy

    async def run():
        async with websockets.connect(server.ws_url + "/ws/control", open_timeout=5) as ws, \
                httpx.AsyncClient(base_url=server.url, timeout=10) as http:
            await asyncio.wait_for(ws.recv(), 5)  # hello
            seq = 0
            with loop._lock:  # the pipe's lock: the loop process "answers" HOLD s late
                t0 = time.monotonic()
                request = asyncio.create_task(http.request(method, path, json=body))
                while time.monotonic() < t0 + HOLD:
                    seq += 1
                    await ws.send(json.dumps({"type": "teleop", "seq": seq, "enable": False,
                                              "v_t": 0.0, "v_r": 0.0}))
                    await asyncio.sleep(0.05)
                t1 = time.monotonic()
            response = await request
            assert response.status_code in (200, 404, 422), response.text  # 404: no map yet
            return t0, t1

    try:
        t0, t1 = run_async(run())
    finally:
        gate.handle = inner
    inside = [t for t in handled if t0 + 0.1 < t < t1 - 0.1]
    assert len(inside) >= 4, ([round(t - t0, 3) for t in handled], t1 - t0)  # ~8 at 20 Hz
