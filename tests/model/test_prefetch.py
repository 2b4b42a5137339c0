"""fsg.train.prefetch: the trainer's batches made one ahead on a thread are the batches of a plain
loop, bit for bit and with the same random stream after; order, errors and an early stop."""

import threading

import numpy as np
import pytest
import torch
from fsg.train.config import TrainConfig
from fsg.train.prefetch import prefetched
from fsg.train.trainer import batches, input_spec

from .toydata import toy_samples

HEADS = ("quality", "cos2", "sin2", "width", "height")


def test_prefetched_training_batches_equal_the_plain_ones_and_leave_the_same_random_stream():
    samples = toy_samples(6)
    cfg, spec, idx = TrainConfig(batch_size=2), input_spec("fsg"), np.array([4, 0, 5, 2, 1, 3])
    rng_a, rng_b = np.random.default_rng(7), np.random.default_rng(7)
    plain = list(batches(samples, idx, cfg, spec, HEADS, rng_a, 96))
    ahead = list(prefetched(batches(samples, idx, cfg, spec, HEADS, rng_b, 96)))
    assert len(plain) == len(ahead) == 3
    for p, a in zip(plain, ahead):
        assert all(torch.equal(u, v) for u, v in zip(p, a))
    assert rng_a.random() == rng_b.random()  # the augmentation drew the same numbers


def test_the_next_item_is_made_while_the_consumer_holds_this_one():
    started = [threading.Event() for _ in range(3)]

    def items():
        for i in range(3):
            started[i].set()
            yield i

    it = prefetched(items())
    assert next(it) == 0
    assert started[1].wait(5.0)  # made ahead while item 0 is in use
    assert list(it) == [1, 2]


def test_an_error_of_the_producer_is_raised_at_its_place():
    def items():
        yield 1
        yield 2
        raise RuntimeError("bad sample 3")

    got = []
    with pytest.raises(RuntimeError, match="bad sample 3"):
        for x in prefetched(items(), depth=2):
            got.append(x)
    assert got == [1, 2]


def test_a_consumer_that_stops_early_stops_the_producer():
    made = []

    def items():
        for i in range(1000):
            made.append(i)
            yield i

    it = prefetched(items(), depth=1)
    assert next(it) == 0
    it.close()  # the consumer's break
    assert not any(t.name == "fsg-batch-prefetch" for t in threading.enumerate())
    assert len(made) <= 3  # the one in use, one queued, at most one being made
    with pytest.raises(ValueError, match="depth"):
        next(prefetched([1], depth=0))
