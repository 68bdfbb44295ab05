from __future__ import annotations

import pytest

from app.live.clock import FakeClock, SystemClock


def test_fake_clock_moves_only_forward_and_tells_listeners() -> None:
    clock = FakeClock(100.0)
    heard: list[float] = []
    clock.subscribe(lambda: heard.append(clock.now()))
    assert clock.advance(2.5) == 102.5 and heard == [102.5]
    with pytest.raises(ValueError):
        clock.advance(-1)


def test_system_clock_is_epoch_seconds() -> None:
    assert SystemClock().now() > 1.7e9
