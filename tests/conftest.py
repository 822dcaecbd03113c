import os

import pytest


def pytest_collection_modifyitems(config, items):
    if os.environ.get("WCR_SLOW") == "1":
        return
    skip = pytest.mark.skip(reason="slow: set WCR_SLOW=1")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
