"""Test configuration: hypothesis runs derandomized so CI results are reproducible."""

from hypothesis import settings

settings.register_profile("coopnav", derandomize=True, deadline=None)
settings.load_profile("coopnav")
