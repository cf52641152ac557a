"""Shared fixtures of the lmstage tests."""

import pytest

from stagelab.lmstage import load


@pytest.fixture(scope="session")
def no4():
    """[Cho2022] Table 2 platform No.4 (bundled), FO 80 %."""
    return load("cho2022-no4")
