"""An emulated microcontroller: the device end of the serial protocol, for tests.

It listens on the master side of a pseudo-terminal pair (`os.openpty`); the host opens `port`
(the slave's name) with pyserial. A thread reads lines, acknowledges every CMD, ARM and GET by seq
(a resent seq is answered again and never applied twice; a replayed one is dropped; a set-point
older than the one in force is refused), answers every heartbeat with its own carrying its mode
and boot epoch, and keeps the actuators' set-points.

**Watchdog.** When no valid line (heartbeat or command) has come for ``watchdog_s`` the device
goes to its safe state: every actuator at its declared safe value (the laser off), a SAFE line
sent, and every CMD refused (NAK ``safe``) until an explicit ARM arrives, which itself shows the
link is back. It starts in the safe state.

**Heartbeat 50 ms, watchdog 250 ms (5 missed heartbeats).** One heartbeat line is ~12 bytes,
1 ms at 115200 baud: 2 % of the line. Five periods let four heartbeats in a row be lost to noise
without a false stop. 250 ms, plus at most one period until the host notices, is short against the
machines: at 2 km/h (Li 2015) the machine moves 0.14 m in 0.25 s, about a third of the 0.4-0.5 m
crop spacing, so blades stuck in a cutting state reach at most the next crop's approach; at
0.45 m/s (Zhang 2025) 0.11 m, under half the 0.25 m spacing; and the laser (Xiong 2017, dwell
0.64 s) is off within 0.30 s of the last heartbeat, well inside one dwell, so a lost link cannot
give a second full dose or a dose off target.

**Boot.** It announces each boot with ``BOOT,<epoch>`` (``boot_epoch``, one more at every
`reboot`) and carries the epoch in every heartbeat answer, ``HB,<mode>,<epoch>``, so a host that
missed the BOOT still resynchronises (`wdopt.runtime.serial.link`). `reboot` is what a reset
of the microcontroller does: seq from 0, every set-point safe, nothing remembered of the host.

**Encoder and platform.** With ``speed_m_per_s`` (a function of the seconds since the device was
made) or ``platform_speed_m_per_s`` it sends ``ODO,<distance_m>,<speed_m_per_s>`` every
``odometry_period_s``: the distance integrates the speed function plus the platform's motion, and
restarts at 0 on a reboot. With ``platform_speed_m_per_s`` a ``platform_step`` set-point of
L > 0 moves the platform L metres forward at that speed and stops it there (a new step while it
moves is refused, NAK ``busy``), 0 stops it where it is, and so does the safe state.

**State.** A GET is answered with its ACK and then the set-points in one or more ``STATE`` lines
(as many as keep each line within `MAX_LINE`), each ``STATE,<mode>,<name>=<value>...``.

**Fault knobs** (`Faults`, seeded): drop incoming lines, drop, corrupt or duplicate outgoing ones,
delay outgoing ones; `cut` and `restore` the line; `inject` raw bytes towards the host.
"""

from __future__ import annotations

import math
import os
import random
import select
import threading
import time
import tty
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from ._frame import MAX_LINE, SEQ_MOD, FrameError, LineBuffer, Message, decode, encode, seq_newer

HEARTBEAT_PERIOD_S = 0.05
WATCHDOG_S = 0.25
ODOMETRY_PERIOD_S = 0.01
PLATFORM_STEP = "platform_step"
"""The set-point of the stop-and-go platform: a step length, metres (0: stop)."""
_ANSWERED_KEPT = 64
_RECENT_KEPT = 256


@dataclass
class Faults:
    """Probabilities per line, and counts that hit the next lines deterministically."""

    drop_rx: float = 0.0
    drop_tx: float = 0.0
    corrupt_tx: float = 0.0
    duplicate_tx: float = 0.0
    delay_tx_s: float = 0.0
    seed: int = 0
    drop_next_rx: int = 0
    drop_next_tx: int = 0
    corrupt_next_tx: int = 0
    duplicate_next_tx: int = 0
    only_kind: str | None = None
    """The ``*_next_*`` counts hit only lines of this kind (None: any line)."""

    def hits(self, kind: str | None) -> bool:
        return self.only_kind is None or kind == self.only_kind


