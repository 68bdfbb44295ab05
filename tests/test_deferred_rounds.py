"""Deferred regular rounds (issue 15): what the next proposal needs runs at once, the rest after it,
in an order that is a pure function of the log (resume and checkpoints stay bit-exact)."""

from __future__ import annotations

import random

import pytest
import torch

from app.domain import Decision
from app.engine import Interaction, StepRecord
from app.engine import run as run_steps
from app.learner import make_learner
from app.learner.base import as_input
from app.learner.linear import tree_led
from app.learner.sparc import SparcLearner
from app.sim import ChildEnv
from app.supervisor import ImperfectSupervisor, ScriptedSupervisor
from bench.young import InsideDecision


def interaction(seed: int = 3, *, defer: bool = True) -> Interaction:
    inter = Interaction(ChildEnv("low"), make_learner("sparc", seed=seed), defer_rounds=defer)
    inter.reset(seed=seed)
    return inter


def same_learner(a: Interaction, b: Interaction) -> bool:
    sa, sb = a.learner.state_dict(), b.learner.state_dict()
    return (
        torch.equal(sa["params"], sb["params"])
        and torch.equal(sa["adam"]["m"], sb["adam"]["m"])
        and sa["adam"]["step"] == sb["adam"]["step"]
        and torch.equal(sa["generator"], sb["generator"])
    )


def supervised(inter: Interaction, steps: int, *, settle_p: float, seed: int = 0) -> list[StepRecord]:
    """Steps with a fallible supervisor; after each, the next proposal, then (sometimes) the owed round."""
    sup = ImperfectSupervisor(ScriptedSupervisor(0.9, 0.9), wrong_p=0.1, miss_p=0.1, seed=seed)
    chance = random.Random(seed)
    records = []
    for _ in range(steps):
        records.append(inter.step(sup))
        inter.propose()
        if chance.random() < settle_p:
            inter.settle()
    return records


def test_the_order_of_updates_does_not_depend_on_when_the_owed_round_runs() -> None:
    early, late = interaction(), interaction()
    records = supervised(early, 120, settle_p=1.0)  # always right after the response
    again = supervised(late, 120, settle_p=0.0)  # never: each next decision runs it first
    assert records == again
    early.settle(), late.settle()
    assert same_learner(early, late)


def test_replaying_the_log_gives_the_same_learner_bit_for_bit() -> None:
    live = interaction()
    records = supervised(live, 150, settle_p=0.5, seed=4)
    nxt = live.propose()
    resumed = interaction()
    for record in records:
        resumed.replay(record)
    assert resumed.propose() == nxt
    assert resumed.owed == live.owed
    live.settle(), resumed.settle()
    assert same_learner(live, resumed)


def test_a_checkpoint_keeps_the_owed_round() -> None:
    a = interaction()
    supervised(a, 40, settle_p=0.0)
    sup = ScriptedSupervisor(0.9, 0.9)
    a.step(sup)
    while not a.owed:  # a decision that owes its regular round (snapshots are taken between steps)
        a.step(sup)
    saved = a.snapshot()
    b = interaction(seed=99)
    b.restore(saved)
    assert b.owed == a.owed
    assert supervised(b, 30, settle_p=0.3) == supervised(a, 30, settle_p=0.3)
    a.settle(), b.settle()
    assert same_learner(a, b)


def _overridden(inter: Interaction) -> None:
    proposal = inter.propose()
    inter.decide(Decision((proposal.action + 1) % 3))  # an override: a surprise


def test_surprise_updates_wait_while_the_tree_makes_the_next_proposal() -> None:
    inter = interaction()
    supervised(inter, 20, settle_p=1.0)
    learner = inter.learner
    assert tree_led(learner, as_input(inter.observation)) is not None  # young: the tree proposes
    before = learner.updates  # type: ignore[attr-defined]
    _overridden(inter)
    surprise = learner.config.surprise_updates  # type: ignore[attr-defined]
    assert learner.updates == before  # type: ignore[attr-defined]
    owed = inter.owed
    assert owed - surprise in (0, learner.config.updates_per_step)  # type: ignore[attr-defined]
    assert tree_led(learner, as_input(inter.observation)) is not None  # still the tree's turn
    inter.propose()  # the tree's: the networks' updates still wait
    assert learner.updates == before  # type: ignore[attr-defined]
    assert inter.settle() == owed
    assert learner.updates == before + owed  # type: ignore[attr-defined]
    assert inter.settle() == 0


