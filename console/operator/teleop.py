"""Operator command gate (docs/design.md §10): the control loop's command source.

The browser sends ``{type: "teleop", seq, enable, v_t, v_r}`` at 20 Hz over ``/ws/control``,
also at zero, as a heartbeat. :class:`TeleopGate` keeps the latest accepted command and turns
it into ``(v_t, v_r, Status)`` once per control tick through :meth:`TeleopGate.command`.

Semantics, in the order :meth:`TeleopGate.command` applies them:

1. a latched E-stop gives zero velocity and ``Status.E_STOP`` until it is cleared;
2. no client in control gives zero: ``Status.STALE_COMMAND`` if the owner's socket closed,
   ``Status.IDLE`` if nobody ever took control (or the owner released it);
3. a command older than ``timeout`` (:data:`~controller.status.COMMAND_TIMEOUT`, 0.25 s, by
   default; measured on the server's monotonic clock at reception), or one marked
   ``stalled`` (the page's heartbeat Worker heard nothing from the page for that long), gives
   zero and ``Status.STALE_COMMAND``;
4. ``enable`` false, no command yet, or a gate that is not *armed* gives zero and
   ``Status.IDLE``. The gate disarms when control changes hands and when an E-stop is
   cleared; it re-arms on the first neutral message (``enable`` false or zero velocity, and
   ``auto`` false), so a joystick or an autonomy enable held over the clear or the
   hand-over never makes the robot jump;
5. otherwise the command, with ``Status.OK``; with the stick neutral and ``auto`` held,
   zero and ``Status.AUTONOMY``: the head's autonomy may drive (docs/autonomy.md §4). Any
   stick input wins over ``auto``.

Messages are validated in one place (:func:`parse_message`); a message that is malformed,
out of range (``v_t`` in [0, v_t_max], ``|v_r|`` ≤ v_r_max), from a client not in control, or
whose ``seq`` does not increase gets an error reply and changes nothing.

Thread safety: every public method takes one :class:`threading.Lock`; the gate holds no
asyncio objects, so the web server's event loop, viser's threads and the control loop may all
call it.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    StrictInt,
    TypeAdapter,
    ValidationError,
)

from console.schema.strict_json import JSONError, loads_strict
from controller.status import COMMAND_TIMEOUT, Status

MAX_MESSAGE_BYTES = 4096
"""Longest control message accepted (bytes); longer ones get an error reply unparsed."""

MAX_SEQ = 2**53 - 1
"""Largest sequence number (the largest integer a JavaScript number holds exactly)."""


class _Msg(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class TeleopMsg(_Msg):
    """Operator velocity command and heartbeat; sent at 20 Hz, also at zero."""

    type: Literal["teleop"]
    seq: Annotated[StrictInt, Field(ge=0, le=MAX_SEQ)]
    """Sequence number; must increase from one accepted message to the next."""
    enable: StrictBool
    """Dead-man: False means zero velocity whatever v_t and v_r say."""
    v_t: Annotated[float, Field(allow_inf_nan=False)]
    """Head translational speed (m/s), in [0, v_t_max]; the head travels along −e_1."""
    v_r: Annotated[float, Field(allow_inf_nan=False)]
    """Head yaw rate (rad/s), |v_r| ≤ v_r_max; positive turns left (counter-clockwise)."""
    auto: StrictBool = False
    """Autonomy enable (a dead-man of its own): held, the head's autonomy drives while the
    stick is neutral."""
    stalled: StrictBool = False
    """Sent by the page's heartbeat Worker when the page's own input side said nothing for
    the timeout (a hung or paused main thread): stale at once, not ``timeout`` later."""


class TakeControlMsg(_Msg):
    """Take control from whoever holds it (the previous owner becomes a watcher)."""

    type: Literal["take_control"]


class ReleaseControlMsg(_Msg):
    """Give control up (the robot stops; nobody is in control)."""

    type: Literal["release_control"]


class EstopMsg(_Msg):
    """Latch the E-stop (any connected client may)."""

    type: Literal["estop"]


class ClearEstopMsg(_Msg):
    """Clear the E-stop latch (only the client in control may)."""

    type: Literal["clear_estop"]


class PingMsg(_Msg):
    """Liveness probe; answered with ``{type: "pong"}``. Does not count as a teleop heartbeat."""

    type: Literal["ping"]
    seq: Annotated[StrictInt, Field(ge=0, le=MAX_SEQ)] | None = None


ClientMessage = Annotated[
    TeleopMsg | TakeControlMsg | ReleaseControlMsg | EstopMsg | ClearEstopMsg | PingMsg,
    Field(discriminator="type"),
]
_ADAPTER: TypeAdapter[Any] = TypeAdapter(ClientMessage)


class MessageError(ValueError):
    """A control message that was rejected; ``reason`` goes back to the client."""

    def __init__(self, reason: str, seq: int | None = None) -> None:
        super().__init__(reason)
        self.reason = reason
        self.seq = seq


def parse_message(raw: str | bytes) -> Any:
    """Parse and validate one control message (the one place it happens).

    Returns one of the models of :data:`ClientMessage`; raises :class:`MessageError` with a
    short reason otherwise. The text must be strict JSON
    (:func:`console.schema.strict_json.loads_strict`: no NaN/Infinity, no out-of-range
    numbers, no lone surrogates, no repeated keys) of at most :data:`MAX_MESSAGE_BYTES` bytes
    in UTF-8. JSON numbers with a fraction or an exponent are floats; ``v_t`` and ``v_r``
    accept integers too.
    """
    if isinstance(raw, (bytes, bytearray)):
        raise MessageError("binary frames are not accepted: send JSON text")
    size = len(raw.encode("utf-8", "surrogatepass"))  # the limit is in bytes, as on the wire
    if size > MAX_MESSAGE_BYTES:
        raise MessageError(f"message too long ({size} > {MAX_MESSAGE_BYTES} bytes)")
    try:
        data = loads_strict(raw)
    except JSONError as exc:
        raise MessageError(str(exc)) from None
    if not isinstance(data, dict):
        raise MessageError("a message must be a JSON object with a 'type'")
    seq = data.get("seq")
    seq = seq if isinstance(seq, int) and not isinstance(seq, bool) else None
    for key in ("v_t", "v_r"):  # JSON integers are fine speeds; strict mode would refuse them
        value = data.get(key)
        if isinstance(value, int) and not isinstance(value, bool):
            data[key] = float(value)  # exact: loads_strict keeps integers within ±2^53
    try:
        return _ADAPTER.validate_python(data)
    except ValidationError as exc:
        err = exc.errors(include_url=False)[0]
        where = ".".join(str(p) for p in err.get("loc", ())) or "message"
        raise MessageError(f"{where}: {err.get('msg', 'invalid')}"[:200], seq) from None


@dataclass(frozen=True)
class Limits:
    """Operator command limits."""

    v_t_max: float = 0.1
    """Largest head speed (m/s)."""
    v_r_max: float = 0.5
    """Largest head yaw rate magnitude (rad/s)."""
    timeout: float = COMMAND_TIMEOUT
    """A command older than this (s) counts as zero (docs/design.md §10)."""
    silence: float = 2.0
    """A client in control that sends nothing for this long (s) loses control: a stalled
    but open socket must not hold the robot (uvicorn's own ping would take ~40 s)."""


@dataclass
class _Command:
    seq: int
    enable: bool
    v_t: float
    v_r: float
    received: float
    auto: bool = False
    stalled: bool = False


class TeleopGate:
    """Latest operator command, control ownership and the E-stop latch.

    Parameters
    ----------
    limits : command limits and staleness timeout (default :class:`Limits`)
    clock : monotonic clock (s) used to stamp messages on reception
    """

    def __init__(self, limits: Limits | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.limits = limits or Limits()
        self._clock = clock
        self._lock = threading.Lock()
        self._clients: set[str] = set()
        self._heard: dict[str, float] = {}  # client -> clock time of its last frame
        self._notify: dict[str, Callable[[dict[str, Any]], None]] = {}
        self._owner: str | None = None
        self._lost = False  # the owner's socket closed and nobody took over yet
        self._armed = False
        self._cmd: _Command | None = None
        self._last_seq: dict[str, int] = {}
        self._estop = False
        self._estop_reason = ""
        self._events: list[dict[str, Any]] = []

    # -- clients ---------------------------------------------------------------------------
    def connect(self, client: str, notify: Callable[[dict[str, Any]], None] | None = None) -> bool:
        """Register a control client; it takes control if nobody holds it. Returns ownership.

        ``notify(message)`` is how the gate tells the client something it did not ask for
        (``{"type": "control_lost", "reason", "owner": False, "estop"}`` when control is taken
        from it); it is called from whatever thread caused it, so it must be thread-safe
        (e.g. ``loop.call_soon_threadsafe``) and must not block."""
        with self._lock:
            self._clients.add(client)
            self._heard[client] = self._clock()
            if notify is not None:
                self._notify[client] = notify
            if self._owner is None:
                self._set_owner(client)
            return self._owner == client

    def disconnect(self, client: str) -> None:
        """A control socket closed: if it held control, the robot stops (STALE_COMMAND)."""
        with self._lock:
            self._clients.discard(client)
            self._last_seq.pop(client, None)
            self._heard.pop(client, None)
            self._notify.pop(client, None)
            if self._owner == client:
                self._drop_owner("its control socket closed")

    def heard(self, client: str) -> None:
        """The client sent a frame (any frame, even a malformed one): it is not silent."""
        with self._lock:
            if client in self._clients:
                self._heard[client] = self._clock()

    def owner(self) -> str | None:
        with self._lock:
            return self._owner

    def is_owner(self, client: str) -> bool:
        with self._lock:
            return self._owner == client

    # -- messages --------------------------------------------------------------------------
    def handle(self, client: str, msg: Any) -> dict[str, Any]:
        """Apply one parsed message from ``client``; returns the reply (raises MessageError)."""
        now = self._clock()
        with self._lock:
            if client in self._clients:
                self._heard[client] = now
            if isinstance(msg, TeleopMsg):
                return self._teleop(client, msg, now)
            if isinstance(msg, TakeControlMsg):
                previous = self._owner
                if previous != client:
                    self._event("take_control", client=client, previous=previous)
                    self._set_owner(client)
                    if previous is not None:
                        self._tell(previous, f"client {client} took control")
                return self._reply("control", client)
            if isinstance(msg, ReleaseControlMsg):
                if self._owner == client:
                    self._owner = None
                    self._cmd = None
                    self._armed = False
                    self._lost = False
                    self._event("release_control", client=client)
                return self._reply("control", client)
            if isinstance(msg, EstopMsg):
                self._latch(f"E-stop from client {client}")
                return self._reply("estop", client)
            if isinstance(msg, ClearEstopMsg):
                if self._owner != client:
                    raise MessageError("not in control: take control to clear the E-stop")
                self._clear()
                return self._reply("estop", client)
            if isinstance(msg, PingMsg):
                reply = self._reply("pong", client)
                if msg.seq is not None:
                    reply["seq"] = msg.seq
                return reply
        raise MessageError(f"unhandled message {type(msg).__name__}")  # pragma: no cover

    def _teleop(self, client: str, msg: TeleopMsg, now: float) -> dict[str, Any]:
        if self._owner != client:
            holder = "nobody holds it" if self._owner is None else "another client holds it"
            raise MessageError(f"not in control: {holder} (send take_control)", msg.seq)
        last = self._last_seq.get(client)
        if last is not None and msg.seq <= last:
            raise MessageError(f"stale seq {msg.seq} (last accepted {last})", msg.seq)
        lim = self.limits
        if not 0.0 <= msg.v_t <= lim.v_t_max:
            raise MessageError(f"v_t {msg.v_t:g} out of range [0, {lim.v_t_max:g}] m/s", msg.seq)
        if abs(msg.v_r) > lim.v_r_max:
            raise MessageError(f"v_r {msg.v_r:g} out of range ±{lim.v_r_max:g} rad/s", msg.seq)
        self._last_seq[client] = msg.seq
        self._cmd = _Command(msg.seq, msg.enable, msg.v_t, msg.v_r, now, msg.auto, msg.stalled)
        if (not msg.enable or (msg.v_t == 0.0 and msg.v_r == 0.0)) and not msg.auto:
            self._armed = True
        reply = self._reply("ack", client)
        reply["seq"] = msg.seq
        return reply

    # -- E-stop ----------------------------------------------------------------------------
    def estop(self, reason: str = "E-stop") -> None:
        """Latch the E-stop (REST, a watcher, the loop's own fault handling)."""
        with self._lock:
            self._latch(reason)

    def clear_estop(self) -> None:
        """Clear the latch; motion resumes only after a neutral command re-arms the gate."""
        with self._lock:
            self._clear()

    @property
    def estopped(self) -> bool:
        with self._lock:
            return self._estop

    def _latch(self, reason: str) -> None:
        if not self._estop:
            self._event("estop", reason=reason)
        self._estop = True
        self._estop_reason = reason
        self._armed = False

    def _clear(self) -> None:
        if self._estop:
            self._event("clear_estop")
        self._estop = False
        self._estop_reason = ""
        self._armed = False

    # -- the command source ----------------------------------------------------------------
    def command(self, now: float | None = None) -> tuple[float, float, Status]:
        """The operator command for this tick: ``(v_t, v_r, status)``; zero unless OK.

        ``now`` is the control loop's ``time.monotonic()`` (s). The gate never judges a
        command fresher than its own clock does (``max(now, clock())``), so a caller on
        another clock can only make commands stale, never keep a dead one alive.
        """
        now = self._clock() if now is None else max(float(now), self._clock())
        with self._lock:
            self._expire(now)
            if self._estop:
                return 0.0, 0.0, Status.E_STOP
            if self._owner is None:
                return 0.0, 0.0, Status.STALE_COMMAND if self._lost else Status.IDLE
            cmd = self._cmd
            if cmd is None:
                return 0.0, 0.0, Status.IDLE
            if cmd.stalled or now - cmd.received > self.limits.timeout:
                return 0.0, 0.0, Status.STALE_COMMAND
            if not self._armed:
                return 0.0, 0.0, Status.IDLE
            if cmd.enable and (cmd.v_t != 0.0 or cmd.v_r != 0.0):
                return cmd.v_t, cmd.v_r, Status.OK
            return 0.0, 0.0, Status.AUTONOMY if cmd.auto else Status.IDLE

    __call__ = command

    def state(self, now: float | None = None) -> dict[str, Any]:
        """A JSON-ready summary for the status line."""
        now = self._clock() if now is None else now
        v_t, v_r, status = self.command(now)
        with self._lock:
            cmd = self._cmd
            return {
                "owner": self._owner,
                "clients": len(self._clients),
                "estop": self._estop,
                "estop_reason": self._estop_reason,
                "armed": self._armed,
                "command": [v_t, v_r],
                "status": status.value,
                "age": None if cmd is None else max(0.0, now - cmd.received),
                "limits": {"v_t_max": self.limits.v_t_max, "v_r_max": self.limits.v_r_max,
                           "timeout": self.limits.timeout},
            }

    def drain_events(self) -> list[dict[str, Any]]:
        """Operator events since the last call (for /snake/events), oldest first."""
        with self._lock:
            out, self._events = self._events, []
            return out

    # -- helpers (lock held) ---------------------------------------------------------------
    def _expire(self, now: float) -> None:
        """Take control from an owner that has been silent for ``limits.silence``."""
        owner = self._owner
        if owner is not None and now - self._heard.get(owner, now) > self.limits.silence:
            self._drop_owner(f"silent for more than {self.limits.silence:g} s")

    def _drop_owner(self, why: str) -> None:
        """Nobody is in control any more (the robot stops: STALE_COMMAND); tell the owner."""
        client, self._owner = self._owner, None
        self._cmd = None
        self._armed = False
        self._lost = True
        self._event("control_lost", client=client, reason=why)
        if client is not None:
            self._tell(client, why)

    def _tell(self, client: str, why: str) -> None:
        notify = self._notify.get(client)
        if notify is not None:
            try:
                notify({"type": "control_lost", "reason": why, "owner": False,
                        "estop": self._estop})
            except Exception:  # a closed event loop: the socket is going away anyway
                pass

    def _set_owner(self, client: str) -> None:
        self._owner = client
        self._cmd = None
        self._armed = False
        self._lost = False

    def _reply(self, kind: str, client: str) -> dict[str, Any]:
        return {"type": kind, "owner": self._owner == client, "estop": self._estop}

    def _event(self, kind: str, **fields: Any) -> None:
        self._events.append({"type": kind, "t_monotonic": self._clock(), **fields})
        del self._events[:-1000]
