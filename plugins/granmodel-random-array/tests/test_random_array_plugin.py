"""The plugin's own validation: granmodel.testing.check_boundary on the registered kind."""
from granmodel import registry
from granmodel.testing import check_boundary


def test_registered_and_valid():
    assert "random_array" in registry.boundaries
    report = check_boundary("random_array", examples=10)
    assert report.passed, str(report)
