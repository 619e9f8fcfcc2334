import os
import sys

from hypothesis import settings

# Tests import the per-minute reference as a plain module.
sys.path.insert(0, os.path.dirname(__file__))

settings.register_profile("ci", max_examples=50, deadline=None)
settings.register_profile("dev", max_examples=25, deadline=None)
settings.load_profile("ci" if os.environ.get("CI") else "dev")
