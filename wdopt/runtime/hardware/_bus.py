"""The bus: one :class:`~wdopt.runtime.serial.SerialLink` shared by every hardware device.

Each device owns named channels (``gimbal0_alpha``, ``laser0``...), each one set-point of the
microcontroller (``CMD,<name>,<value>``). The bus sends set-points without waiting and, in
:meth:`SerialBus.poll` (once per control tick), hands what the link reports to the channels: an
ACK makes the sent value the one the microcontroller holds and tells the device (which advances
its motion estimate from there), a NAK or an unacknowledged command marks the channel faulted, a
SAFE or BOOT line puts every channel at its safe value, a STATE report corrects what the host
believed, and ODO lines are the encoder.

**What an Ack means over serial.** The acknowledgement of a command comes a round trip after it
was sent, so the :class:`~wdopt.runtime.devices.Ack` a command returns at once cannot be about
that command. It is the link's verdict so far: ``acknowledged`` is True when the link is ``up``,
the device is armed (mode ``RUN``), and none of the command's channels has an outstanding fault
(a NAK or an unacknowledged command not since superseded by the ACK of a later command on that
channel). The fate of the command just sent shows in the next command's Ack, in
:meth:`SerialBus.fault` and in the events :meth:`SerialBus.poll` returns.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from wdopt.runtime.clock import Clock
from wdopt.runtime.devices import Ack
from wdopt.runtime.serial import (
    Acked,
    Booted,
    LinkEvent,
    Nakked,
    OdometryReport,
    SafeEntered,
    SerialLink,
    StateReport,
    Unacknowledged,
    seq_newer,
)

_UNACKNOWLEDGED = "unacknowledged"


@dataclass
class BusStats:
    """What the bus did, since it was made.

    Attributes:
        sent: set-points sent (CMD lines; resends are the link's, in ``link.stats``).
        skipped: set-points not sent because the device holds, or is about to hold, that value.
        acked, nakked, unacknowledged: outcomes of the set-points sent.
        safe_entered: SAFE lines (the device's watchdog or its own fault).
        boots: BOOT lines that announced a new boot epoch.
        state_reports: STATE lines.
        odometry: ODO lines.
    """

    sent: int = 0
    skipped: int = 0
    acked: int = 0
    nakked: int = 0
    unacknowledged: int = 0
    safe_entered: int = 0
    boots: int = 0
    state_reports: int = 0
    odometry: int = 0


@dataclass
class _Channel:
    name: str
    safe: float
    event: bool
    on_applied: Callable[[float], None] | None
    acked: float  # what the device holds, as far as the host knows
    requested: float  # the value last asked for
    inflight: dict[int, float] = field(default_factory=dict)  # seq -> value, oldest first
    last_acked_seq: int | None = None
    fault: str = ""
    fault_seq: int | None = None
    maybe: set[float] = field(default_factory=set)  # values an unacknowledged command may hold
    acked_at_odometry: int = -1  # the bus's ODO count when the last ACK came


class SerialBus:
    """The host's set-point channels over one serial link (module docstring).

    Args:
        link: the link to the microcontroller; the bus owns it from now on (poll it only
            through :meth:`poll`).
        clock: the clock of the devices' motion estimates; must be the link's (default).

    Attributes:
        link: the link.
        clock: the clock.
        stats: the bus's counters (the link's are ``link.stats``).
        last_odometry: the last encoder reading, its distance continued across reboots of the
            device (the count restarts at 0; the host adds the distance it had reached), or None.
        odometry_count: ODO lines received.
    """

    def __init__(self, link: SerialLink, clock: Clock | None = None) -> None:
        if clock is not None and clock is not link.clock:
            raise ValueError(
                "SerialBus: clock must be the link's clock (link timeouts and motion estimates "
                f"read the same time), got {clock!r} and link.clock {link.clock!r}"
            )
        self.link = link
        self.clock = link.clock
        self.stats = BusStats()
        self.last_odometry: OdometryReport | None = None
        self.odometry_count = 0
        self._channels: dict[str, _Channel] = {}
        self._by_seq: dict[int, str] = {}
        self._arm_seqs: set[int] = set()
        self._odo_offset_m = 0.0
        self._odo_raw_m: float | None = None
        self._odo_rebase = False

    # --- channels ---------------------------------------------------------------------------
    def register(
        self,
        name: str,
        safe_value: float,
        *,
        on_applied: Callable[[float], None] | None = None,
        event: bool = False,
    ) -> None:
        """Declare channel ``name`` with its safe value (what the device holds at boot and in
        its safe state).

        Args:
            name: the device's set-point name.
            safe_value: its safe value.
            on_applied: called with each value the device is known to hold from now on (an ACK,
                the safe state, a STATE report), in the order the device took them.
            event: each value is an action, not a state (a platform step, a phase reference):
                it is sent every time, and a STATE report never replays it.
        """
        if name in self._channels:
            raise ValueError(f"SerialBus.register: channel {name!r} is already registered")
        v = float(safe_value)
        self._channels[name] = _Channel(name, v, event, on_applied, acked=v, requested=v)

    def safe_setpoints(self) -> dict[str, float]:
        """Return every channel's safe value, by name (what the microcontroller must hold)."""
        return {n: c.safe for n, c in self._channels.items()}

    def send(self, name: str, value: float, *, always: bool | None = None) -> None:
        """Ask for ``value`` on channel ``name``, without waiting.

        The CMD is not sent when the device holds (or a command in flight will make it hold)
        that value and the channel has no fault, which keeps the line's load to the changes.

        Args:
            name: the channel.
            value: the set-point (finite).
            always: send even an unchanged value (default: for event channels).
        """
        ch = self._channels[name]
        v = float(value)
        ch.requested = v
        expected = next(reversed(ch.inflight.values())) if ch.inflight else ch.acked
        if not (ch.event if always is None else always) and not ch.fault and v == expected:
            self.stats.skipped += 1
            return
        seq = self.link.command(name, v)
        ch.inflight[seq] = v
        self._by_seq[seq] = name
        self.stats.sent += 1

    def ack(
        self,
        names: Iterable[str],
        *,
        value: float | tuple[float, ...] | None = None,
        clipped: bool = False,
    ) -> Ack:
        """Return the Ack of a command on channels ``names`` (module docstring: the link's
        verdict so far, not yet this command's)."""
        ok = self.link_ok() and self.link.device_mode == "RUN"
        ok = ok and not any(self._channels[n].fault for n in names)
        return Ack(ok, clipped=clipped, value=value)

    def acked(self, name: str) -> float:
        """Return the value the device holds on ``name``, as far as the host knows."""
        return self._channels[name].acked

    def is_pending(self, name: str) -> bool:
        """Return whether a command on ``name`` waits for its acknowledgement."""
        return bool(self._channels[name].inflight)

    def fault(self, name: str) -> str:
        """Return the channel's outstanding fault (``NAK <reason>``, ``unacknowledged``) or ""."""
        return self._channels[name].fault

    def is_confirmed(self, name: str) -> bool:
        """Return whether the device acknowledged the value last asked for on ``name`` and
        holds it: nothing in flight, no fault, not replaced by the safe state since."""
        ch = self._channels[name]
        return not ch.inflight and not ch.fault and ch.acked == ch.requested

    def may_hold(self, name: str, value: float) -> bool:
        """Return whether the device holds, or may hold, ``value`` on ``name``: known to, or a
        command of it is in flight or went unacknowledged (its line may have arrived)."""
        ch = self._channels[name]
        return ch.acked == value or value in ch.inflight.values() or value in ch.maybe

    def acked_since_odometry(self, name: str) -> bool:
        """Return whether ``name``'s last ACK came after the last ODO line (no encoder reading
        yet reflects it)."""
        return self._channels[name].acked_at_odometry == self.odometry_count

    # --- the link ---------------------------------------------------------------------------
    def link_ok(self) -> bool:
        """Return whether the link is ``up`` (heard within 2 heartbeats, no recent fault)."""
        return self.link.state == "up"

    def arm(self) -> int:
        """Ask the device to leave its safe state (ARM); its seq. Its ACK clears the channels'
        ``NAK safe`` faults: those commands were refused by the safe state the host knows of."""
        seq = self.link.arm()
        self._arm_seqs.add(seq)
        return seq

    def request_state(self) -> int:
        """Ask the device for its set-points (GET); its seq. The STATE lines correct what the
        host believes of every channel with nothing in flight."""
        return self.link.request_state()

    def poll(self) -> list[LinkEvent]:
        """Pump the link once (read, resend, heartbeat), route its events; return them."""
        events = self.link.poll()
        for e in events:
            self._route(e)
        return events

    # --- routing ----------------------------------------------------------------------------
    def _apply(self, ch: _Channel, value: float) -> None:
        ch.acked = value
        if ch.on_applied is not None:
            ch.on_applied(value)

    def _outcome(self, seq: int) -> tuple[_Channel, float] | None:
        name = self._by_seq.pop(seq, None)
        if name is None:
            return None
        ch = self._channels[name]
        return ch, ch.inflight.pop(seq)

    def _route(self, e: LinkEvent) -> None:
        if isinstance(e, Acked):
            self._acked(e)
        elif isinstance(e, Nakked | Unacknowledged):
            self._failed(e)
        elif isinstance(e, SafeEntered | Booted):
            if isinstance(e, SafeEntered):
                self.stats.safe_entered += 1
            else:
                self.stats.boots += 1
                self._odo_rebase = True
            for ch in self._channels.values():  # the device holds its safe values now
                ch.maybe.clear()
                ch.fault = ""
                self._apply(ch, ch.safe)
        elif isinstance(e, StateReport):
            self._state(e)
        elif isinstance(e, OdometryReport):
            self._odometry(e)

    def _acked(self, e: Acked) -> None:
        if e.kind == "ARM" and e.seq in self._arm_seqs:
            self._arm_seqs.discard(e.seq)
            for c in self._channels.values():
                if c.fault == "NAK safe":
                    c.fault = ""
        got = self._outcome(e.seq) if e.kind == "CMD" else None
        if got is None:
            return
        ch, value = got
        self.stats.acked += 1
        if not seq_newer(e.seq, ch.last_acked_seq):
            return  # a late ACK of an older set-point: the device never applies it after a newer
        ch.last_acked_seq = e.seq
        ch.maybe.clear()
        ch.acked_at_odometry = self.odometry_count
        if ch.fault and seq_newer(e.seq, ch.fault_seq):
            ch.fault = ""
        self._apply(ch, value)

    def _failed(self, e: Nakked | Unacknowledged) -> None:
        self._arm_seqs.discard(e.seq)
        got = self._outcome(e.seq) if e.kind == "CMD" else None
        if got is None:
            return
        ch, value = got
        if isinstance(e, Nakked):
            self.stats.nakked += 1
            why = f"NAK {e.reason}"
        else:
            self.stats.unacknowledged += 1
            ch.maybe.add(value)  # its line may have arrived and only the ACK been lost
            why = _UNACKNOWLEDGED
        if seq_newer(e.seq, ch.last_acked_seq):
            ch.fault, ch.fault_seq = why, e.seq

    def _state(self, e: StateReport) -> None:
        self.stats.state_reports += 1
        for name, v in e.values.items():
            ch = self._channels.get(name)
            if ch is None or ch.inflight:
                continue
            ch.maybe.clear()
            if ch.fault == _UNACKNOWLEDGED and v == ch.requested:
                ch.fault = ""  # the unacknowledged command did arrive
            if v != ch.acked:
                if ch.event:
                    ch.acked = v  # an action is never replayed from a report
                else:
                    self._apply(ch, v)

    def _odometry(self, e: OdometryReport) -> None:
        self.stats.odometry += 1
        d = e.distance_m
        if self._odo_rebase and math.isfinite(d):
            if self._odo_raw_m is not None and d < self._odo_raw_m:  # the count restarted
                self._odo_offset_m += self._odo_raw_m
            self._odo_rebase = False
        if math.isfinite(d):
            self._odo_raw_m = d
        self.last_odometry = OdometryReport(e.t_s, d + self._odo_offset_m, e.speed_m_per_s)
        self.odometry_count += 1
