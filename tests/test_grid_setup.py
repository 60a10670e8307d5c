"""``bcicore_robot.grid_setup``: the live rule for unconfident P300 decisions in the
simulated grid session (``build_session(unconfident="repeat")``, :class:`ConfidentOnly`)."""

from __future__ import annotations

import dataclasses

import pytest

pytest.importorskip("pymunk", reason="the grid session's robot needs the robot extra")

from bcicore.errors import ValidationError  # noqa: E402
from bcicore_robot.grid_setup import ConfidentOnly, build_session, learn_gestures  # noqa: E402
from bcicore_robot.grid_user import FIG4_TASK  # noqa: E402

#: The Fig. 4 room with walks and turns only (no gesture library needed).
WALKS = dataclasses.replace(FIG4_TASK, name="walks",  # no gesture the user wants
                            commands=("@FWRD", "@TRHT", "@FWRD", "@TRNL", "@FWRD"))


@pytest.fixture(scope="module")
def gestures():
    return learn_gestures(":memory:", n_demos=3)  # a wrong selection may be a gesture


def _run(unconfident: str, seed: int, gestures, carry: int = 2):
    session, info = build_session(WALKS, eeg="synthetic", snr=0.7, random_state=seed,
                                  gestures=gestures,
                                  max_time=120.0, unconfident=unconfident,
                                  settings={"n_repetitions": 2, "carry": carry})
    return session, session.run(), info


def test_repeat_selects_only_what_the_posterior_backs_and_flashes_again_otherwise(
        gestures):
    withheld = 0
    for seed in range(3):
        session, res, info = _run("repeat", seed, gestures)
        det = session.detectors[0]
        assert isinstance(det, ConfidentOnly) and info["unconfident"] == "repeat"
        # every withheld decision ended its trial as lost, and nothing else did
        assert res.aborted_trials == det.n_withheld
        withheld += det.n_withheld
        assert res.selections == len(res.selection_log) > 0
        assert det.carry == 2
    assert withheld > 0  # at SNR 0.7 and 2 repetitions some decisions are not decisive


def test_without_carry_a_weak_user_withheld_every_time_never_selects(gestures):
    """Why the live rule needs ``carry``: this user's ITR-optimal threshold is never
    reached in 2 repetitions, every decision is withheld, and nothing is ever selected."""
    session, res, _ = _run("repeat", 1, gestures, carry=0)
    assert session.detectors[0].threshold > 0.99  # ITR-optimal: "use every repetition"
    assert res.selections == 0 and res.aborted_trials == session.detectors[0].n_withheld
    assert res.aborted_trials > 10
    _, carried, _ = _run("repeat", 1, gestures, carry=2)  # the same user, carried: selects
    assert carried.selections > 0


def test_select_keeps_the_seeds_rule(gestures):
    session, res, info = _run("select", 0, gestures)
    assert not isinstance(session.detectors[0], ConfidentOnly)
    assert info["unconfident"] == "select" and res.aborted_trials == 0


def test_bad_arguments_are_named():
    with pytest.raises(ValidationError) as err:
        build_session(WALKS, unconfident="sometimes")
    assert err.value.argument == "unconfident"
    with pytest.raises(ValidationError) as err:  # settings a replay would not use
        build_session(WALKS, eeg="real", settings={"n_repetitions": 2})
    assert err.value.argument == "settings"
    with pytest.raises(ValidationError) as err:
        ConfidentOnly(object())
    assert err.value.argument == "detector"
