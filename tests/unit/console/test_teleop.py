"""TeleopGate semantics (docs/design.md §10): ownership, limits, seq, staleness, E-stop latch."""

from __future__ import annotations

import json
import threading

import pytest

from console.operator.teleop import (
    MAX_MESSAGE_BYTES,
    ClearEstopMsg,
    EstopMsg,
    Limits,
    MessageError,
    PingMsg,
    ReleaseControlMsg,
    TakeControlMsg,
    TeleopGate,
    TeleopMsg,
    parse_message,
)
from controller.status import Status


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def clock() -> Clock:
    return Clock()


@pytest.fixture
def gate(clock: Clock) -> TeleopGate:
    return TeleopGate(Limits(v_t_max=0.1, v_r_max=0.5, timeout=0.25), clock=clock)


def teleop(seq: int, v_t: float = 0.05, v_r: float = 0.0, enable: bool = True) -> TeleopMsg:
    return TeleopMsg(type="teleop", seq=seq, enable=enable, v_t=v_t, v_r=v_r)


def drive(gate: TeleopGate, client: str = "a", seq: int = 1, v_t: float = 0.05,
          v_r: float = 0.1) -> None:
    """Arm with a neutral message, then command a velocity."""
    gate.handle(client, teleop(seq, 0.0, 0.0))
    gate.handle(client, teleop(seq + 1, v_t, v_r))


# -- parsing -------------------------------------------------------------------------------
def test_parse_every_message_type():
    assert parse_message('{"type":"teleop","seq":3,"enable":true,"v_t":0.05,"v_r":-0.1}') \
        == teleop(3, 0.05, -0.1)
    assert parse_message('{"type":"teleop","seq":3,"enable":false,"v_t":0,"v_r":0}').v_t == 0.0
    assert isinstance(parse_message('{"type":"take_control"}'), TakeControlMsg)
    assert isinstance(parse_message('{"type":"release_control"}'), ReleaseControlMsg)
    assert isinstance(parse_message('{"type":"estop"}'), EstopMsg)
    assert isinstance(parse_message('{"type":"clear_estop"}'), ClearEstopMsg)
    assert isinstance(parse_message('{"type":"ping","seq":1}'), PingMsg)


@pytest.mark.parametrize("raw, why", [
    ("", "invalid JSON"),
    ("{", "invalid JSON"),
    ("[]", "JSON object"),
    ("42", "JSON object"),
    ('{"seq":1}', "type"),
    ('{"type":"fly"}', "type"),
    ('{"type":"teleop","seq":1,"enable":true,"v_t":0.05}', "v_r"),
    ('{"type":"teleop","seq":1,"enable":1,"v_t":0.05,"v_r":0}', "enable"),
    ('{"type":"teleop","seq":"1","enable":true,"v_t":0.05,"v_r":0}', "seq"),
    ('{"type":"teleop","seq":1.5,"enable":true,"v_t":0.05,"v_r":0}', "seq"),
    ('{"type":"teleop","seq":-1,"enable":true,"v_t":0.05,"v_r":0}', "seq"),
    ('{"type":"teleop","seq":1,"enable":true,"v_t":"0.05","v_r":0}', "v_t"),
    ('{"type":"teleop","seq":1,"enable":true,"v_t":true,"v_r":0}', "v_t"),
    ('{"type":"teleop","seq":1,"enable":true,"v_t":NaN,"v_r":0}', "JSON"),
    ('{"type":"teleop","seq":1,"enable":true,"v_t":Infinity,"v_r":0}', "JSON"),
    ('{"type":"teleop","seq":1,"enable":true,"v_t":1e999,"v_r":0}', "out of range"),
    ('{"type":"teleop","seq":1,"enable":true,"v_t":0,"v_r":' + "9" * 400 + '}', "out of range"),
    ('{"type":"teleop\ud800","seq":1,"enable":true,"v_t":0,"v_r":0}', "surrogate"),
    ('{"type":"teleop","seq":1,"seq":2,"enable":true,"v_t":0,"v_r":0}', "twice"),
    ('{"type":"teleop","seq":1,"enable":true,"v_t":0.05,"v_r":0,"x":1}', "x"),
    ('{"type":"estop","why":"x"}', "why"),
    ('{"type":"teleop","seq":1e3,"enable":true,"v_t":0.05,"v_r":0}', "seq"),
])
def test_parse_rejects_malformed(raw, why):
    with pytest.raises(MessageError) as exc:
        parse_message(raw)
    assert why.lower() in exc.value.reason.lower()


