"""Shared test settings.

Hypothesis' per-example deadline is switched off: the first call of a Numba function in a
fresh checkout compiles it (seconds), which is not what a property test should time.
"""

from hypothesis import settings

settings.register_profile("quadmrac", deadline=None, max_examples=200)
settings.load_profile("quadmrac")
