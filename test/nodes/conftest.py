"""Fixture of the node tests: a probe node on the test's own domain (see nodeprobe.py)."""
import pytest


@pytest.fixture
def probe(ros_context):
    from nodeprobe import Probe
    p = Probe(ros_context)
    yield p
    p.close()