def test_parse_rejects_binary_and_oversize():
    with pytest.raises(MessageError, match="binary"):
        parse_message(b'{"type":"ping"}')
    with pytest.raises(MessageError, match="too long"):
        parse_message('{"type":"ping","pad":"' + "x" * MAX_MESSAGE_BYTES + '"}')


def test_the_size_limit_counts_bytes_not_characters():
    # 1500 three-byte characters: 1.5 k characters, 4.5 kB on the wire
    wide = '{"type":"ping","pad":"' + "\u20ac" * 1500 + '"}'
    assert len(wide) < MAX_MESSAGE_BYTES < len(wide.encode())
    with pytest.raises(MessageError, match="too long"):
        parse_message(wide)
    fits = '{"type":"ping","pad":"' + "\u20ac" * 1300 + '"}'
    assert len(fits.encode()) <= MAX_MESSAGE_BYTES
    with pytest.raises(MessageError, match="pad"):  # past the size check: refused as an extra key
        parse_message(fits)


def test_parse_deep_nesting_is_an_error_not_a_crash():
    with pytest.raises(MessageError):
        parse_message("[" * 2000 + "]" * 2000)


# -- ownership -----------------------------------------------------------------------------
def test_first_client_takes_control_others_watch(gate: TeleopGate):
    assert gate.connect("a") is True
    assert gate.connect("b") is False
    assert gate.owner() == "a"
    with pytest.raises(MessageError, match="not in control"):
        gate.handle("b", teleop(1))


def test_take_control_hands_over_and_disarms(gate: TeleopGate):
    gate.connect("a")
    gate.connect("b")
    drive(gate, "a")
    assert gate.command()[2] is Status.OK
    reply = gate.handle("b", TakeControlMsg(type="take_control"))
    assert reply["owner"] is True and gate.owner() == "b"
    assert gate.command() == (0.0, 0.0, Status.IDLE)  # the old owner's command is gone
    with pytest.raises(MessageError, match="not in control"):
        gate.handle("a", teleop(10))
    # the new owner must send a neutral command before it can drive
    gate.handle("b", teleop(1, 0.05))
    assert gate.command()[2] is Status.IDLE
    gate.handle("b", teleop(2, 0.0))
    gate.handle("b", teleop(3, 0.05))
    assert gate.command() == (0.05, 0.0, Status.OK)


def test_owner_disconnect_stops_and_releases(gate: TeleopGate):
    gate.connect("a")
    gate.connect("b")
    drive(gate, "a")
    gate.disconnect("a")
    assert gate.owner() is None
    assert gate.command() == (0.0, 0.0, Status.STALE_COMMAND)
    with pytest.raises(MessageError):  # b does not inherit control silently
        gate.handle("b", teleop(1))
    gate.handle("b", TakeControlMsg(type="take_control"))
    assert gate.command() == (0.0, 0.0, Status.IDLE)


def test_watcher_disconnect_changes_nothing(gate: TeleopGate):
    gate.connect("a")
    gate.connect("b")
    drive(gate, "a")
    gate.disconnect("b")
    assert gate.command()[2] is Status.OK


def test_release_control(gate: TeleopGate):
    gate.connect("a")
    drive(gate, "a")
    gate.handle("a", ReleaseControlMsg(type="release_control"))
    assert gate.owner() is None
    assert gate.command() == (0.0, 0.0, Status.IDLE)


def test_new_client_takes_free_control(gate: TeleopGate):
    gate.connect("a")
    gate.disconnect("a")
    assert gate.connect("b") is True


# -- commands ------------------------------------------------------------------------------
def test_no_command_is_idle(gate: TeleopGate):
    assert gate.command() == (0.0, 0.0, Status.IDLE)
    gate.connect("a")
    assert gate.command() == (0.0, 0.0, Status.IDLE)


def test_command_passes_through_and_acks(gate: TeleopGate):
    gate.connect("a")
    gate.handle("a", teleop(1, 0.0, 0.0))
    reply = gate.handle("a", teleop(2, 0.08, -0.3))
    assert reply == {"type": "ack", "owner": True, "estop": False, "seq": 2}
    assert gate.command() == (0.08, -0.3, Status.OK)
    assert gate(None) == (0.08, -0.3, Status.OK)  # the gate is itself a command source


def test_enable_false_means_zero(gate: TeleopGate):
    gate.connect("a")
    drive(gate, "a")
    gate.handle("a", teleop(5, 0.08, 0.2, enable=False))
    assert gate.command() == (0.0, 0.0, Status.IDLE)


def test_zero_command_is_idle(gate: TeleopGate):
    gate.connect("a")
    gate.handle("a", teleop(1, 0.0, 0.0))
    assert gate.command() == (0.0, 0.0, Status.IDLE)


