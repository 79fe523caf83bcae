"""`wdopt run` and `wdopt replay`: bad sources, ports, rigs and logs get one clear line, exit 2."""

from pathlib import Path

import pytest

from wdopt import cli

RIGS = Path(__file__).resolve().parent.parent / "rigs"
LI = str(RIGS / "li2015_intrarow.toml")


def run(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize(
    ("source", "words"),
    [
        ("hough:3", "unknown kind 'hough'"),
        ("sim:-1", "SEED must be >= 0"),
        ("sim:x", "SEED must be an integer"),
        ("folder:/no/such/folder", "/no/such/folder"),
        ("video:/no/such.avi", "/no/such.avi"),
        ("camera:x", "camera:N needs an integer N"),
        ("folder:", "expected sim[:SEED]"),
    ],
)
def test_bad_sources_get_one_line_and_exit_2(capsys, source, words):
    code, _, err = run(capsys, "run", "--rig", LI, "--source", source, "--duration", "0.1")
    assert code == 2
    assert err.startswith("wdopt: error: --source") and words in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_a_bad_port_gets_one_line_and_exit_2(capsys):
    code, _, err = run(
        capsys, "run", "--rig", LI, "--serial", "/dev/no-such-tty", "--duration", "1"
    )
    assert code == 2
    assert err.startswith("wdopt: error: --serial /dev/no-such-tty: cannot open the port")
    assert err.count("\n") == 1


def test_bad_rigs_get_one_line_and_exit_2(capsys, tmp_path):
    code, _, err = run(capsys, "run", "--rig", str(tmp_path / "nope.toml"))
    assert code == 2 and "nope.toml: no such rig file" in err
    text = Path(LI).read_text()
    blade = text.index("[blade]")
    no_tool = tmp_path / "no_tool.toml"
    no_tool.write_text(text[:blade] + text[text.index("[hitch]") :])
    code, _, err = run(capsys, "run", "--rig", str(no_tool))
    assert code == 2 and "no_tool.toml: no controller for this rig" in err


def test_replay_of_a_file_that_is_not_a_run_log(capsys, tmp_path):
    log = tmp_path / "x.jsonl"
    log.write_text('{"kind": "obs", "t_s": 0}\nnot json\n')
    code, _, err = run(capsys, "replay", str(log))
    assert code == 2 and "x.jsonl: no start record" in err
    code, _, err = run(capsys, "replay", str(tmp_path / "none.jsonl"))
    assert code == 2 and "none.jsonl" in err


XIONG = str(RIGS / "xiong2017_laser.toml")


def test_a_simulated_run_logs_and_replays_to_the_same_commands(capsys, tmp_path):
    import json

    log = str(tmp_path / "run.jsonl")
    for seed in (1, 2):  # two runs appended to one log
        code, out, _ = run(capsys, "run", "--rig", XIONG, "--source", f"sim:{seed}",
                           "--duration", "1.5", "--log", log, "--json", "--quiet")  # fmt: skip
        summary = json.loads(out)
        assert code in (0, 1) and summary["ticks"] == 150 and summary["commands"] > 0
        assert summary["devices"] == "simulated" and summary["log"] == log
    code, out, _ = run(capsys, "replay", log, "--json")
    rep = json.loads(out)
    assert code == 0 and rep["same"] and rep["observations"] == 150
    assert rep["calls_logged"] == rep["calls_replayed"] == summary["commands"]
    code, out, _ = run(capsys, "replay", log, "--run", "1")
    assert code == 0 and "same commands" in out
    code, _, err = run(capsys, "replay", log, "--run", "3")
    assert code == 2 and "holds 2 run(s), no run 3" in err


ZHANG = str(RIGS / "zhang2025_corn.toml")


def test_run_on_the_serial_line_to_an_emulated_microcontroller(capsys, tmp_path):
    """`--serial`: the same controller on hardware devices over a real pseudo-terminal pair, on
    the wall clock, against the emulated microcontroller (watchdog, encoder stream)."""
    import json

    from wdopt import rigs
    from wdopt.runtime.hardware import safe_setpoints
    from wdopt.runtime.serial import EmulatedDevice

    rig = rigs.load(ZHANG)
    speed = float(rig.travel.speed_m_per_s)
    with EmulatedDevice(safe_setpoints(rig), speed_m_per_s=lambda _t: speed) as mcu:
        code, out, err = run(capsys, "run", "--rig", ZHANG, "--serial", mcu.port,
                             "--duration", "1.0", "--json", "--quiet")  # fmt: skip
        snap = mcu.snapshot()
    summary = json.loads(out)
    assert code in (0, 1), err
    assert summary["devices"] == f"serial {mcu.port}"
    assert summary["ticks"] >= 90 and summary["commands"] > 0
    assert summary["distance_m"] > 0.3  # the MCU's encoder (its count since boot)
    assert snap.applied > 0  # the MCU received set-points
    # At the end of the run the controller put the tines at their safe spin.
    assert snap.setpoints["tine_spin"] == pytest.approx(float(rig.runtime.tine_safe_spin_rad_per_s))