def test_surprise_updates_run_before_a_proposal_of_the_networks() -> None:
    inter = Interaction(ChildEnv("low"), make_learner("sparc", seed=3, tree_decisions=0), defer_rounds=True)
    inter.reset(seed=3)
    supervised(inter, 20, settle_p=1.0)
    learner = inter.learner
    before = learner.updates  # type: ignore[attr-defined]
    _overridden(inter)
    surprise = learner.config.surprise_updates  # type: ignore[attr-defined]
    owed = inter.owed
    inter.propose()  # the networks make it (with the linear path): the surprise updates first
    assert learner.updates == before + surprise  # type: ignore[attr-defined]
    assert inter.owed == owed - surprise
    assert inter.settle() == owed - surprise
    assert learner.updates == before + owed  # type: ignore[attr-defined]


def _pretrained(learner: SparcLearner) -> SparcLearner:
    """``learner`` after 150 decisions of another child, as ``sparc retrain`` leaves it."""
    run_steps(ChildEnv("high"), learner, ScriptedSupervisor(0.9, 0.9), 150, seed=8)
    learner.as_prior()
    return learner


@pytest.mark.parametrize(
    ("profile", "pretrained"), [("low", False), ("high", False), ("asymmetric", False), ("low", True)]
)
def test_waiting_surprise_updates_change_nothing_bit_for_bit(profile: str, pretrained: bool) -> None:
    def run(learner: SparcLearner) -> tuple[list[StepRecord], Interaction, int]:
        if pretrained:
            learner = _pretrained(learner)
        inter = Interaction(ChildEnv(profile), learner, defer_rounds=True)
        inter.reset(seed=5)
        sup = ImperfectSupervisor(ScriptedSupervisor(0.9, 0.9), wrong_p=0.1, miss_p=0.1, seed=5)
        chance = random.Random(5)
        records, waited = [], 0
        for _ in range(300):
            records.append(inter.step(sup))
            inter.propose()
            waited += learner.surprise_owed > 0
            if chance.random() < 0.5:
                inter.settle()
        inter.settle()
        return records, inter, waited

    lazy, lazy_inter, waited = run(make_learner("sparc", seed=5))  # type: ignore[arg-type]
    inside, inside_inter, _ = run(InsideDecision(seed=5))
    assert waited > 5  # the tree led often enough for the comparison to mean something
    assert lazy == inside
    assert same_learner(lazy_inter, inside_inter)
    assert lazy_inter.learner.surprises == inside_inter.learner.surprises  # type: ignore[attr-defined]


def test_a_learner_saved_with_updates_waiting_runs_them_first() -> None:
    a = interaction()
    supervised(a, 20, settle_p=1.0)
    _overridden(a)
    assert a.learner.surprise_owed  # type: ignore[attr-defined]
    before = a.learner.updates  # type: ignore[attr-defined]
    b = interaction(seed=99)
    b.learner.load_state_dict(a.learner.state_dict())
    assert a.learner.surprise_owed == 0 == b.learner.surprise_owed  # type: ignore[attr-defined]
    assert a.learner.updates == before + a.learner.config.surprise_updates  # type: ignore[attr-defined]
    assert same_learner(a, b)


def test_inline_rounds_are_the_learners_own_learn() -> None:
    # A session stored before issue 15 (deferred_rounds false) learns exactly as engine.run does.
    inline = interaction(defer=False)
    supervised(inline, 60, settle_p=1.0)
    assert inline.owed == 0 and not inline.defers
    # ...and a learner without the capability is never deferred.
    plain = Interaction(ChildEnv("low"), make_learner("paper", seed=1), defer_rounds=True)
    assert not plain.defers