def test_must_arm_with_a_neutral_command(gate: TeleopGate):
    gate.connect("a")
    gate.handle("a", teleop(1, 0.08))
    assert gate.command() == (0.0, 0.0, Status.IDLE)
    gate.handle("a", teleop(2, 0.08, enable=False))
    gate.handle("a", teleop(3, 0.08))
    assert gate.command() == (0.08, 0.0, Status.OK)


def test_stale_command_times_out(gate: TeleopGate, clock: Clock):
    gate.connect("a")
    drive(gate, "a")
    clock.t += 0.24
    assert gate.command()[2] is Status.OK
    clock.t += 0.02
    assert gate.command() == (0.0, 0.0, Status.STALE_COMMAND)
    assert gate.command(clock.t + 1.0)[2] is Status.STALE_COMMAND


def test_a_stalled_page_is_stale_at_once_and_a_fresh_command_resumes(gate: TeleopGate,
                                                                    clock: Clock):
    """The page's heartbeat Worker marks its neutral heartbeat ``stalled`` when the page said
    nothing for the timeout (docs/design.md §10.4 rule 3, §10.5)."""
    gate.connect("a")
    drive(gate, "a")
    stalled = TeleopMsg(type="teleop", seq=5, enable=False, v_t=0.0, v_r=0.0, stalled=True)
    assert parse_message(json.dumps(stalled.model_dump())) == stalled
    gate.handle("a", stalled)
    assert gate.command() == (0.0, 0.0, Status.STALE_COMMAND)  # not idle: the page went quiet
    clock.t += 0.1
    gate.handle("a", teleop(6, 0.05))
    assert gate.command() == (0.05, 0.0, Status.OK)
    with pytest.raises(MessageError):
        parse_message('{"type":"teleop","seq":7,"enable":false,"v_t":0,"v_r":0,"stalled":1}')


def test_an_older_clock_cannot_keep_a_command_alive(gate: TeleopGate, clock: Clock):
    gate.connect("a")
    drive(gate, "a")
    clock.t += 0.3
    assert gate.command(0.0) == (0.0, 0.0, Status.STALE_COMMAND)  # e.g. a clock from 0
    assert gate.command(clock.t - 0.2)[2] is Status.STALE_COMMAND
    gate.handle("a", teleop(10, 0.05))  # a fresh message resumes (still armed)
    assert gate.command()[2] is Status.OK


@pytest.mark.parametrize("v_t, v_r", [(-0.01, 0.0), (0.1001, 0.0), (0.05, 0.51),
                                      (0.05, -0.51), (1e300, 0.0)])
def test_out_of_range_is_rejected_and_changes_nothing(gate: TeleopGate, v_t, v_r):
    gate.connect("a")
    drive(gate, "a", v_t=0.05, v_r=0.1)
    before = gate.command()
    with pytest.raises(MessageError, match="out of range"):
        gate.handle("a", teleop(10, v_t, v_r))
    assert gate.command() == before
    gate.handle("a", teleop(10, 0.02, 0.0))  # seq 10 was not consumed by the bad message
    assert gate.command() == (0.02, 0.0, Status.OK)


def test_limits_are_inclusive(gate: TeleopGate):
    gate.connect("a")
    drive(gate, "a", v_t=0.1, v_r=-0.5)
    assert gate.command() == (0.1, -0.5, Status.OK)


@pytest.mark.parametrize("seq", [2, 1, 0])
def test_seq_must_increase(gate: TeleopGate, seq: int):
    gate.connect("a")
    drive(gate, "a", seq=1)  # seqs 1, 2
    with pytest.raises(MessageError, match="stale seq"):
        gate.handle("a", teleop(seq, 0.09))
    assert gate.command()[0] == 0.05


def test_seq_gaps_are_fine(gate: TeleopGate):
    gate.connect("a")
    gate.handle("a", teleop(1, 0.0))
    gate.handle("a", teleop(1000, 0.03))
    assert gate.command() == (0.03, 0.0, Status.OK)


# -- E-stop --------------------------------------------------------------------------------
def test_estop_latches_until_cleared(gate: TeleopGate, clock: Clock):
    gate.connect("a")
    drive(gate, "a")
    gate.estop("test")
    for k in range(3, 10):
        clock.t += 0.05
        gate.handle("a", teleop(k, 0.05))  # messages still acked ...
        assert gate.command() == (0.0, 0.0, Status.E_STOP)  # ... but nothing moves
    gate.clear_estop()
    assert gate.command() == (0.0, 0.0, Status.IDLE)  # disarmed: the held stick is ignored
    gate.handle("a", teleop(20, 0.0))
    gate.handle("a", teleop(21, 0.05))
    assert gate.command() == (0.05, 0.0, Status.OK)


