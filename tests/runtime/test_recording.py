"""Device calls are logged with their answers and answered again from the log on replay."""

import math

import pytest

from wdopt.rigs import load
from wdopt.runtime.clock import VirtualClock
from wdopt.runtime.devices import Ack
from wdopt.runtime.events import Events
from wdopt.runtime.log import RunLog, read_log
from wdopt.runtime.recording import (
    decode_value,
    encode_value,
    inventory,
    recorded,
    replay_devices,
)
from wdopt.runtime.sim import devices_for


@pytest.mark.parametrize(
    "value",
    [Ack(True, False, (0.1, -0.2), ""), Ack(False, refused="platform moving"), 1.5, True,
     (1, 2.5), math.inf, None, "x"],
)  # fmt: skip
def test_values_survive_encoding(value):
    import json

    back = decode_value(json.loads(json.dumps(encode_value(value))))
    assert back == value


def test_recorded_calls_are_logged_and_replay_answers_them(tmp_path):
    rig = load("rigs/li2015_intrarow.toml")
    clock = VirtualClock()
    sim = devices_for(rig, clock, seed=0)
    log = RunLog(tmp_path / "run.jsonl")
    events = Events(log)
    devs = recorded(sim, events, clock)
    assert devs.discs.units == 3  # values pass through, unlogged
    acks = [devs.discs.command_phase(1, 0.5), devs.discs.lift(2, True), devs.hitch.command(0.3)]
    clock.advance(0.2)
    phase = devs.discs.phase_rad(1)
    log.close()
    calls = [r for r in read_log(tmp_path / "run.jsonl") if r["kind"] == "call"]
    assert [(c["dev"], c["fn"]) for c in calls] == [
        ("discs", "command_phase"), ("discs", "lift"), ("hitch", "command"),
        ("discs", "phase_rad"),
    ]  # fmt: skip
    assert sim.discs.commands[0].args == (1, 0.5)  # the real device got the command

    inv = inventory(sim)
    assert inv["discs"] == {"units": 3}
    again, answers = replay_devices(inv, calls)
    assert again.discs.units == 3
    assert [again.discs.command_phase(1, 0.5), again.discs.lift(2, True),
            again.hitch.command(0.3)] == acks  # fmt: skip
    assert again.discs.phase_rad(1) == phase
    assert answers.mismatches == []
    # A different call is reported, and answered with the logged answer all the same.
    again2, answers2 = replay_devices(inv, calls)
    assert again2.discs.command_phase(1, 0.6) == acks[0]
    assert answers2.mismatches[0].logged == ("discs", "command_phase", [1, 0.5])
    assert answers2.mismatches[0].replayed == ("discs", "command_phase", [1, 0.6])
