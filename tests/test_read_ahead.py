"""The servicer's read-ahead of a robot stream: every message in order, then the stream's end or error."""

import asyncio

import pytest

from digitact.service.api.servicer import read_ahead


async def _stream(n: int, error: BaseException | None = None, pause: float = 0.0):
    for k in range(n):
        if pause:
            await asyncio.sleep(pause)
        yield k
    if error is not None:
        raise error


async def _take(stream, limit: int = 3, slow: float = 0.0) -> list:
    out = []
    async for item in read_ahead(stream, limit):
        out.append(item)
        if slow:
            await asyncio.sleep(slow)
    return out


def test_every_message_comes_in_order_however_fast_either_side_is():
    assert asyncio.run(_take(_stream(50))) == list(range(50))
    assert asyncio.run(_take(_stream(10), slow=0.002)) == list(range(10))  # the reader waits at the limit
    assert asyncio.run(_take(_stream(10, pause=0.001))) == list(range(10))


def test_the_reader_keeps_no_more_than_its_limit_ahead():
    read = []

    async def counted():
        for k in range(20):
            read.append(k)
            yield k

    async def main():
        stream = read_ahead(counted(), 3)
        first = await stream.__anext__()
        await asyncio.sleep(0.01)  # the reader runs meanwhile, up to the limit
        ahead = len(read) - 1
        await stream.aclose()
        return first, ahead

    first, ahead = asyncio.run(main())
    assert first == 0 and 1 <= ahead <= 4


def test_the_streams_error_comes_after_the_messages_read_before_it():
    got = []

    async def main():
        async for item in read_ahead(_stream(5, ValueError("bad frame")), 2):
            got.append(item)

    with pytest.raises(ValueError, match="bad frame"):
        asyncio.run(main())
    assert got == list(range(5))


def test_a_cancelled_stream_ends_the_reader_as_a_cancel_not_a_hang():
    async def main():
        return await asyncio.wait_for(_take(_stream(3, asyncio.CancelledError())), 2.0)

    with pytest.raises(asyncio.CancelledError):
        asyncio.run(main())


def test_closing_early_stops_the_reader():
    async def main():
        stream = read_ahead(_stream(1000, pause=0.0005), 4)
        assert await stream.__anext__() == 0
        await stream.aclose()
        await asyncio.sleep(0.01)
        return [task for task in asyncio.all_tasks() if task is not asyncio.current_task()]

    assert asyncio.run(main()) == []
