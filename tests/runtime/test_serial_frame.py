"""The serial line format: round trip, every rejection named, and decode never raises."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wdopt.runtime.serial import (
    ERROR_CODES,
    KINDS,
    MAX_LINE,
    FrameError,
    LineBuffer,
    Message,
    checksum,
    decode,
    encode,
    seq_newer,
)


def _line(body: bytes, cs: int | None = None) -> bytes:
    cs = checksum(body) if cs is None else cs
    return b"$" + body + b"*" + f"{cs:02X}".encode() + b"\n"


def test_known_line_nmea_checksum():
    # XOR of "1,HB" = 0x31 ^ 0x2C ^ 0x48 ^ 0x42 = 0x17
    assert encode(1, "HB") == b"$1,HB*17\n"
    assert decode(b"$1,HB*17\n") == Message(1, "HB", ())
    assert decode(b"$1,HB*17\r\n") == Message(1, "HB", ())
    assert decode(b"$1,HB*17") == Message(1, "HB", ())  # newline optional
    assert decode(b"$1,HB*17".lower().replace(b"hb", b"HB")) == Message(1, "HB", ())


@pytest.mark.parametrize("kind", sorted(KINDS))
@pytest.mark.parametrize("seq", [0, 1, 255, 65535])
def test_round_trip(seq, kind):
    fields = ("laser", "0.5", "") if kind == "CMD" else ()
    assert decode(encode(seq, kind, fields)) == Message(seq, kind, fields)


@pytest.mark.parametrize(
    ("line", "code", "says"),
    [
        (b"$1,HB*17" + b"0" * MAX_LINE, "too_long", f"at most {MAX_LINE}"),
        (b"$1,H\xc3\xa9*17\n", "non_ascii", "byte 0xC3 at 4"),
        (b"$1,HB\x00*17\n", "non_ascii", "byte 0x00 at 5"),
        (b"\n", "truncated", "empty line"),
        (b"", "truncated", "empty line"),
        (b"1,HB*17\n", "no_start", "not '$'"),
        (b"$1,HB\n", "truncated", "no '*'"),
        (b"$1,HB*1\n", "truncated", "1 of 2 digits"),
        (b"$1,HB*\n", "truncated", "0 of 2 digits"),
        (b"$1,HB*1G\n", "malformed", "not two hex digits"),
        (b"$1,HB*171\n", "malformed", "not two hex digits"),
        (b"$1,HB*18\n", "bad_checksum", "expected 17, got 18"),
        (_line(b"1"), "malformed", "no kind"),
        (_line(b"1$,HB"), "malformed", "inside the body"),
        (_line(b"1*,HB"), "malformed", "inside the body"),
        (_line(b"x,HB"), "bad_seq", "'x'"),
        (_line(b"-1,HB"), "bad_seq", "'-1'"),
        (_line(b"65536,HB"), "bad_seq", "'65536'"),
        (_line(b"000001,HB"), "bad_seq", "'000001'"),
        (_line(b",HB"), "bad_seq", "''"),
        (_line(b"1,FIRE"), "unknown_kind", "'FIRE'"),
        (_line(b"1,hb"), "unknown_kind", "'hb'"),
    ],
)
def test_every_rejection_names_what_was_wrong(line, code, says):
    got = decode(line)
    assert isinstance(got, FrameError), got
    assert got.code == code
    assert code in ERROR_CODES
    assert says in got.detail, got.detail
    assert str(got).startswith(code + ": ")


@pytest.mark.parametrize(
    ("seq", "kind", "fields"),
    [
        (-1, "HB", ()),
        (65536, "HB", ()),
        (1, "FIRE", ()),
        (1, "CMD", ("a,b",)),
        (1, "CMD", ("a*",)),
        (1, "CMD", ("a\n",)),
        (1, "CMD", ("é",)),
        (1, "CMD", ("x" * MAX_LINE,)),
    ],
)
def test_encode_refuses_a_malformed_message(seq, kind, fields):
    with pytest.raises(ValueError):
        encode(seq, kind, fields)


def test_seq_newer_wraps():
    assert seq_newer(0, None)
    assert seq_newer(1, 0)
    assert seq_newer(0, 65535)  # wrap
    assert seq_newer(100, 65500)
    assert not seq_newer(5, 5)  # duplicate
    assert not seq_newer(4, 5)  # old
    assert not seq_newer(65535, 0)  # old, across the wrap
    assert not seq_newer(5 + 32768, 5)  # too far ahead reads as old


def test_line_buffer_splits_and_bounds():
    buf = LineBuffer()
    assert buf.feed(b"$1,HB*17\n$2,H") == [b"$1,HB*17\n"]
    assert buf.feed(b"B*14\n") == [b"$2,HB*14\n"]
    noise = b"x" * (MAX_LINE + 5)
    out = buf.feed(noise)
    assert len(out) == 1 and decode(out[0]).code == "too_long"  # type: ignore[union-attr]
    assert buf.feed(b"more noise\n$3,HB*15\n") == [b"$3,HB*15\n"]  # rest of the noise dropped
    assert decode(b"$3,HB*15\n") == Message(3, "HB")


_fields = st.lists(
    st.text(
        st.characters(min_codepoint=0x20, max_codepoint=0x7E, exclude_characters="$*,"), max_size=8
    ),
    max_size=6,
)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=2 * MAX_LINE))
def test_decode_never_raises_on_random_bytes(data):
    got = decode(data)
    assert isinstance(got, Message | FrameError)
    if isinstance(got, FrameError):
        assert got.code in ERROR_CODES


@settings(max_examples=300, deadline=None)
@given(
    st.integers(0, 65535),
    st.sampled_from(sorted(KINDS)),
    _fields,
    st.lists(st.tuples(st.integers(0, 200), st.integers(0, 255)), min_size=1, max_size=4),
)
def test_mutated_valid_lines_are_decoded_or_rejected_never_raise(seq, kind, fields, edits):
    line = encode(seq, kind, fields)
    mutated = bytearray(line)
    for pos, byte in edits:
        if pos < len(mutated):
            mutated[pos] = byte
        else:
            del mutated[pos % (len(mutated) + 1) :]  # a truncation
    got = decode(bytes(mutated))
    assert isinstance(got, Message | FrameError)
    if isinstance(got, Message):  # a mutation that kept the checksum: a well-formed message
        assert decode(encode(got.seq, got.kind, got.fields)) == got


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 65535), st.sampled_from(sorted(KINDS)), _fields, st.integers(0, 200))
def test_any_single_byte_change_inside_the_body_is_caught(seq, kind, fields, pos):
    line = encode(seq, kind, fields)
    star = line.rindex(b"*")
    i = 1 + pos % (star - 1)
    for flip in (0x01, 0x20, 0x7F):
        mutated = line[:i] + bytes([line[i] ^ flip]) + line[i + 1 :]
        assert isinstance(decode(mutated), FrameError)
