"""Fixtures of the executor tests: real PyBullet worlds, real Zenoh peers on loopback (free ports,
multicast scouting off, no router), an in-process worker and a client connected to it."""

from __future__ import annotations

import os

import pytest

from .helpers import Cell

os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.fixture
def cell(tmp_path):
    c = Cell(tmp_path)
    yield c
    c.close()


@pytest.fixture
def sigma_cell(tmp_path):
    """A cell whose hand follows the height's sigma (sigma_k 2; the default 0 ignores it)."""
    c = Cell(tmp_path, sigma_k=2.0)
    yield c
    c.close()
