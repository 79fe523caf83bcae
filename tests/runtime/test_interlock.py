"""The laser interlock on its own: every combination of its four conditions; only all true fires."""

import itertools

import numpy as np
import pytest

from wdopt.runtime.interlock import Verdict, laser_may_fire

NAMES = ("gimbal_settled", "target_in_reach", "platform_stopped", "link_ok")


@pytest.mark.parametrize("values", list(itertools.product([False, True], repeat=4)))
def test_only_all_true_fires(values):
    v = laser_may_fire(**dict(zip(NAMES, values, strict=True)))
    assert isinstance(v, Verdict)
    assert v.ok is all(values) and bool(v) is all(values)
    assert (v.reason == "") is all(values)


@pytest.mark.parametrize("name", NAMES)
def test_each_condition_alone_refuses_with_its_reason(name):
    args = dict.fromkeys(NAMES, True) | {name: False}
    v = laser_may_fire(**args)
    words = {
        "gimbal_settled": "settled",
        "target_in_reach": "coverage",
        "platform_stopped": "moving",
        "link_ok": "link",
    }
    assert not v.ok and words[name] in v.reason


@pytest.mark.parametrize("truthy", [1, "yes", np.bool_(True), None, np.array([True])])
def test_only_a_real_true_counts(truthy):
    args = dict.fromkeys(NAMES, True) | {"gimbal_settled": truthy}
    assert not laser_may_fire(**args).ok


def test_arguments_are_keyword_only():
    with pytest.raises(TypeError):
        laser_may_fire(True, True, True, True)  # type: ignore[misc]
