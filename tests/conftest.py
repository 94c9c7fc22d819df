import os
import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parent.parent


@pytest.fixture(autouse=True, scope="session")
def _private_generate_cache(tmp_path_factory):
    """No test reads or writes the user's cache of `anglestate generate` (derive/cache.py):
    the session, and the commands it starts, use a folder of their own, or the one named by
    ANGLESTATE_TEST_CACHE_DIR (.ci/mutation sets it, so that the test session of every
    mutant reuses one build of the C filters instead of compiling its own)."""
    folder = os.environ.get("ANGLESTATE_TEST_CACHE_DIR") or str(tmp_path_factory.mktemp("anglestate-cache"))
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("ANGLESTATE_CACHE_DIR", folder)
        yield


@pytest.fixture
def repo():
    return REPO
