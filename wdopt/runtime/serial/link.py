"""The host side of the serial protocol, on pyserial.

`SerialLink` numbers what it sends, waits for the ACK (or NAK) of that seq, resends a command whose
acknowledgement has not come within ``ack_timeout_s`` up to ``retries`` times, then reports it as
`Unacknowledged`. It sends a heartbeat every ``heartbeat_period_s``; the device answers each with a
heartbeat of its own that carries its mode (``RUN`` or ``SAFE``). Every line the device sends must
carry a seq newer than the last one accepted (wrapping): a duplicate, replayed or out-of-order
seq is rejected and counted, as is every corrupt line.

**Boot epoch.** A device that reboots numbers its lines from 0 again, which the seq check would
reject as old until the count caught up. So it announces each boot with ``BOOT,<epoch>``, its boot
counter (it only grows), and carries the epoch in every heartbeat (``HB,<mode>,<epoch>``), so a
lost BOOT costs one heartbeat. A BOOT, or a heartbeat, whose epoch is newer than the one the link
knows is taken whatever its seq, and the seq check continues from there (`Booted`); a line of an
older epoch is a replay and rejected. Before the link knows an epoch, a heartbeat teaches it one
and a BOOT is a first boot (``Booted.reboot`` False). When a known epoch is replaced (a reboot)
every command still waiting for its acknowledgement is reported `Unacknowledged` and no longer
resent (the device that was to answer it is gone, and an ARM meant for it must not arm the new
boot), the device's mode is ``SAFE`` (or what the heartbeat says) and the link counts a fault.

``ODO,<distance_m>,<speed_m_per_s>`` lines are the device's encoder (`OdometryReport`).

Nothing blocks: `SerialLink.poll` reads what has arrived, sends what is due and returns what
happened as values (`LinkEvent`). Time comes from an injected clock with ``now_s()``.

Link state from the age of the last valid line from the device, in heartbeat periods: ``up`` within
2 periods and no fault (corrupt line, rejected seq, unacknowledged command) in the last
``down_after_s``; ``degraded`` otherwise; ``down`` when nothing valid came for ``down_after_s``
(default 5 periods, the device's watchdog: see `wdopt.runtime.serial.emulator`) or ever.
"""

from __future__ import annotations

from dataclasses import KW_ONLY, dataclass, field

import serial

from wdopt.runtime.clock import Clock, MonotonicClock

from ._frame import SEQ_MOD, FrameError, LineBuffer, Message, decode, encode, seq_newer


@dataclass(frozen=True)
class Acked:
    seq: int
    kind: str
    tries: int
    latency_s: float
    """From the first send to the ACK."""


@dataclass(frozen=True)
class Nakked:
    seq: int
    kind: str
    reason: str


@dataclass(frozen=True)
class Unacknowledged:
    seq: int
    kind: str
    fields: tuple[str, ...]
    tries: int


@dataclass(frozen=True)
class StateReport:
    mode: str
    values: dict[str, float]


@dataclass(frozen=True)
class SafeEntered:
    reason: str


@dataclass(frozen=True)
class OdometryReport:
    """An encoder reading the device sent; ``t_s`` is the host clock when it arrived."""

    t_s: float
    distance_m: float
    speed_m_per_s: float


@dataclass(frozen=True)
class Booted:
    """The device announced a new boot epoch; its set-points are its safe values and it is in
    the safe state. ``reboot``: a known epoch was replaced (False at first contact)."""

    epoch: int
    reboot: bool


@dataclass(frozen=True)
class LineRejected:
    error: FrameError


@dataclass(frozen=True)
class SeqRejected:
    seq: int
    last_seq: int
    why: str
    """``duplicate``, ``old`` (replayed or out of order) or ``epoch`` (a line of an older boot)."""


@dataclass(frozen=True)
class WriteFailed:
    detail: str


LinkEvent = (
    Acked
    | Nakked
    | Unacknowledged
    | StateReport
    | SafeEntered
    | OdometryReport
    | Booted
    | LineRejected
    | SeqRejected
    | WriteFailed
)


@dataclass
class LinkStats:
    sent: int = 0
    resent: int = 0
    heartbeats: int = 0
    acked: int = 0
    nakked: int = 0
    unacknowledged: int = 0
    corrupt: int = 0
    seq_rejected: int = 0
    stale_acks: int = 0
    write_faults: int = 0
    odometry: int = 0
    boots: int = 0


@dataclass
class _Pending:
    kind: str
    fields: tuple[str, ...]
    line: bytes
    first_s: float
    last_s: float
    tries: int = 1


