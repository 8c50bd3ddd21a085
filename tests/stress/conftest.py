"""Keep hypothesis's cache (it stores the constants it collects from the source)
out of the working tree: a temporary directory, removed at the end of the session."""

import shutil
import tempfile

from hypothesis import configuration

_HOME = tempfile.mkdtemp(prefix="elastobif-stress-hypothesis-")
configuration.set_hypothesis_home_dir(_HOME)


def pytest_unconfigure(config):
    shutil.rmtree(_HOME, ignore_errors=True)