@dataclass(frozen=True)
class Snapshot:
    mode: str
    setpoints: dict[str, float]
    last_rx_s: float | None
    safe_since_s: float | None
    corrupt: int
    applied: int
    seq_rejected: int
    boot_epoch: int = 0
    distance_m: float = 0.0
    platform_moving: bool = False
    recent: tuple[tuple[str, float], ...] = ()
    """The last set-points applied, (name, value), oldest first (at most 256)."""


@dataclass
class EmulatedDevice:
    """The device. ``safe`` maps each actuator to its safe value (the rig's safe state).

    ``speed_m_per_s``, ``platform_speed_m_per_s`` and ``odometry_period_s``: the encoder stream
    and the platform (module docstring); ``boot_epoch``: the epoch of the first boot.
    """

    safe: dict[str, float]
    watchdog_s: float = WATCHDOG_S
    tick_s: float = 0.001
    faults: Faults = field(default_factory=Faults)
    speed_m_per_s: Callable[[float], float] | None = None
    platform_speed_m_per_s: float | None = None
    odometry_period_s: float = ODOMETRY_PERIOD_S
    boot_epoch: int = 1

    def __post_init__(self) -> None:
        p = self.platform_speed_m_per_s
        if p is not None and not (math.isfinite(p) and p > 0.0):
            raise ValueError(f"EmulatedDevice: platform_speed_m_per_s must be > 0 m/s, got {p}")
        if not self.odometry_period_s > 0.0:
            raise ValueError(
                f"EmulatedDevice: odometry_period_s must be > 0 s, got {self.odometry_period_s}"
            )
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line discipline, before the host opens it
        self.port = os.ttyname(self._slave)
        self._lock = threading.Lock()
        self._rng = random.Random(self.faults.seed)
        self._seq_rejected = 0
        self._corrupt = 0
        self._applied = 0
        self._cut = False
        self._delayed: list[tuple[float, bytes]] = []
        self._recent: deque[tuple[str, float]] = deque(maxlen=_RECENT_KEPT)
        self._t0 = time.monotonic()
        self._boot(self._t0)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="emulated-mcu", daemon=True)
        self._thread.start()

    def _boot(self, now: float) -> None:
        """The state at power-on: seq 0, safe set-points, nothing known of the host; BOOT sent."""
        self._setpoints = dict(self.safe)
        self._mode = "SAFE"
        self._seq = 0
        self._host_seq: int | None = None
        self._answered: dict[int, tuple[str, tuple[str, ...]]] = {}  # seq -> ACK/NAK sent
        self._actuator_seq: dict[str, int] = {}
        self._last_rx_s: float | None = None
        self._safe_since_s: float | None = now
        self._lines = LineBuffer()
        self._distance_m = 0.0
        self._step_left_m = 0.0
        self._last_tick_s = now
        self._last_odo_s = now
        self._send("BOOT", (str(self.boot_epoch),))

    # --- test controls ---------------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        with self._lock:
            return Snapshot(
                self._mode,
                dict(self._setpoints),
                self._last_rx_s,
                self._safe_since_s,
                self._corrupt,
                self._applied,
                self._seq_rejected,
                self.boot_epoch,
                self._distance_m,
                self._step_left_m > 0.0,
                tuple(self._recent),
            )

    def reboot(self) -> None:
        """Reset the microcontroller: lines not yet sent are lost, the boot epoch grows by one,
        and it boots as at power-on (safe, seq from 0, BOOT sent)."""
        with self._lock:
            self._delayed.clear()
            self.boot_epoch += 1
            self._boot(time.monotonic())

    def set_faults(self, **changes: float | int | str | None) -> None:
        """Change `Faults` knobs while the device runs (``drop_next_rx=1, only_kind="CMD"``)."""
        with self._lock:
            for name, value in changes.items():
                if not hasattr(self.faults, name):
                    raise AttributeError(f"Faults has no knob {name!r}")
                setattr(self.faults, name, value)

    def cut(self) -> None:
        """The cable is cut: everything read is lost, nothing is sent."""
        with self._lock:
            self._cut = True

    def restore(self) -> None:
        with self._lock:
            self._cut = False

    def inject(self, line: bytes) -> None:
        """Raw bytes towards the host (a replayed or forged line)."""
        os.write(self._master, line)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        os.close(self._master)
        os.close(self._slave)

    def __enter__(self) -> EmulatedDevice:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- the device ------------------------------------------------------------------------
    def _send(self, kind: str, fields: tuple[str, ...] = ()) -> None:
        line = encode(self._seq, kind, fields)
        self._seq = (self._seq + 1) % SEQ_MOD
        f = self.faults
        if f.drop_next_tx > 0 and f.hits(kind):
            f.drop_next_tx -= 1
            return
        if f.drop_tx and self._rng.random() < f.drop_tx:
            return
        if f.corrupt_next_tx > 0 and f.hits(kind):
            f.corrupt_next_tx -= 1
            line = self._corrupt_line(line)
        elif f.corrupt_tx and self._rng.random() < f.corrupt_tx:
            line = self._corrupt_line(line)
        copies = 1
        if f.duplicate_next_tx > 0 and f.hits(kind):
            f.duplicate_next_tx -= 1
            copies = 2
        elif f.duplicate_tx and self._rng.random() < f.duplicate_tx:
            copies = 2
        self._delayed.extend([(time.monotonic() + f.delay_tx_s, line)] * copies)

    def _corrupt_line(self, line: bytes) -> bytes:
        """One bit flipped in one byte between ``$`` and the newline."""
        i = self._rng.randrange(1, len(line) - 1)
        return line[:i] + bytes([line[i] ^ 0x01]) + line[i + 1 :]

    def _flush(self, now: float) -> None:
        due = [line for t, line in self._delayed if t <= now]
        self._delayed = [(t, line) for t, line in self._delayed if t > now]
        if due and not self._cut:
            os.write(self._master, b"".join(due))

    def _enter_safe(self, reason: str, now: float) -> None:
        self._setpoints = dict(self.safe)
        self._step_left_m = 0.0
        self._mode = "SAFE"
        self._safe_since_s = now
        self._send("SAFE", (reason,))

    def _answer(self, seq: int, kind: str, fields: tuple[str, ...]) -> None:
        self._answered[seq] = (kind, fields)
        if len(self._answered) > _ANSWERED_KEPT:
            del self._answered[next(iter(self._answered))]
        self._send(kind, fields)

    def _handle(self, msg: Message, now: float) -> None:
        """A host seq older than the newest seen is a resend (answered as the first time, never
        applied twice), the late resend of a lost line (handled if it is within the last
        `_ANSWERED_KEPT` seqs and not a heartbeat), or a replay (dropped, it does not feed the
        watchdog). A set-point is never applied after a newer one for the same actuator."""
        if not seq_newer(msg.seq, self._host_seq):
            assert self._host_seq is not None
            back = (self._host_seq - msg.seq) % SEQ_MOD
            if msg.seq in self._answered:
                self._last_rx_s = now
                self._send(*self._answered[msg.seq])
                return
            if msg.kind == "HB" or back > _ANSWERED_KEPT:
                self._seq_rejected += 1
                return
        else:
            self._host_seq = msg.seq
        self._last_rx_s = now
        if msg.kind == "HB":
            self._send("HB", (self._mode, str(self.boot_epoch)))
            return
        ack = str(msg.seq)
        if msg.kind == "ARM":
            self._mode = "RUN"
            self._safe_since_s = None
        elif msg.kind == "GET":
            self._answer(msg.seq, "ACK", (ack,))
            self._send_state()
            return
        elif msg.kind == "CMD":
            reason = self._refuse(msg)
            if reason:
                self._answer(msg.seq, "NAK", (ack, reason))
                return
            name = msg.fields[0]
            if not seq_newer(msg.seq, self._actuator_seq.get(name)):
                self._answer(msg.seq, "NAK", (ack, "seq"))  # a newer set-point is in force
                return
            value = float(msg.fields[1])
            if name == PLATFORM_STEP and self.platform_speed_m_per_s is not None:
                if value > 0.0 and self._step_left_m > 0.0:
                    self._answer(msg.seq, "NAK", (ack, "busy"))
                    return
                self._step_left_m = value
            self._actuator_seq[name] = msg.seq
            self._setpoints[name] = value
            self._recent.append((name, value))
            self._applied += 1
        else:
            self._answer(msg.seq, "NAK", (ack, "kind"))
            return
        self._answer(msg.seq, "ACK", (ack,))

    def _refuse(self, msg: Message) -> str:
        if len(msg.fields) != 2 or msg.fields[0] not in self.safe:
            return "actuator"
        try:
            value = float(msg.fields[1])
        except ValueError:
            return "value"
        if not math.isfinite(value) or (msg.fields[0] == PLATFORM_STEP and value < 0.0):
            return "value"
        return "safe" if self._mode == "SAFE" else ""

    def _send_state(self) -> None:
        """The set-points in as few STATE lines as keep each within `MAX_LINE`."""
        head = f"${SEQ_MOD - 1},STATE,{self._mode}"  # the longest seq
        fields: list[str] = []
        size = len(head) + len("*XX\n")
        for k, v in sorted(self._setpoints.items()):
            item = f"{k}={v!r}"
            if fields and size + 1 + len(item) > MAX_LINE:
                self._send("STATE", (self._mode, *fields))
                fields, size = [], len(head) + len("*XX\n")
            fields.append(item)
            size += 1 + len(item)
        self._send("STATE", (self._mode, *fields))

    def _move(self, now: float) -> None:
        """Integrate the encoder and the platform to ``now``; send ODO when one is due."""
        dt, self._last_tick_s = now - self._last_tick_s, now
        v_ground = 0.0 if self.speed_m_per_s is None else float(self.speed_m_per_s(now - self._t0))
        v_platform = 0.0
        if self._step_left_m > 0.0 and self.platform_speed_m_per_s is not None:
            ds = min(self.platform_speed_m_per_s * dt, self._step_left_m)
            self._step_left_m -= ds
            self._distance_m += ds
            v_platform = self.platform_speed_m_per_s if self._step_left_m > 0.0 else 0.0
        self._distance_m += v_ground * dt
        if self.speed_m_per_s is None and self.platform_speed_m_per_s is None:
            return
        if now - self._last_odo_s >= self.odometry_period_s:
            self._last_odo_s = now
            self._send("ODO", (f"{self._distance_m:.6f}", f"{v_ground + v_platform:.6f}"))

    def _run(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self._master], [], [], self.tick_s)
            data = os.read(self._master, 4096) if ready else b""
            now = time.monotonic()
            with self._lock:
                if self._cut:
                    data = b""
                for line in self._lines.feed(data):
                    f = self.faults
                    got = decode(line)
                    if f.drop_next_rx > 0 and f.hits(getattr(got, "kind", None)):
                        f.drop_next_rx -= 1
                        continue
                    if f.drop_rx and self._rng.random() < f.drop_rx:
                        continue
                    if isinstance(got, FrameError):
                        self._corrupt += 1
                    else:
                        self._handle(got, now)
                last = self._last_rx_s
                if self._mode == "RUN" and (last is None or now - last > self.watchdog_s):
                    self._enter_safe("watchdog", now)
                self._move(now)
                self._flush(now)