def _epoch_of(msg: Message) -> int | None:
    """The boot epoch a BOOT (first field) or heartbeat (second field) carries, or None."""
    i = 0 if msg.kind == "BOOT" else 1
    raw = msg.fields[i] if len(msg.fields) > i else ""
    return int(raw) if raw.isdigit() else None


@dataclass
class SerialLink:
    """The host's end of the line. ``port`` is a device path or a pyserial URL (``loop://``)."""

    port: str
    _: KW_ONLY
    baud: int = 115200
    clock: Clock = field(default_factory=MonotonicClock)
    ack_timeout_s: float = 0.02
    retries: int = 3
    heartbeat_period_s: float = 0.05
    down_after_s: float | None = None
    stats: LinkStats = field(default_factory=LinkStats, init=False)
    device_mode: str | None = field(default=None, init=False)
    """``RUN`` or ``SAFE`` as the device last said; None before it said anything."""
    last_state: StateReport | None = field(default=None, init=False)
    last_odometry: OdometryReport | None = field(default=None, init=False)
    boot_epoch: int | None = field(default=None, init=False)
    """The device's boot epoch (BOOT or heartbeat); None before one came."""

    def __post_init__(self) -> None:
        # timeout=0: reads return what is there; write_timeout=0: a write never waits.
        self._serial = serial.serial_for_url(
            self.port, baudrate=self.baud, timeout=0, write_timeout=0
        )
        self._lines = LineBuffer()
        self._seq = 0
        self._pending: dict[int, _Pending] = {}
        self._rx_seq: int | None = None
        now = self.clock.now_s()
        self._last_rx_s: float | None = None
        self._last_fault_s = -float("inf")
        self._last_hb_s = now - self.heartbeat_period_s
        self._events: list[LinkEvent] = []
        if self.down_after_s is None:
            self.down_after_s = 5 * self.heartbeat_period_s

    # --- sending ---------------------------------------------------------------------------
    def _next_seq(self) -> int:
        seq = self._seq
        self._seq = (self._seq + 1) % SEQ_MOD
        return seq

    def _write(self, line: bytes) -> bool:
        try:
            self._serial.write(line)
        except (serial.SerialException, OSError) as exc:
            self.stats.write_faults += 1
            self._fault()
            self._events.append(WriteFailed(str(exc)))
            return False
        return True

    def send(self, kind: str, fields: tuple[str, ...] = ()) -> int:
        """Send a message that wants an acknowledgement; its seq (`poll` reports the outcome)."""
        seq = self._next_seq()
        line = encode(seq, kind, fields)
        now = self.clock.now_s()
        self._pending[seq] = _Pending(kind, tuple(fields), line, now, now)
        self.stats.sent += 1
        self._write(line)
        return seq

    def command(self, name: str, value: float) -> int:
        """Set actuator ``name`` to ``value``."""
        return self.send("CMD", (name, repr(float(value))))

    def arm(self) -> int:
        """Ask the device to leave its safe state."""
        return self.send("ARM")

    def request_state(self) -> int:
        return self.send("GET")

    @property
    def pending(self) -> frozenset[int]:
        return frozenset(self._pending)

    # --- receiving -------------------------------------------------------------------------
    def _fault(self) -> None:
        self._last_fault_s = self.clock.now_s()

    def _epoch(self, msg: Message, now: float) -> bool:
        """Check the boot epoch of a BOOT or heartbeat line (module docstring); True when the line
        was handled here (a new boot, or rejected), False when the seq check takes it on."""
        epoch = _epoch_of(msg)
        if epoch is None:
            if msg.kind == "HB":
                return False  # a heartbeat without an epoch
            self.stats.corrupt += 1
            self._fault()
            detail = f"BOOT without an integer epoch: {msg.fields}"
            self._events.append(LineRejected(FrameError("malformed", detail)))
            return True
        known = self.boot_epoch
        if known is not None and epoch < known:
            self.stats.seq_rejected += 1
            self._fault()
            self._events.append(SeqRejected(msg.seq, self._rx_seq or 0, "epoch"))
            return True
        if (known is None and msg.kind == "HB") or epoch == known:
            return False  # the seq check takes it on (a first heartbeat then teaches the epoch)
        self.boot_epoch = epoch
        self._rx_seq = msg.seq
        self._last_rx_s = now
        self.device_mode = msg.fields[0] if msg.kind == "HB" else "SAFE"
        self.stats.boots += 1
        if known is not None:
            self._fault()
            for seq, p in self._pending.items():
                self.stats.unacknowledged += 1
                self._events.append(Unacknowledged(seq, p.kind, p.fields, p.tries))
            self._pending.clear()
        self._events.append(Booted(epoch, known is not None))
        return True

    def _handle(self, msg: Message, now: float) -> None:
        if msg.kind in ("BOOT", "HB") and self._epoch(msg, now):
            return
        if not seq_newer(msg.seq, self._rx_seq):
            assert self._rx_seq is not None
            why = "duplicate" if msg.seq == self._rx_seq else "old"
            self.stats.seq_rejected += 1
            self._fault()
            self._events.append(SeqRejected(msg.seq, self._rx_seq, why))
            return
        self._rx_seq = msg.seq
        self._last_rx_s = now
        if msg.kind in ("ACK", "NAK"):
            acked = int(msg.fields[0]) if msg.fields and msg.fields[0].isdigit() else -1
            p = self._pending.pop(acked, None)
            if p is None:
                self.stats.stale_acks += 1
            elif msg.kind == "ACK":
                self.stats.acked += 1
                if p.kind == "ARM":  # lines come in order: any later HB says RUN too
                    self.device_mode = "RUN"
                self._events.append(Acked(acked, p.kind, p.tries, now - p.first_s))
            else:
                self.stats.nakked += 1
                reason = msg.fields[1] if len(msg.fields) > 1 else ""
                self._events.append(Nakked(acked, p.kind, reason))
        elif msg.kind == "HB":
            self.device_mode = msg.fields[0] if msg.fields else None
            if self.boot_epoch is None:
                self.boot_epoch = _epoch_of(msg)
        elif msg.kind == "STATE":
            values: dict[str, float] = {}
            for f in msg.fields[1:]:
                name, _, v = f.partition("=")
                try:
                    values[name] = float(v)
                except ValueError:
                    continue
            self.device_mode = msg.fields[0] if msg.fields else None
            self.last_state = StateReport(self.device_mode or "", values)
            self._events.append(self.last_state)
        elif msg.kind == "SAFE":
            self.device_mode = "SAFE"
            self._events.append(SafeEntered(msg.fields[0] if msg.fields else ""))
        elif msg.kind == "ODO":
            try:
                dist, speed = float(msg.fields[0]), float(msg.fields[1])
            except (IndexError, ValueError):
                dist = speed = float("nan")  # a reading the host cannot parse: not ok downstream
            self.stats.odometry += 1
            self.last_odometry = OdometryReport(now, dist, speed)
            self._events.append(self.last_odometry)

    def poll(self) -> list[LinkEvent]:
        """Read what has arrived, resend what timed out, send a heartbeat if due; what happened."""
        now = self.clock.now_s()
        try:
            data = self._serial.read(self._serial.in_waiting or 1)
        except (serial.SerialException, OSError) as exc:
            data = b""
            self._fault()
            self._events.append(WriteFailed(f"read: {exc}"))
        for line in self._lines.feed(data):
            got = decode(line)
            if isinstance(got, FrameError):
                self.stats.corrupt += 1
                self._fault()
                self._events.append(LineRejected(got))
            else:
                self._handle(got, now)
        for seq, p in list(self._pending.items()):
            if now - p.last_s < self.ack_timeout_s:
                continue
            if p.tries > self.retries:
                del self._pending[seq]
                self.stats.unacknowledged += 1
                self._fault()
                self._events.append(Unacknowledged(seq, p.kind, p.fields, p.tries))
            else:
                p.tries += 1
                p.last_s = now
                self.stats.resent += 1
                self._write(p.line)
        if now - self._last_hb_s >= self.heartbeat_period_s:
            self._last_hb_s = now
            self.stats.heartbeats += 1
            self._write(encode(self._next_seq(), "HB"))
        events, self._events = self._events, []
        return events

    # --- state -----------------------------------------------------------------------------
    @property
    def state(self) -> str:
        """``up``, ``degraded`` or ``down`` (see the module docstring)."""
        now = self.clock.now_s()
        assert self.down_after_s is not None
        if self._last_rx_s is None or now - self._last_rx_s > self.down_after_s:
            return "down"
        recent_fault = now - self._last_fault_s <= self.down_after_s
        if now - self._last_rx_s > 2 * self.heartbeat_period_s or recent_fault:
            return "degraded"
        return "up"

    def close(self) -> None:
        self._serial.close()

    def __enter__(self) -> SerialLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
