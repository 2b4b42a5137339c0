"""Make the next training batch on a background thread while the network computes the current one.

Batch making (augmentation, label painting, normalisation: numpy and OpenCV, which release the GIL)
takes about a fifth of an FSG step on a 2-core CPU, where torch leaves part of the second core idle.
Measured on a 2-core AMD EPYC (one epoch over 270 samples, 3 runs each, paired): the training loop's
median 54 s against 68 s without, a noisy machine (paired ratios 0.72-1.27); the process's peak
memory about 400 MiB higher (the thread's own malloc arena).
The producer thread is the only consumer of the wrapped iterator, so it draws its random numbers
in the same order as a plain loop: the batches, and so the trained weights, are the same.
"""
from __future__ import annotations

import queue
import threading
from collections.abc import Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")

_END = object()


def prefetched(items: Iterable[T], depth: int = 1) -> Iterator[T]:
    """The items of `items` in order, up to `depth` of them made ahead on one thread. An exception of
    the producer is raised here at its place in the sequence; a consumer that stops early (break,
    exception, garbage collection) stops the producer after at most the item it is making."""
    if depth < 1:
        raise ValueError(f"depth must be >= 1, got {depth}")
    q: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def put(x) -> bool:
        while not stop.is_set():
            try:
                q.put(x, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def produce() -> None:
        try:
            for x in items:
                if not put((x, None)):
                    return
        except BaseException as e:  # handed to the consumer, raised there
            put((_END, e))
            return
        put((_END, None))

    t = threading.Thread(target=produce, name="fsg-batch-prefetch", daemon=True)
    t.start()
    try:
        while True:
            x, err = q.get()
            if x is _END:
                if err is not None:
                    raise err
                return
            yield x
    finally:
        stop.set()
        t.join()
