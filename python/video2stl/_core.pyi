"""Type stubs for the compiled kernel ``video2stl._core`` (written by hand; checked by stubtest)."""

from collections.abc import Iterable, Mapping
from typing import Any, final

import numpy as np
import numpy.typing as npt

from video2stl.semantics import Boltzmann, Hard

__version__: str
__all__ = [
    "Bank",
    "Formula",
    "PrefixMonitor",
    "RollingMonitor",
    "get_num_threads",
    "parse",
    "set_num_threads",
    "smax_sp",
    "smin_sp",
    "__version__",
]

_Tree = tuple[Any, ...]
_FloatArray = npt.NDArray[np.float32] | npt.NDArray[np.float64]
_Semantics = str | Hard | type[Hard] | Boltzmann | None

@final
class Formula:
    """A parsed STL formula; equal formulas have equal text and bound parameters."""

    def __eq__(self, value: object, /) -> bool: ...
    def __hash__(self) -> int: ...
    def __reduce__(self) -> tuple[Any, tuple[str, dict[str, int]]]: ...
    @property
    def span(self) -> int:
        """Future steps the formula needs: ``span(F_[a,b] g) = b + span(g)``."""
    @property
    def predicates(self) -> list[str]:
        """Distinct atoms as canonical text, in order of first appearance."""
    @property
    def params(self) -> dict[str, int]:
        """Values bound to symbolic bounds."""
    @property
    def symbols(self) -> list[str]:
        """Symbolic bound names in order of first appearance."""
    def bind(self, params: Mapping[str, int]) -> Formula:
        """A copy with the given symbols (re)bound."""
    def tree(self) -> _Tree:
        """The tree as nested tuples (see the README)."""

def parse(text: str, params: Mapping[str, int] | None = None) -> Formula:
    """Parses formula text, binding symbolic bounds from ``params``; at most 256 operators deep."""

@final
class Bank:
    """A bank of formulas compiled against one predicate-column order."""

    def __new__(
        cls,
        formulas: Iterable[Formula | str],
        predicates: list[str] | None = None,
        params: Mapping[str, int] | None = None,
    ) -> Bank: ...
    def __len__(self) -> int: ...
    @property
    def predicates(self) -> list[str]:
        """Column order of the margin arrays."""
    @property
    def formulas(self) -> list[Formula]:
        """The formulas, in output order."""
    @property
    def spans(self) -> list[int]:
        """Each formula's span."""
    def robustness(self, x: _FloatArray, semantics: _Semantics = None) -> npt.NDArray[np.float64]:
        """Full robustness signal: ``[T, P]`` → ``[T, F]``, ``[B, T, P]`` → ``[B, T, F]``."""
    def rolling(self, x: _FloatArray, window: int, semantics: _Semantics = None) -> npt.NDArray[np.float64]:
        """Rolling-window robustness with local horizon ``window`` (paper Sec. 4.6.1)."""

@final
class RollingMonitor:
    """Online trailing-window monitor over a bank."""

    def __new__(cls, bank: Bank, num_envs: int, window: int, semantics: _Semantics = None) -> RollingMonitor: ...
    def push(self, margins: _FloatArray) -> npt.NDArray[np.float64]:
        """Appends one sample per env (``[B, P]``) and returns the rolling robustness ``[B, F]``."""
    def reset(self, mask: npt.NDArray[np.bool_] | list[bool] | None = None) -> None:
        """Starts the chosen envs over (all for ``None``)."""
    @property
    def num_envs(self) -> int: ...
    @property
    def window(self) -> int: ...
    @property
    def num_formulas(self) -> int: ...
    @property
    def predicates(self) -> list[str]: ...
    @property
    def steps(self) -> npt.NDArray[np.int64]:
        """Samples pushed since each env's last reset."""

@final
class PrefixMonitor:
    """Causal progress monitor over a nested-sequence backbone (paper Sec. 4.6.2)."""

    @staticmethod
    def from_formula(
        formula: Formula | str,
        num_envs: int,
        predicates: list[str] | None = None,
        params: Mapping[str, int] | None = None,
    ) -> PrefixMonitor:
        """Builds a monitor; ``predicates`` is the column order of the margins passed to ``step``."""
    def step(self, margins: _FloatArray) -> npt.NDArray[np.float64]:
        """Consumes one sample per env (``[B, P]``) and returns the progress reward ``[B]``."""
    def reset(self, mask: npt.NDArray[np.bool_] | list[bool] | None = None) -> None:
        """Starts the chosen envs over (all for ``None``)."""
    @property
    def stage(self) -> npt.NDArray[np.int64]:
        """Furthest stage ``b_t`` reached by each env."""
    @property
    def steps(self) -> npt.NDArray[np.int64]:
        """Steps since each env's last reset."""
    @property
    def num_stages(self) -> int: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def predicates(self) -> list[str]: ...
    @property
    def formula(self) -> Formula: ...

def smin_sp(z: npt.ArrayLike, beta: float, axis: int = -1) -> npt.NDArray[np.float64]:
    """Sign-preserving soft minimum along ``axis`` (paper Sec. 4.5); ``z`` is any array-like."""

def smax_sp(z: npt.ArrayLike, beta: float, axis: int = -1) -> npt.NDArray[np.float64]:
    """Sign-preserving soft maximum along ``axis`` (paper Sec. 4.5); ``z`` is any array-like."""

def set_num_threads(n: int) -> None:
    """Sets the size of the kernel thread pool."""

def get_num_threads() -> int:
    """The size of the kernel thread pool."""
