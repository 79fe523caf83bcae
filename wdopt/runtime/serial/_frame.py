"""The line format of the serial protocol: one ASCII line per message, NMEA style.

    $<seq>,<kind>[,<field>...]*<XX>\\n

``seq`` is the sender's sequence number, 0..65535, wrapping; ``kind`` a short verb out of `KINDS`;
``XX`` the XOR of every byte between ``$`` and ``*`` as two hexadecimal digits. A line, newline
included, is at most `MAX_LINE` bytes, so a reader's buffer is bounded and a line of noise without a
newline cannot grow it.

`decode` never raises on bad bytes: it returns a `Message` or a `FrameError` that names what was
wrong (faults are values). `encode` raises `ValueError` on a malformed message, which is a bug of
the caller, never a fault of the line.
"""

from __future__ import annotations

from dataclasses import dataclass

MAX_LINE = 128
"""Longest line in bytes, ``$`` to newline: 11 ms at 115200 baud."""

SEQ_MOD = 65536

KINDS = frozenset({"HB", "ACK", "NAK", "CMD", "ARM", "GET", "STATE", "SAFE", "ODO", "BOOT"})
"""HB heartbeat, ACK/NAK acknowledgement of a seq, CMD set-point, ARM leave the safe state,
GET ask for the state, STATE the state, SAFE the device entered its safe state, ODO an encoder
reading (distance, speed), BOOT the device (re)booted, with its boot epoch."""

_FORBIDDEN = frozenset(b"$*,\r\n")


@dataclass(frozen=True)
class Message:
    """One decoded line."""

    seq: int
    kind: str
    fields: tuple[str, ...] = ()


@dataclass(frozen=True)
class FrameError:
    """Why a line was rejected: ``code`` is one of the `ERROR_CODES`, ``detail`` says more."""

    code: str
    detail: str
    line: bytes = b""

    def __str__(self) -> str:
        return f"{self.code}: {self.detail}"


ERROR_CODES = (
    "too_long",
    "non_ascii",
    "no_start",
    "truncated",
    "malformed",
    "bad_checksum",
    "bad_seq",
    "unknown_kind",
)


def checksum(body: bytes) -> int:
    """XOR of the bytes of ``body`` (what lies between ``$`` and ``*``)."""
    x = 0
    for b in body:
        x ^= b
    return x


def encode(seq: int, kind: str, fields: tuple[str, ...] | list[str] = ()) -> bytes:
    """The line of one message, newline included."""
    if not 0 <= seq < SEQ_MOD:
        raise ValueError(f"seq {seq} outside 0..{SEQ_MOD - 1}")
    if kind not in KINDS:
        raise ValueError(f"unknown kind {kind!r}")
    parts = [str(seq), kind]
    for f in fields:
        raw = f.encode("ascii")  # UnicodeEncodeError is a ValueError
        if any(b in _FORBIDDEN or not 0x20 <= b <= 0x7E for b in raw):
            raise ValueError(f"field {f!r} holds a separator or a non-printable byte")
        parts.append(f)
    body = ",".join(parts).encode("ascii")
    line = b"$" + body + b"*" + f"{checksum(body):02X}".encode("ascii") + b"\n"
    if len(line) > MAX_LINE:
        raise ValueError(f"line of {len(line)} bytes exceeds {MAX_LINE}")
    return line


def _hex2(raw: bytes) -> int | None:
    if len(raw) != 2 or any(b not in b"0123456789abcdefABCDEF" for b in raw):
        return None
    return int(raw, 16)


def decode(line: bytes) -> Message | FrameError:
    """The message of ``line`` (trailing ``\\n`` or ``\\r\\n`` optional), or why it is rejected."""
    if len(line) > MAX_LINE:
        return FrameError("too_long", f"{len(line)} bytes, at most {MAX_LINE}", line[:MAX_LINE])
    raw = line[:-1] if line.endswith(b"\n") else line
    raw = raw[:-1] if raw.endswith(b"\r") else raw
    for i, b in enumerate(raw):
        if not 0x20 <= b <= 0x7E:
            return FrameError("non_ascii", f"byte 0x{b:02X} at {i} is not printable ASCII", line)
    if not raw:
        return FrameError("truncated", "empty line", line)
    if raw[:1] != b"$":
        return FrameError("no_start", f"line starts with {raw[:1]!r}, not '$'", line)
    star = raw.rfind(b"*")
    if star < 0:
        return FrameError("truncated", "no '*' and checksum: the line was cut short", line)
    body, tail = raw[1:star], raw[star + 1 :]
    if len(tail) < 2 and all(b in b"0123456789abcdefABCDEF" for b in tail):
        return FrameError("truncated", f"checksum has {len(tail)} of 2 digits", line)
    got = _hex2(tail)
    if got is None:
        return FrameError("malformed", f"checksum {tail!r} is not two hex digits", line)
    expected = checksum(body)
    if got != expected:
        return FrameError("bad_checksum", f"expected {expected:02X}, got {got:02X}", line)
    if b"$" in body or b"*" in body:
        return FrameError("malformed", "'$' or '*' inside the body", line)
    parts = body.decode("ascii").split(",")
    if len(parts) < 2:
        return FrameError("malformed", "no kind after the seq", line)
    seq_s, kind = parts[0], parts[1]
    if not (seq_s.isdigit() and len(seq_s) <= 5 and int(seq_s) < SEQ_MOD):
        return FrameError("bad_seq", f"seq {seq_s!r} is not an integer 0..{SEQ_MOD - 1}", line)
    if kind not in KINDS:
        return FrameError("unknown_kind", f"kind {kind!r} is not one of {sorted(KINDS)}", line)
    return Message(int(seq_s), kind, tuple(parts[2:]))


def seq_newer(seq: int, last: int | None) -> bool:
    """Whether ``seq`` comes after ``last`` in the wrapping sequence (within half the range)."""
    if last is None:
        return True
    d = (seq - last) % SEQ_MOD
    return 0 < d < SEQ_MOD // 2


class LineBuffer:
    """Splits a byte stream into lines. A run of more than `MAX_LINE` bytes without a newline is
    handed on as one over-long line (which `decode` rejects), and the rest up to the next newline
    is dropped."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._discarding = False

    def feed(self, data: bytes) -> list[bytes]:
        out: list[bytes] = []
        self._buf += data
        while True:
            nl = self._buf.find(b"\n")
            if nl < 0:
                if len(self._buf) > MAX_LINE:
                    if not self._discarding:
                        out.append(bytes(self._buf))
                    self._discarding = True
                    self._buf.clear()
                return out
            line = bytes(self._buf[: nl + 1])
            del self._buf[: nl + 1]
            if self._discarding:
                self._discarding = False
                continue
            out.append(line)
