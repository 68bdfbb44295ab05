"""The broker: thread-safe publishing, per-subscriber queues, closing."""

from __future__ import annotations

import asyncio
import threading

from app.live.broker import CLOSED, MAX_BACKLOG, Broker, Event


def test_publish_from_a_thread_reaches_every_subscriber() -> None:
    broker = Broker()

    async def main() -> list[int]:
        a, b = broker.subscribe("s"), broker.subscribe("s")
        other = broker.subscribe("t")
        t = threading.Thread(target=lambda: [broker.publish(Event("s", i, "step", i)) for i in (1, 2)])
        t.start()
        t.join()
        got = [(await a.get()).seq, (await a.get()).seq, (await b.get()).seq]
        assert other.queue.empty()
        a.close()
        assert broker.subscribers("s") == 1
        return got

    assert asyncio.run(main()) == [1, 2, 1]


def test_close_ends_every_stream() -> None:
    broker = Broker()

    async def main() -> None:
        sub = broker.subscribe("s")
        broker.close()
        assert await sub.get() is CLOSED
        late = broker.subscribe("s")
        assert await late.get() is CLOSED

    asyncio.run(main())


def test_a_slow_consumer_is_dropped() -> None:
    broker = Broker()

    async def main() -> None:
        sub = broker.subscribe("s")
        for i in range(MAX_BACKLOG + 5):
            broker.publish(Event("s", i, "step", i))
        await asyncio.sleep(0)
        await asyncio.sleep(0)
        assert sub.closed
        assert sub.queue.qsize() == MAX_BACKLOG + 1

    asyncio.run(main())
