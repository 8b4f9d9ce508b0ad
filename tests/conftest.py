"""Suite-wide: a random registry port offset unless a test module sets its own, so a test never
talks to (or collides with) a bodycast system already running on this host's default ports;
third-party data and the demo person, skipped with a reason when absent (tests/helpers_data.py)."""
import os
import random

import pytest

import helpers_data
from bodycast.makehuman import PersonMissing

# The container end-to-end test (tests/e2e) is CI's second stage (tests/e2e/run.sh), not part
# of the unit suite: it needs a Docker Engine, built images and minutes of wall time.
collect_ignore = [] if os.environ.get("BODYCAST_E2E") == "1" else ["e2e"]

# below the ephemeral range (32768+), above the helpers' fixed offsets in most modules
os.environ.setdefault("BODYCAST_PORT_OFFSET", str(random.Random(os.getpid()).randrange(20000, 26000, 10)))


@pytest.fixture
def shared_data():
    """``shared_data("kinect2-skeleton/recorded_skeleton.json", ...)`` -> the Path (a tuple for
    several names) under ``bodycast.paths.shared_data_dir()``; skips the test, naming the missing
    files and ``BODYCAST_DATA``, when any is absent."""
    return helpers_data.shared_data


# A test that needs the demo person (the synthetic sensor's body, the viewer's demo model, the
# rigger's truth parts) is skipped, not failed, on a checkout where set-up has not fetched it into
# .assets/: bodycast.makehuman raises PersonMissing, whose message says to run scripts/setup.sh.
def _skip_without_person():
    try:
        return (yield)
    except PersonMissing as e:
        pytest.skip(str(e))


@pytest.hookimpl(wrapper=True)
def pytest_runtest_setup(item):
    return (yield from _skip_without_person())


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item):
    return (yield from _skip_without_person())
