"""Building learners by name, with config overrides."""

from __future__ import annotations

import pytest

from app.learner import DEFAULT_LEARNER, LEARNERS, Learner, make_learner


@pytest.mark.parametrize("name", LEARNERS)
def test_every_learner_follows_the_protocol(name: str) -> None:
    learner = make_learner(name, seed=0)
    assert isinstance(learner, Learner)
    assert learner.name == name


def test_the_default_is_sparc() -> None:
    assert DEFAULT_LEARNER == "sparc"
    assert make_learner().name == "sparc"


def test_config_overrides_reach_the_dataclass() -> None:
    learner = make_learner("paper", seed=0, hidden=5, learning_rate=0.1)
    assert learner.config.hidden == 5 and learner.config.learning_rate == 0.1  # type: ignore[attr-defined]


def test_an_unknown_learner_names_the_known_ones() -> None:
    with pytest.raises(ValueError, match="unknown learner 'nope': expected one of sparc, paper, random"):
        make_learner("nope")


@pytest.mark.parametrize("name", ["paper", "sparc"])
def test_an_unknown_config_key_names_the_known_ones(name: str) -> None:
    with pytest.raises(ValueError, match=rf"unknown config for the {name} learner: colour; expected some of"):
        make_learner(name, colour="blue")


def test_the_random_learner_takes_no_config() -> None:
    with pytest.raises(ValueError, match="takes no config"):
        make_learner("random", hidden=3)


def test_a_bad_config_value_is_a_value_error() -> None:
    with pytest.raises(ValueError, match="learning_rate"):
        make_learner("paper", learning_rate=0)
