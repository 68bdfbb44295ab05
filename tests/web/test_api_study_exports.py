"""A study's data joins: results rows carry ``session_id``, step exports carry the study's
columns in every format, ``sparc export --study`` writes one study's steps."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pandas as pd

from app.cli import main
from app.config import Settings
from tests.web.conftest import TestClient, add_user, bearer
from tests.web.test_api_studies import STUDY, TLX, run_session

STUDY_COLUMNS = ["study_id", "participant", "study_condition", "position"]


def test_the_results_join_the_step_logs_on_session_id(
    client: TestClient, settings: Settings, tmp_path: Path
) -> None:
    researcher = bearer(add_user(settings, "res", "researcher"))
    sid = client.post("/api/studies", json={**STUDY, "practice_steps": 2}, headers=researcher).json()["id"]
    for name in ("ann", "ben"):
        who = bearer(add_user(settings, name, "trainee"))
        code = client.post(f"/api/studies/{sid}/participants", json={"username": name}, headers=researcher)
        for _ in range(1 + len(STUDY["conditions"])):
            session = client.post(f"/api/studies/{sid}/participants/{code.json()['code']}/next", headers=who)
            run_session(client, who, session.json())
            client.post(f"/api/sessions/{session.json()['id']}/questionnaire", json=TLX, headers=who)
    plain = client.post("/api/sessions", json={}, headers=researcher).json()["id"]
    proposal = client.get(f"/api/sessions/{plain}/proposal", headers=researcher).json()
    body = {"proposal_id": proposal["proposal_id"], "action": None}
    client.post(f"/api/sessions/{plain}/decisions", json=body, headers=researcher)
    results = pd.read_csv(
        io.BytesIO(client.get(f"/api/studies/{sid}/results?format=csv", headers=researcher).content)
    )
    assert len(results) == 6 and results["session_id"].notna().all()

    out = tmp_path / "steps.parquet"
    args = ["export", "--study", sid, "--format", "parquet", "--out", str(out)]
    assert main([*args, "--db", settings.database_url]) == 0
    steps = pd.read_parquet(out)
    assert set(steps["study_id"]) == {sid} and plain not in set(steps["session_id"])
    assert set(steps["position"]) == {0, 1, 2, 3}  # the practice too
    joined = results.merge(steps, on="session_id", suffixes=("", "_step"))
    assert len(joined) == 6 * 4  # every step of every condition's session, 4 steps each
    assert (joined["participant"] == joined["participant_step"]).all()
    assert (joined["condition"] == joined["study_condition"]).all()
    assert (joined["position"] == joined["position_step"]).all()
    interventions = joined.groupby("session_id")["intervened"].sum().to_dict()
    assert results.set_index("session_id")["interventions"].to_dict() == interventions
    codebook = json.loads((tmp_path / "datapackage.json").read_text())
    named = [f["name"] for f in codebook["resources"][0]["schema"]["fields"]]
    assert all(c in named for c in STUDY_COLUMNS)

    session_id = results["session_id"].iloc[0]
    for fmt in ("csv", "jsonl", "parquet"):
        body = client.get(f"/api/sessions/{session_id}/steps?format={fmt}", headers=researcher).content
        frame = {
            "csv": pd.read_csv,
            "jsonl": lambda b: pd.read_json(b, lines=True),
            "parquet": pd.read_parquet,
        }[fmt](io.BytesIO(body))
        assert frame[STUDY_COLUMNS].iloc[0].tolist()[:3] == [
            sid,
            results["participant"].iloc[0],
            results["condition"].iloc[0],
        ]
    outside = pd.read_parquet(
        io.BytesIO(client.get(f"/api/sessions/{plain}/steps?format=parquet", headers=researcher).content)
    )
    assert len(outside) == 1 and outside[STUDY_COLUMNS].isna().all().all()  # empty outside studies


def test_export_study_names_an_unknown_study(
    settings: Settings, client: TestClient, capsys, tmp_path: Path
) -> None:
    out = tmp_path / "x.csv"
    assert main(["export", "--study", "nope", "--out", str(out), "--db", settings.database_url]) == 2
    assert "no study with id 'nope'" in capsys.readouterr().err and not out.exists()
