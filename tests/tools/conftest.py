"""Settings of the tools tests.

Several of them start vehicle and tracker processes that run on the wall clock. Each such child
readies its compiled (numba) kernels before it reports its port (:mod:`gcs.kernel_warmup`,
``VehicleSim``), which takes a few tenths of a second from numba's on-disk cache but tens of
seconds on a cold cache (a fresh clone, or a kernel's source just edited): longer than some of
these runs. So the session fills the cache once, here, before any child starts.
"""

import socket

import pytest

from tools.lockstep import LockstepRun
from mission.scenario import load_scenario


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels() -> None:
    """Build one lockstep run: its vehicles and trackers ready every kernel as they are built."""
    LockstepRun(load_scenario(), 1, "cooperative")


@pytest.fixture
def bound_udp_port():
    """A UDP port on 127.0.0.1 that the test holds bound: nobody else can bind it, and datagrams
    sent to it just arrive (nobody reads them)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    yield sock.getsockname()[1]
    sock.close()
