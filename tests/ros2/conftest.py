from __future__ import annotations

import os
import random
import socket
import time
from collections.abc import Iterator

import pytest

#: the DDS domains tests draw from (ROS 2's range is 0..232; the low ones are left to a user's own nodes)
DOMAINS = range(100, 211)


@pytest.fixture
def domain(monkeypatch: pytest.MonkeyPatch) -> Iterator[dict[str, str]]:
    """A DDS domain of this test's own, held for the test's length by a Unix socket bound to an abstract name (no
    file: the kernel frees it when the test ends or its process dies): no other test, in this run or in another run
    on the same machine (a second checkout's `make test`), draws it meanwhile; two tests on one domain would hear
    each other's maps, goals and commands."""
    rng = random.Random(os.getpid() + time.monotonic_ns())
    order = rng.sample(list(DOMAINS), len(DOMAINS))
    for _ in range(600):
        for d in order:
            lock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            try:
                lock.bind(f"\0hybridnav-test-dds-domain-{d}")
            except OSError:
                lock.close()
                continue
            try:
                monkeypatch.setenv("ROS_DOMAIN_ID", str(d))
                yield {**os.environ, "ROS_DOMAIN_ID": str(d)}
            finally:
                lock.close()
            return
        time.sleep(0.5)
    raise RuntimeError(f"every DDS domain in {DOMAINS} is held by other tests")
