import copy
import os
from importlib.resources import files
from pathlib import Path

import pytest
from hypothesis import settings

from granmodel.parameters.problem import load_mapping

settings.register_profile("default", max_examples=20, deadline=None)
settings.register_profile("deep", max_examples=300, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

FIG51 = load_mapping(Path(str(files("granmodel") / "data" / "default.yaml")))  # the Fig 5.1/5.2 case


@pytest.fixture
def fig51():
    """Config dict of the Fig 5.1/5.2 cases (θ to be set by the test)."""
    return copy.deepcopy(FIG51)
