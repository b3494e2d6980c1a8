import os
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
os.environ.setdefault("PYTHONPATH", str(ROOT))


# Tests that start worker processes are retried twice on failure: about one full-suite run in
# three, one worker of a multi-process run never announced itself before the start timeout
# (zenoh liveliness; not reproduced in isolation, root cause not found; see the issue notes).
# A test that fails three times in a row still fails.
MULTIPROCESS_FILES = {"test_hosts.py", "test_sil_replay.py"}
MULTIPROCESS_WORDS = ("multi", "killed", "sigint", "dispatch", "realtime_multi", "bit_identical")


def pytest_collection_modifyitems(config, items):
    import pytest
    for item in items:
        name = item.nodeid.lower()
        if item.fspath.basename in MULTIPROCESS_FILES or any(w in name for w in MULTIPROCESS_WORDS):
            item.add_marker(pytest.mark.flaky(reruns=2))
