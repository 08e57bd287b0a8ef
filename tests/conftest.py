import pytest

from plant import RobotParams


@pytest.fixture
def params() -> RobotParams:
    return RobotParams()
