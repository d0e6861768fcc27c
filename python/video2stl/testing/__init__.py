"""Test helpers shipped with the package: Hypothesis strategies for formulas and margin traces,
and RTAMT as an outside oracle.

:mod:`video2stl.testing.strategies` needs ``hypothesis`` and :mod:`video2stl.testing.rtamt_oracle`
needs ``rtamt`` (test dependencies, not runtime ones).
"""

from __future__ import annotations
