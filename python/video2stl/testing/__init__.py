"""Test helpers shipped with the package: Hypothesis strategies for formulas and margin traces.

:mod:`video2stl.testing.strategies` needs ``hypothesis`` (a test dependency, not a runtime one).
"""

from __future__ import annotations
