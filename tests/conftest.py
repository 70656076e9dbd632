import os

import pytest

# Every test runs on one thread: deterministic and within CI's two cores.
os.environ.setdefault("NUMBA_NUM_THREADS", "1")


def pytest_configure(config):
    # `import mps` checks the Numba cache's stamp (mps/_jit_cache.py) and clears a stale
    # cache. Done here, once, in the process that starts the run: with `-n 2`
    # (pytest-xdist) the two workers then find the stamp current and never clear the
    # files the other is writing.
    import mps  # noqa: F401


def _uses_a_module_fixture(item):
    defs = getattr(getattr(item, "_fixtureinfo", None), "name2fixturedefs", {})
    return any(d[-1].scope in ("module", "package") for d in defs.values() if d)


def pytest_collection_modifyitems(config, items):
    # With `-n 2 --dist loadgroup`: the tests that share a module-scoped fixture (the quick
    # study of test_workflow.py, ~2 min) stay on one worker, so it is made once. Tests with
    # their own xdist_group (the ones compiling the same kernels) keep it.
    for item in items:
        if item.get_closest_marker("xdist_group") is None and _uses_a_module_fixture(item):
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))


@pytest.fixture(scope="session")
def tmp_results(tmp_path_factory):
    return tmp_path_factory.mktemp("results")
