"""The plugin's own validation: granmodel.testing.check_closure on the registered name."""
from granmodel import registry
from granmodel.testing import check_closure


def test_registered_and_valid():
    assert "isotropic_cs" in registry.closures and "carnahan_starling" in registry.radial_distributions
    report = check_closure("isotropic_cs", examples=10)
    assert report.passed, str(report)
