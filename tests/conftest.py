import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if (
    str(ROOT) not in sys.path
):  # derivations/ is not installed; the tests import it from the checkout
    sys.path.insert(0, str(ROOT))


@pytest.fixture(scope="session", autouse=True)
def _cache_dir(tmp_path_factory):
    """Compile into a per-session cache unless the caller chose one."""
    if "CASVOICE_CACHE" not in os.environ:
        os.environ["CASVOICE_CACHE"] = str(tmp_path_factory.mktemp("casvoice-cache"))
    yield
