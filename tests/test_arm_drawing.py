"""ArmDrawing: what the live page draws of the NAO arm, on the world's clock.

Real components: the pinocchio NAO arm model and its forward kinematics.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("pinocchio", reason="the NAO arm needs the robot extra (pin)")

from bcicore.errors import ValidationError  # noqa: E402
from bcicore_robot.arm_drawing import ArmDrawing  # noqa: E402
from bcicore_robot.gestures import REST_POSTURE  # noqa: E402
from bcicore_robot.plants.arm import build_nao_right_arm  # noqa: E402

ARM = build_nao_right_arm()


def _reproduction(n=21, seconds=2.0, name="*WAVE"):
    times = np.linspace(0.0, seconds, n)
    q = REST_POSTURE + np.outer(np.sin(np.pi * times / seconds), [-1.0, 0.2, 0.0, 0.4, 0.1])
    return SimpleNamespace(gesture=name, times=times, joints=np.clip(
        q, ARM.model.lowerPositionLimit, ARM.model.upperPositionLimit))


def test_a_gesture_is_drawn_where_its_trajectory_is_at_each_time():
    drawing = ArmDrawing(ARM, max_path=10)
    assert drawing.progress(0.0) is None
    np.testing.assert_array_equal(drawing.configuration(5.0), REST_POSTURE)
    play = _reproduction()
    drawing.play(play, start=10.0)
    np.testing.assert_array_equal(drawing.configuration(9.0), play.joints[0])
    np.testing.assert_allclose(drawing.configuration(11.0), play.joints[10])  # a sample
    assert drawing.progress(11.0) == pytest.approx(0.5)
    state = drawing.state(11.0)
    p = ARM.joint_positions(play.joints[10])
    np.testing.assert_allclose(state["front"], p[:, [1, 2]], atol=1e-4)
    np.testing.assert_allclose(state["side"], p[:, [0, 2]], atol=1e-4)
    assert len(state["path_front"]) == 10 and state["gesture"] == "*WAVE"
    assert drawing.state(13.0)["gesture"] is None and drawing.state(13.0)["last"] == "*WAVE"
    drawing.to_rest(20.0, 1.0)
    np.testing.assert_allclose(drawing.configuration(20.0), play.joints[-1])
    np.testing.assert_allclose(drawing.configuration(21.5), REST_POSTURE)
    assert drawing.state(20.5)["path_front"] == [] and drawing.progress(20.5) is None


@settings(max_examples=50, deadline=None)
@given(st.floats(-5.0, 10.0))
def test_the_drawn_joints_stay_within_what_the_gesture_visits(t):
    drawing = ArmDrawing(ARM)
    play = _reproduction()
    drawing.play(play, start=1.0)
    q = drawing.configuration(t)
    assert np.all(q >= play.joints.min(axis=0) - 1e-12)
    assert np.all(q <= play.joints.max(axis=0) + 1e-12)


@pytest.mark.parametrize("kwargs, argument", [
    ({"arm": "nao"}, "arm"), ({"arm": ARM, "max_path": 1}, "max_path"),
    ({"arm": ARM, "max_path": True}, "max_path"),
])
def test_bad_arguments_are_named(kwargs, argument):
    with pytest.raises(ValidationError) as err:
        ArmDrawing(**kwargs)
    assert err.value.argument == argument


@pytest.mark.parametrize("bad", [
    SimpleNamespace(times=np.arange(3.0), joints=np.zeros((3, 4))),
    SimpleNamespace(times=np.arange(3.0), joints=np.zeros((2, 5))),
    SimpleNamespace(times=np.array([0.0]), joints=np.zeros((1, 5))),
    SimpleNamespace(times=np.array([0.0, np.nan]), joints=np.zeros((2, 5))),
    SimpleNamespace(gesture="x"),
])
def test_a_reproduction_that_is_not_one_is_refused(bad):
    drawing = ArmDrawing(ARM)
    with pytest.raises(ValidationError) as err:
        drawing.play(bad, 0.0)
    assert err.value.argument == "reproduction"
    np.testing.assert_array_equal(drawing.configuration(0.0), REST_POSTURE)  # unchanged
