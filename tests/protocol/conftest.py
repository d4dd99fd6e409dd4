"""Shared fixtures for the protocol tests (pytest runs with --import-mode=importlib, so helpers
are fixtures rather than importable modules)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from protocol.codec import Codec
from protocol.signing import SigningConfig
from protocol.units import GeoOrigin

KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))


class FakeClock:
    """Signing timestamp source advanced by the test (10 us ticks since 2015)."""

    def __init__(self, ticks: int = 300_000_000_000):
        self.ticks = ticks

    def __call__(self) -> int:
        return self.ticks


@pytest.fixture
def origin() -> GeoOrigin:
    return GeoOrigin(47.397742, 8.545594, 488.0)


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240601)


@pytest.fixture
def key() -> bytes:
    return KEY


@pytest.fixture
def other_key() -> bytes:
    return OTHER_KEY


@pytest.fixture
def signed_codec(clock: FakeClock) -> Callable[..., Codec]:
    """Factory: ``signed_codec(sysid, key=KEY, link_id=0, **SigningConfig kwargs)``."""

    def make(sysid: int, key: bytes = KEY, link_id: int = 0, **kw) -> Codec:
        return Codec(sysid, 1, SigningConfig(key=key, link_id=link_id, timestamp_source=clock, **kw))

    return make
