"""The checkers' common parts: :class:`CheckResult`, the loop that runs a student's function on each case
(:func:`run_cases`), seeded random poses and the labels the reports use."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from ..errors import InputTypeError
from ..params import RCMParams

#: How many failing cases a report lists before it summarises the rest.
SHOWN_FAILURES = 5


@dataclass(frozen=True)
class CheckResult:
    """The outcome of one checker: ``ok`` when every case passed; ``failures`` describe the others.

    Like every ``*Result`` of the package, it has ``ok`` and a ``message`` saying why (CONTRIBUTING.md); a
    notebook cell shows the message.

    >>> result = CheckResult("check_fk", 3, ("q = (0, 0, 0.1): tip off by 0.2 m",), "1e-09 m")
    >>> result.ok
    False
    >>> print(result.message)
    FAIL check_fk: 1 of 3 cases fail (tolerance 1e-09 m)
      - q = (0, 0, 0.1): tip off by 0.2 m
    """

    name: str
    n_cases: int
    failures: tuple[str, ...]
    tolerance: str

    @property
    def ok(self) -> bool:
        return not self.failures

    def __repr__(self) -> str:
        return self.message

    @property
    def message(self) -> str:
        """``PASS ...`` with the number of cases, or ``FAIL ...`` listing the first failing cases."""
        if self.ok:
            return f"PASS {self.name}: all {self.n_cases} cases within {self.tolerance}"
        lines = [f"FAIL {self.name}: {len(self.failures)} of {self.n_cases} cases fail (tolerance {self.tolerance})"]
        lines += [f"  - {f}" for f in self.failures[:SHOWN_FAILURES]]
        if len(self.failures) > SHOWN_FAILURES:
            lines.append(f"  ... and {len(self.failures) - SHOWN_FAILURES} more")
        return "\n".join(lines)


def run_cases(name: str, cases: Iterable[tuple[str, Callable[[], str | None]]], tolerance: str) -> CheckResult:
    """Run each case; a case returns None when it passes or a description of how it fails."""
    failures, n = [], 0
    for label, case in cases:
        n += 1
        try:
            problem = case()
        except NotImplementedError:
            problem = "not implemented yet (the function raises NotImplementedError)"
        except Exception as exc:  # a student's bug is reported, not raised
            problem = f"raised {type(exc).__name__}: {exc}"
        if problem is not None:
            failures.append(f"{label}: {problem}")
    return CheckResult(name, n, tuple(failures), tolerance)


def random_poses(n: int, params: RCMParams, seed: int) -> np.ndarray:
    lim = params.limits
    return np.random.default_rng(seed).uniform(lim[:, 0], lim[:, 1], size=(n, 3))


def q_label(q) -> str:
    return f"q = ({q[0]:+.3f} rad, {q[1]:+.3f} rad, {q[2]:.3f} m)"


def p_label(p) -> str:
    return f"p = ({p[0]:+.3f}, {p[1]:+.3f}, {p[2]:+.3f}) m"


def same_as_package(what: str, ours, package, atol: float) -> CheckResult:
    """Whether a notebook's own derivation ``ours`` equals the package's result ``package`` within ``atol``.

    The notebooks derive a formula step by step and then show it is the package's (the package is the source of
    truth); this is that comparison, shown in the cell as a :class:`CheckResult` instead of a bare ``assert``.
    Each row along the first axis is one case (one pose, one pixel, ...); a 0-d or 1-d value is one case.
    ``atol`` is in the unit of the values; the message states it, never the digits of the rounding error.

    >>> same_as_package("2 + 2", np.array([4.0]), np.array([4.0]), atol=1e-12)
    PASS 2 + 2: all 1 cases within 1e-12
    >>> print(same_as_package("x", np.array([[1.0], [2.0]]), np.array([[1.0], [2.5]]), atol=1e-9).message)
    FAIL x: 1 of 2 cases fail (tolerance 1e-09)
      - row 1: off by 0.5
    """
    try:
        a, b = (np.asarray(x, dtype=float) for x in (ours, package))
    except (TypeError, ValueError) as exc:
        raise InputTypeError(f"same_as_package({what!r}): the values must be numbers or arrays of numbers: "
                             f"{exc}") from None
    if a.shape != b.shape:
        return CheckResult(what, 1, (f"the shapes differ: {a.shape} (ours) against {b.shape} (the package's)",),
                           f"{atol:g}")
    rows_a, rows_b = (x.reshape(len(x), -1) if x.ndim >= 2 else x.reshape(1, -1) for x in (a, b))
    errors = np.abs(rows_a - rows_b).max(axis=1, initial=0.0)
    errors[~np.isfinite(errors)] = np.inf
    failures = tuple(f"row {i}: off by {e:.2g}" for i, e in enumerate(errors) if not e <= atol)
    return CheckResult(what, len(errors), failures, f"{atol:g}")
