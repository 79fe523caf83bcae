"""Record every call a controller makes to its devices, and answer them again on replay.

:class:`RecordedDevices` wraps a device set (simulated or hardware): each call of an actuator's
method is passed on and logged as a ``call`` record (device, method, arguments, answer).
:class:`ReplayDevices` is the same set built from a log: each call is checked against the next
logged one and answered with the logged answer, so a controller replayed on the logged
observations must make the same calls, in the same order, with the same arguments
(:mod:`wdopt.runtime.replay`). Odometry is not wrapped: the run loop logs its readings in the
observations.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

from wdopt.runtime.devices import Ack, OdometryReading
from wdopt.runtime.events import Events

# The device-set fields that hold one device, and those that hold a tuple of them.
SINGLE = ("tines", "discs", "hitch", "platform")
MANY = ("gimbals", "lasers")
# Attributes that are values, not calls: recorded once in the inventory.
VALUES = ("units",)


def encode_value(v: Any) -> Any:
    """A call's argument or answer as JSON (an Ack as a tagged list)."""
    if isinstance(v, Ack):
        return {"ack": [v.acknowledged, v.clipped, encode_value(v.value), v.refused]}
    if isinstance(v, tuple | list):
        return [encode_value(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return {"float": repr(v)}
    return v


def decode_value(v: Any) -> Any:
    """The value :func:`encode_value` wrote (lists come back as tuples)."""
    if isinstance(v, dict) and "ack" in v:
        a, c, value, r = v["ack"]
        return Ack(a, c, decode_value(value), r)
    if isinstance(v, dict) and "float" in v:
        return float(v["float"])
    if isinstance(v, list):
        return tuple(decode_value(x) for x in v)
    return v


class _Recorded:
    def __init__(self, name: str, device: Any, events: Events, clock: Any) -> None:
        object.__setattr__(self, "_name", name)
        object.__setattr__(self, "_device", device)
        object.__setattr__(self, "_events", events)
        object.__setattr__(self, "_clock", clock)

    def __getattr__(self, attr: str) -> Any:
        value = getattr(self._device, attr)
        if attr.startswith("_") or not callable(value):
            return value

        def call(*args: Any) -> Any:
            out = value(*args)
            self._events.write(
                "call",
                t_s=self._clock.now_s(),
                dev=self._name,
                fn=attr,
                args=encode_value(args),
                ret=encode_value(out),
            )
            return out

        return call

    def __setattr__(self, attr: str, value: Any) -> None:
        setattr(self._device, attr, value)


def _names(devices: Any) -> Iterator[tuple[str, str, Any]]:
    """(field, device name, device) of every actuator present."""
    for f in SINGLE:
        d = getattr(devices, f, None)
        if d is not None:
            yield f, f, d
    for f in MANY:
        for i, d in enumerate(getattr(devices, f, ())):
            yield f, f"{f}[{i}]", d


@dataclass
class DeviceSet:
    """A set of devices with the fields of :class:`wdopt.runtime.sim.SimDevices`."""

    odometry: Any
    tines: Any = None
    discs: Any = None
    hitch: Any = None
    gimbals: tuple[Any, ...] = ()
    lasers: tuple[Any, ...] = ()
    platform: Any = None
    inventory: dict[str, dict[str, Any]] = field(default_factory=dict)
    poll: Callable[[], Any] | None = None
    """The hardware link's poll (run once a tick by the run loop), or None for simulated ones."""

    def actuators(self) -> list[Any]:
        return [d for _, _, d in _names(self)]


def inventory(devices: Any) -> dict[str, dict[str, Any]]:
    """The devices present and their value attributes (logged in the run's start record)."""
    out: dict[str, dict[str, Any]] = {}
    for _, name, d in _names(devices):
        out[name] = {a: getattr(d, a) for a in VALUES if hasattr(d, a)}
    return out


def recorded(devices: Any, events: Events, clock: Any) -> DeviceSet:
    """Wrap every actuator of ``devices`` so that each call is logged."""
    out = DeviceSet(
        devices.odometry, inventory=inventory(devices), poll=getattr(devices, "poll", None)
    )
    for f, name, d in _names(devices):
        w = _Recorded(name, d, events, clock)
        if f in SINGLE:
            setattr(out, f, w)
        else:
            setattr(out, f, (*getattr(out, f), w))
    return out


@dataclass(frozen=True)
class Mismatch:
    """A replayed call that differs from the logged one."""

    index: int
    logged: tuple[str, str, Any]
    replayed: tuple[str, str, Any]


class _Calls:
    """The logged calls, consumed in order by the replay devices."""

    def __init__(self, calls: list[dict[str, Any]]) -> None:
        self.calls = calls
        self.i = 0
        self.mismatches: list[Mismatch] = []
        self.extra = 0

    def answer(self, dev: str, fn: str, args: tuple[Any, ...]) -> Any:
        mine = (dev, fn, encode_value(args))
        if self.i >= len(self.calls):
            self.extra += 1
            self.mismatches.append(Mismatch(self.i, ("", "", None), mine))
            return Ack(False)
        rec = self.calls[self.i]
        self.i += 1
        logged = (rec["dev"], rec["fn"], rec["args"])
        if logged != mine:
            self.mismatches.append(Mismatch(self.i - 1, logged, mine))
        return decode_value(rec["ret"])


class _Replayed:
    def __init__(self, name: str, calls: _Calls, values: dict[str, Any]) -> None:
        object.__setattr__(self, "_name", name)
        object.__setattr__(self, "_calls", calls)
        object.__setattr__(self, "_values", values)

    def __getattr__(self, attr: str) -> Any:
        if attr in self._values:
            return self._values[attr]
        if attr.startswith("_"):
            raise AttributeError(attr)
        return lambda *args: self._calls.answer(self._name, attr, args)

    def __setattr__(self, attr: str, value: Any) -> None:
        pass  # e.g. a controller installing its laser interlock: nothing to do on replay


class _NoOdometry:
    def read(self) -> OdometryReading:
        raise RuntimeError("replay: odometry comes from the logged observations")


def replay_devices(
    inv: dict[str, dict[str, Any]], calls: list[dict[str, Any]]
) -> tuple[DeviceSet, _Calls]:
    """The device set of a logged run's inventory, answering from its logged ``calls``."""
    log = _Calls(calls)
    out = DeviceSet(_NoOdometry(), inventory=inv)
    for name, values in inv.items():
        d = _Replayed(name, log, values)
        if "[" in name:
            f = name.split("[")[0]
            setattr(out, f, (*getattr(out, f), d))
        else:
            setattr(out, name, d)
    return out, log
