"""The countdown policies and the settings they read, checked where a spec is made."""

from __future__ import annotations

import pytest

from app.domain import (
    COUNTDOWN_MAX_S,
    COUNTDOWN_MIN_S,
    CountdownPolicy,
    GuardSettings,
    InvalidSpec,
    SessionSpec,
)
from app.sessions.countdown import scaled_window, window_for
from app.sessions.spec import new_spec


def scaled(**kw: object) -> SessionSpec:
    values: dict[str, object] = {
        "name": "s",
        "countdown_policy": "scaled",
        "countdown_min_s": 2.0,
        "countdown_max_s": 12.0,
    }
    values.update(kw)
    return SessionSpec(**values).validate()  # type: ignore[arg-type]


def test_fixed_is_todays_behaviour_whatever_the_confidence() -> None:
    spec = SessionSpec(name="f").validate()
    assert spec.countdown_policy is CountdownPolicy.FIXED and spec.confirm_below == 0.0
    assert [window_for(spec, c) for c in (0.0, 0.3, 1.0)] == [3.0, 3.0, 3.0]
    assert window_for(SessionSpec(name="f", countdown_s=None), 0.9) is None


def test_scaled_grows_linearly_as_the_confidence_falls() -> None:
    spec = scaled()
    assert window_for(spec, 1.0) == pytest.approx(2.0)
    assert window_for(spec, 0.0) == pytest.approx(12.0)
    assert window_for(spec, 0.75) == pytest.approx(4.5)
    windows = [window_for(spec, c / 10) for c in range(11)]
    assert windows == sorted(windows, reverse=True)
    assert window_for(scaled(countdown_s=None), 0.5) is None  # no countdown: every proposal waits


def test_below_confirm_below_a_proposal_waits_with_either_policy() -> None:
    for spec in (scaled(confirm_below=0.3), SessionSpec(name="f", confirm_below=0.3)):
        assert window_for(spec, 0.29) is None
        assert window_for(spec, 0.3) is not None


def test_other_shapes_for_the_benchmarks() -> None:
    assert scaled_window(0.5, 2.0, 12.0, 2.0) == pytest.approx(4.5)
    assert scaled_window(0.5, 2.0, 12.0, 0.5) == pytest.approx(2.0 + 10 * 0.5**0.5)
    assert scaled_window(1.7, 2.0, 12.0) == 2.0 and scaled_window(-1, 2.0, 12.0) == 12.0


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"countdown_min_s": 0.1}, "countdown_min_s must be greater than or equal to 0.5, got 0.1"),
        ({"countdown_max_s": 61}, "countdown_max_s must be less than or equal to 60, got 61"),
        ({"countdown_max_s": float("nan")}, "countdown_max_s must be a finite number, got nan"),
        (
            {"countdown_min_s": 9.0, "countdown_max_s": 4.0},
            r"countdown_min_s \(9.0\) must not be more than countdown_max_s \(4.0\)",
        ),
        ({"confirm_below": 1.5}, "confirm_below must be less than or equal to 1, got 1.5"),
        ({"confirm_below": True}, "confirm_below must be a valid number, got True"),
        (
            {"countdown_policy": "adaptive"},
            "unknown countdown policy 'adaptive': expected one of fixed, scaled",
        ),
    ],
)
def test_bad_policy_settings_are_refused_with_their_name(overrides: dict[str, object], message: str) -> None:
    with pytest.raises(InvalidSpec, match=message):
        scaled(**overrides)


@pytest.mark.parametrize(
    ("guard", "message"),
    [
        ({"windwo": 20}, "unknown guard setting windwo: expected some of window"),
        ({"window": 0}, "guard.window must be greater than or equal to 1, got 0"),
        (
            {"pause_after_timeouts": -1},
            "guard.pause_after_timeouts must be greater than or equal to 0, got -1",
        ),
        ({"pause_after_timeouts": 2.5}, "guard.pause_after_timeouts must be a valid integer, got 2.5"),
        ({"rubber_stamp_ms": -5}, "guard.rubber_stamp_ms must be greater than or equal to 0, got -5"),
        ({"ask_above_refusal": 2}, "guard.ask_above_refusal must be less than or equal to 1, got 2"),
        ("loud", "guard must be a dict of settings, got str"),
    ],
)
def test_bad_guard_settings_are_refused_with_their_name(guard: object, message: str) -> None:
    with pytest.raises(InvalidSpec, match=message):
        SessionSpec(name="g", guard=guard).validate()  # type: ignore[arg-type]


def test_guard_overrides_keep_the_other_defaults() -> None:
    spec = SessionSpec(name="g", guard={"pause_after_timeouts": 0})  # type: ignore[arg-type]
    assert spec.guard == GuardSettings(pause_after_timeouts=0)
    assert spec.as_dict()["guard"] == {**GuardSettings().as_dict(), "pause_after_timeouts": 0}


def test_new_spec_takes_the_policy() -> None:
    spec = new_spec(
        name="n",
        countdown_policy="scaled",
        countdown_min_s=1.0,
        countdown_max_s=COUNTDOWN_MAX_S,
        confirm_below=0.1,
    )
    assert (spec.countdown_policy, spec.countdown_min_s, spec.countdown_max_s, spec.confirm_below) == (
        CountdownPolicy.SCALED,
        1.0,
        COUNTDOWN_MAX_S,
        0.1,
    )
    with pytest.raises(InvalidSpec, match="countdown_min_s"):
        new_spec(countdown_min_s=COUNTDOWN_MIN_S / 2)