def test_any_client_can_estop_only_owner_clears(gate: TeleopGate):
    gate.connect("a")
    gate.connect("b")
    drive(gate, "a")
    reply = gate.handle("b", EstopMsg(type="estop"))
    assert reply["estop"] is True
    assert gate.command()[2] is Status.E_STOP
    with pytest.raises(MessageError, match="not in control"):
        gate.handle("b", ClearEstopMsg(type="clear_estop"))
    assert gate.estopped
    gate.handle("a", ClearEstopMsg(type="clear_estop"))
    assert not gate.estopped


def test_estop_survives_disconnect_and_take_over(gate: TeleopGate):
    gate.connect("a")
    gate.estop()
    gate.disconnect("a")
    gate.connect("b")
    gate.handle("b", TakeControlMsg(type="take_control"))
    assert gate.command()[2] is Status.E_STOP


def test_estop_without_any_client(gate: TeleopGate):
    gate.estop()
    assert gate.command() == (0.0, 0.0, Status.E_STOP)


def test_ping_is_not_a_heartbeat(gate: TeleopGate, clock: Clock):
    gate.connect("a")
    drive(gate, "a")
    clock.t += 0.2
    assert gate.handle("a", PingMsg(type="ping", seq=7)) == {
        "type": "pong", "owner": True, "estop": False, "seq": 7}
    clock.t += 0.1
    assert gate.command()[2] is Status.STALE_COMMAND


def test_events_are_recorded(gate: TeleopGate):
    gate.connect("a")
    gate.connect("b")
    gate.handle("b", TakeControlMsg(type="take_control"))
    gate.estop("x")
    gate.clear_estop()
    kinds = [e["type"] for e in gate.drain_events()]
    assert kinds == ["take_control", "estop", "clear_estop"]
    assert gate.drain_events() == []


def test_state_is_json_ready(gate: TeleopGate):
    gate.connect("a")
    drive(gate, "a")
    state = json.loads(json.dumps(gate.state()))
    assert state["owner"] == "a" and state["command"] == [0.05, 0.1] and state["status"] == "ok"


def test_thread_safety_under_concurrent_use(gate: TeleopGate):
    gate.connect("a")
    errors: list[BaseException] = []

    def sender() -> None:
        try:
            for k in range(1, 3000):
                gate.handle("a", teleop(k, 0.0 if k % 7 == 0 else 0.05))
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    def reader() -> None:
        for _ in range(3000):
            v_t, v_r, status = gate.command()
            if status not in (Status.OK, Status.IDLE) or v_t not in (0.0, 0.05):
                errors.append(AssertionError((v_t, v_r, status)))

    threads = [threading.Thread(target=sender), threading.Thread(target=reader),
               threading.Thread(target=reader)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors


# -- losing control: told, and never by a stalled socket holding on --------------------------
def test_a_silent_owner_loses_control_after_the_silence_limit_and_is_told(gate, clock):
    told: list[dict] = []
    gate.connect("a", notify=told.append)
    drive(gate)
    clock.t += 1.9  # silent (a stalled tab, a half-open socket): the command is long stale
    assert gate.command() == (0.0, 0.0, Status.STALE_COMMAND) and gate.owner() == "a"
    gate.heard("a")  # any frame, even a malformed one, is a sign of life
    clock.t += 1.9
    assert gate.owner() == "a" and not told
    clock.t += 0.2  # 2.1 s of silence
    assert gate.command() == (0.0, 0.0, Status.STALE_COMMAND)
    assert gate.owner() is None
    assert told == [{"type": "control_lost", "reason": "silent for more than 2 s", "owner": False,
                     "estop": False}]
    assert [e["type"] for e in gate.drain_events()][-1] == "control_lost"
    with pytest.raises(MessageError, match="nobody holds it"):  # the owner-less error
        gate.handle("a", teleop(10))


def test_the_silence_limit_is_configurable(clock):
    gate = TeleopGate(Limits(silence=0.5), clock=clock)
    gate.connect("a")
    clock.t += 0.6
    assert gate.state()["owner"] is None


def test_the_owner_is_told_when_another_client_takes_control(gate):
    told_a, told_b = [], []
    gate.connect("a", notify=told_a.append)
    gate.connect("b", notify=told_b.append)
    with pytest.raises(MessageError, match="another client holds it"):
        gate.handle("b", teleop(1))
    gate.handle("b", TakeControlMsg(type="take_control"))
    assert told_a == [{"type": "control_lost", "reason": "client b took control", "owner": False,
                       "estop": False}]
    assert told_b == []
    gate.handle("b", TakeControlMsg(type="take_control"))  # already the owner: nobody is told
    assert len(told_a) == 1
