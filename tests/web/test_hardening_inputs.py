"""What the schema offers works, and no string makes a 500 (issue 31's findings 9 and 11)."""

from __future__ import annotations

from typing import Any

from tests.web.conftest import TestClient


def offered_learners(client: TestClient) -> list[str]:
    """The learners the OpenAPI schema offers for a new session."""
    schema = client.get("/openapi.json").json()
    field = schema["components"]["schemas"]["SessionCreate"]["properties"]["learner"]
    ref = field["$ref"].rsplit("/", 1)[1]
    names: list[str] = schema["components"]["schemas"][ref]["enum"]
    return names


def test_every_learner_the_schema_offers_starts_a_session_and_learns(client: TestClient) -> None:
    """Finding 9: ``knn``, ``logreg`` and ``gp`` were offered and needed scikit-learn, not installed."""
    learners = offered_learners(client)
    assert {"sparc", "paper", "random", "knn", "logreg", "gp"} <= set(learners)
    for learner in learners:
        made = client.post("/api/sessions", json={"learner": learner, "seed": 1, "countdown_s": None})
        assert made.status_code == 201, (learner, made.text)
        session: dict[str, Any] = made.json()
        decided = client.post(
            f"/api/sessions/{session['id']}/decisions",
            json={"proposal_id": session["pending_proposal_id"], "action": "waving"},
        )
        assert decided.status_code == 200, (learner, decided.text)
        assert decided.json()["step"] == 0 and decided.json()["next_proposal"] is not None
        assert client.post(f"/api/sessions/{session['id']}/end").status_code == 200
