import copy
import os

import pytest
from hypothesis import settings

settings.register_profile("default", max_examples=20, deadline=None)
settings.register_profile("deep", max_examples=300, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

FIG51 = {
    "closure": "isotropic",
    "particles": {"restitution": 0.9},
    "bed": {"mass_holdup": 5},
    "boundary": {"kind": "square", "spacing_t": 0.22, "spacing_alpha": 0.22, "angle_deg": 90,
                 "size_ratio": 1, "restitution": 0.9},
    "vibration": {"energy": 4, "theta_deg": 54.74, "phi_deg": 0, "phase_nt_deg": 90, "phase_ntau_deg": 90},
}


@pytest.fixture
def fig51():
    """Config dict of the Fig 5.1/5.2 cases (θ to be set by the test)."""
    return copy.deepcopy(FIG51)
