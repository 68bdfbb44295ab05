"""bench.live on tiny sizes: the rule, the in-process baseline, and a short load on a real server."""

from __future__ import annotations

import pytest

from bench.live import Server, baseline, rule, run_closed, run_paced

CHILD = {"motivation_threshold": 0.6, "engagement_threshold": 0.9}


def test_rule_is_the_papers() -> None:
    assert rule({"motivation": 0.5, "engagement": 0.1, "performance": 0}, CHILD) == "encouragement"
    assert rule({"motivation": 0.6, "engagement": 0.8, "performance": 0}, CHILD) == "waving"
    assert rule({"motivation": 0.7, "engagement": 0.9, "performance": 0}, CHILD) == "proposition"


def test_baseline_commits_every_decision(tmp_path) -> None:
    b = baseline("paper", 8, tmp_path)
    assert b.decisions == 8
    assert b.latency.n == 8
    assert b.rate > 0 and b.rate_two_commits > 0


@pytest.mark.slow
def test_paced_and_closed_loop_on_a_real_server(tmp_path) -> None:
    with Server(tmp_path) as server:
        rss_start = server.rss_kib()
        paced = run_paced(server, 2, 5.0, 1.0, "paper", sample=1, seed=0)
        assert paced.trace.errors == 0
        assert paced.trace.decisions >= 4
        assert paced.sse.n >= 1  # the followed session's next proposals arrived by SSE
        assert paced.rtt.median > 0
        closed = run_closed(server, "random", 1, 0.5, seed=1)
        assert closed.errors == 0 and closed.decisions > 0
        assert server.rss_kib() > 0 and rss_start > 0
    assert server.proc is not None and server.proc.poll() is not None  # stopped
