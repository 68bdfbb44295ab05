"""Pretrained models: save/load exactly, retrain from stored decisions, sessions that start from one."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np
import pytest

from app.domain import InvalidSpec, SessionSpec
from app.learner import make_learner
from app.sessions.build import build_interaction, resume_interaction, start_session
from app.sessions.model_files import ModelShelf, dumps, inflated_bytes, load_model, save_model
from app.sessions.retrain import train, training_data
from app.store import Store, StoreError
from app.supervisor import ScriptedSupervisor
from tests.sessions.helpers import run_session


def test_save_and_load_round_trip(tmp_path: Path) -> None:
    learner = make_learner("paper", seed=3)
    rng = np.random.default_rng(0)
    for _ in range(50):
        learner.learn(rng.random(3).astype(np.float32), int(rng.integers(3)))
    path = save_model(learner, tmp_path / "models" / "p.pt", metadata={"note": "test"})
    name, config, state, metadata = load_model(path)
    assert name == "paper" and config["hidden"] == 9 and metadata["note"] == "test" and "saved_at" in metadata
    fresh = make_learner("paper", seed=99)
    fresh.load_state_dict(state)
    probe = rng.random((20, 3)).astype(np.float32)
    assert [fresh.propose(x) for x in probe] == [learner.propose(x) for x in probe]


def test_load_model_bad_files(tmp_path: Path) -> None:
    with pytest.raises(StoreError, match="cannot read the model"):
        load_model(tmp_path / "missing.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a model")
    with pytest.raises(StoreError, match="not a SPARC Studio model"):
        load_model(junk)


def _deflated(data: bytes) -> bytes:
    """The same ``torch.save`` archive with its members deflated (zip's own compression)."""
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(data)) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for member in src.infolist():
            dst.writestr(member.filename, src.read(member))
    return out.getvalue()


def test_a_model_is_capped_by_what_it_inflates_to_before_any_tensor_is_made(tmp_path: Path) -> None:
    """Hardening finding 8: a 1 MB upload of deflated zeros held a 1 GiB tensor (2.6 GB at load)."""
    import torch

    learner = make_learner("paper", seed=3)
    path = save_model(learner, tmp_path / "p.pt")
    payload = torch.load(path, weights_only=True)
    payload["state_dict"]["padding"] = torch.zeros(8 * 1024 * 1024)  # 32 MiB of zeros
    bomb = _deflated(dumps(payload))
    cap = 4 * 1024 * 1024
    assert len(bomb) < cap < inflated_bytes(bomb)  # small on disk, big once read
    shelf = ModelShelf(tmp_path / "shelf", max_bytes=cap)
    with pytest.raises(InvalidSpec, match="inflates to"):
        shelf.save("bomb.pt", bomb)
    assert shelf.names() == []  # refused: nothing kept
    (tmp_path / "shelf").mkdir()
    (tmp_path / "shelf" / "bomb.pt").write_bytes(bomb)  # put there by hand: refused at load too
    with pytest.raises(StoreError, match="inflates to"):
        shelf.load("bomb.pt")
    small = _deflated(path.read_bytes())  # a deflated model within the cap still reads
    assert inflated_bytes(small) < cap
    assert shelf.save("small.pt", small) == "small.pt" and shelf.load("small.pt")[0] == "paper"


def test_retrain_learns_the_supervisors_rule(store: Store) -> None:
    for seed in range(2):
        run_session(
            store, SessionSpec(name=f"h{seed}", profile="high", learner="random", seed=seed), 300, live=False
        )
    run_session(
        store, SessionSpec(name="u", learner="random", condition="unsupervised", seed=9), 50, live=False
    )
    data = training_data(store, store.list_sessions())
    assert len(data.sessions) == 2  # the unsupervised session taught nothing
    assert data.states.shape == (600, 3) and data.actions.shape == (600,)
    rule = ScriptedSupervisor(0.6, 0.6)

    def agreement(model: object) -> float:
        return float(np.mean([model.propose(x).action == rule.policy(x) for x in data.states]))  # type: ignore[attr-defined]

    before = agreement(make_learner("paper", seed=0))
    model = train(data, learner="paper", epochs=30, seed=0)
    assert agreement(model) > max(0.8, before)
    assert train(data, learner="paper", epochs=30, seed=0).state_dict().keys() == model.state_dict().keys()
    with pytest.raises(InvalidSpec, match="random learner learns nothing"):
        train(data, learner="random")
    with pytest.raises(InvalidSpec, match="nothing to train on"):
        train(training_data(store, []), learner="paper")
    with pytest.raises(InvalidSpec, match="epochs must be positive"):
        train(data, learner="paper", epochs=0)


def test_session_from_a_pretrained_model_resumes_without_the_file(store: Store, tmp_path: Path) -> None:
    teacher = make_learner("paper", seed=5)
    rng = np.random.default_rng(1)
    sup = ScriptedSupervisor(0.9, 0.9)
    for _ in range(300):
        obs = rng.random(3).astype(np.float32)
        teacher.learn(obs, sup.policy(obs))
    path = save_model(teacher, tmp_path / "teacher.pt")
    spec = SessionSpec(name="pre", profile="low", learner="paper", seed=2, pretrained=str(path))

    reference = build_interaction(spec)
    expected = [reference.step(sup) for _ in range(40)]
    scratch = build_interaction(SessionSpec(name="s", profile="low", learner="paper", seed=2))
    assert scratch.propose() != build_interaction(spec).propose()

    info, live = start_session(store, spec)
    assert store.checkpoints(info.id) == [0]
    store.append_steps(info.id, [live.step(sup) for _ in range(15)])
    path.unlink()  # the model file is gone: the session keeps its own copy
    resumed = resume_interaction(store, info.id)
    store.append_steps(info.id, [resumed.step(sup) for _ in range(25)])
    assert store.steps(info.id) == expected


def test_pretrained_model_of_another_learner_is_refused(tmp_path: Path) -> None:
    path = save_model(make_learner("paper", seed=1), tmp_path / "p.pt")
    spec = SessionSpec(name="x", learner="random", pretrained=str(path))
    with pytest.raises(InvalidSpec, match="is a paper learner"):
        build_interaction(spec)


def test_a_retrained_sparc_model_is_saved_marked_as_prior_and_sessions_from_it_resume(
    store: Store, tmp_path: Path
) -> None:
    run_session(store, SessionSpec(name="h", profile="high", learner="random", seed=0), 150, live=False)
    data = training_data(store, store.list_sessions())
    model = train(data, learner="sparc", seed=0)
    assert model.prior_decisions == len(data.actions) == 150
    path = save_model(model, tmp_path / "sparc.pt")
    spec = SessionSpec(name="pre", profile="low", learner="sparc", seed=2, pretrained=str(path))
    assert build_interaction(spec).learner.prior_decisions == 150  # type: ignore[attr-defined]

    sup = ScriptedSupervisor(0.9, 0.9)
    reference = build_interaction(spec)
    expected = [reference.step(sup) for _ in range(30)]
    info, live = start_session(store, spec)
    store.append_steps(info.id, [live.step(sup) for _ in range(12)])
    resumed = resume_interaction(store, info.id)
    assert resumed.learner.prior_decisions == 150  # type: ignore[attr-defined]
    store.append_steps(info.id, [resumed.step(sup) for _ in range(18)])
    assert store.steps(info.id) == expected
    # The paper learner keeps no replay: nothing to mark, retrain returns it as trained.
    assert not hasattr(train(data, learner="paper", seed=0), "as_prior")
