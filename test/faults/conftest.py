"""Fixtures of the fault tests: the node tests' probe (test/nodes/nodeprobe.py), reused."""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "nodes"))


@pytest.fixture
def probe(ros_context):
    from nodeprobe import Probe
    p = Probe(ros_context)
    yield p
    p.close()
