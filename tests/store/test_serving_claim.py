"""Which servers serve a SQLite file: one without leases alone, or any number with leases."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.store import StoreError, open_database


def test_one_server_without_leases_holds_the_file_alone(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'sparc.db'}"
    first, second = open_database(url), open_database(url)
    claim = first.claim_serving(shared=False)
    assert claim is not None and claim.held
    with pytest.raises(StoreError, match="another server already serves .*SPARC_LEASE_S"):
        second.claim_serving(shared=False)
    with pytest.raises(StoreError, match="without leases"):
        second.claim_serving(shared=True)  # a server with leases beside one without
    claim.release()
    again = second.claim_serving(shared=False)  # free once the first let go
    assert again is not None and again.held
    again.release()


def test_servers_with_leases_share_it_and_keep_one_without_out(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'sparc.db'}"
    a, b, c = (open_database(url) for _ in range(3))
    claims = [a.claim_serving(shared=True), b.claim_serving(shared=True)]
    assert all(claim is not None and claim.held for claim in claims)
    with pytest.raises(StoreError, match="another server already serves"):
        c.claim_serving(shared=False)
    for claim in claims:
        assert claim is not None
        claim.release()


def test_postgresql_needs_no_claim() -> None:
    # Only a SQLite file has files to claim; leases alone share another database.
    assert open_database("postgresql+psycopg://localhost/test").claim_serving(shared=False) is None
