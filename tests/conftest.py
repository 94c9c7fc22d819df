import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parent.parent


@pytest.fixture(autouse=True, scope="session")
def _private_generate_cache(tmp_path_factory):
    """No test reads or writes the user's cache of `anglestate generate` (derive/cache.py):
    the session, and the commands it starts, use a folder of their own."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("ANGLESTATE_CACHE_DIR", str(tmp_path_factory.mktemp("anglestate-cache")))
        yield


@pytest.fixture
def repo():
    return REPO
