"""The package's answer to every exercise (:data:`ANSWERS`), :func:`adopt` and :func:`package_functions_used`.

:func:`adopt` lets the cells after an exercise use the student's function once it passes (the package's answer
until then); :func:`package_functions_used` tells a graded test whether an answer is the student's own or hands
the work to rcm_edu (``grading/``, ``docs/instructor.md``).
"""

from __future__ import annotations

import contextlib
import dis
import types
from collections.abc import Callable
from pathlib import Path

from ..errors import InputTypeError
from ..params import CameraSpec, RCMParams
from ..validation import describe
from . import nb01_fk, nb02_ik, nb03_camera, nb04_click, nb04b_teleop, nb05_control, nb06_learn
from .core import CheckResult

_MODULES = (nb01_fk, nb02_ik, nb03_camera, nb04_click, nb04b_teleop, nb05_control, nb06_learn)
#: rcm_edu's own code lives here: a function defined in it is the package's, not the student's.
_PACKAGE_DIR = Path(__file__).resolve().parent.parent
#: Every checker of the course by name (each notebook's module lists its own).
CHECKERS: dict[str, Callable[..., CheckResult]] = {name: getattr(m, name) for m in _MODULES for name in m.__all__}
#: For each checker, the package's answer with the exercise's signature (what :func:`adopt` falls back to).
ANSWERS: dict[str, Callable] = {name: answer for m in _MODULES for name, answer in m.ANSWERS.items()}


def adopt(student_fn: Callable, checker: Callable[[Callable], CheckResult]) -> Callable:
    """The student's function if it passes ``checker``, else the package's answer to the same exercise.

    For the cells below an exercise: ``ik = exercises.adopt(my_ik, exercises.check_ik)`` lets a
    working answer drive what follows, and a missing or wrong one (the student version's
    ``raise NotImplementedError``) be replaced, so the notebook still runs to the end. It prints
    one line saying which it uses and why. The function returned has the exercise's signature
    (``my_ik(p, l1)``, not :func:`rcm_edu.ik`'s); wrap it where a package call wants another.

    >>> from rcm_edu import ik
    >>> def my_ik(p, l1):
    ...     raise NotImplementedError
    >>> import numpy as np
    >>> from rcm_edu.exercises import check_ik
    >>> adopted = adopt(my_ik, check_ik)
    Using rcm_edu's answer to check_ik: your my_ik does not pass yet (400 of 400 cases fail). \
Fix it, run its checker, then this cell again.
    >>> bool(np.allclose(adopted([-0.1, 0.0, 0.1], 0.3), ik([-0.1, 0.0, 0.1])))
    True
    >>> adopt(ANSWERS["check_ik"], check_ik) is ANSWERS["check_ik"]
    Using your _ik_answer: it passes check_ik (all 400 cases within 1e-09 m).
    True
    """
    name = getattr(checker, "__name__", "")
    if name not in ANSWERS or CHECKERS.get(name) is not checker:
        raise InputTypeError(f"adopt: checker must be one of rcm_edu.exercises' check_* functions, "
                             f"got {describe(checker)}")
    if not callable(student_fn):
        raise InputTypeError(f"adopt: student_fn must be a function, got {describe(student_fn)}")
    result = checker(student_fn)
    mine = getattr(student_fn, "__name__", "function")
    if result.ok:
        print(f"Using your {mine}: it passes {name} (all {result.n_cases} cases within {result.tolerance}).")
        return student_fn
    print(f"Using rcm_edu's answer to {name}: your {mine} does not pass yet ({len(result.failures)} of "
          f"{result.n_cases} cases fail). Fix it, run its checker, then this cell again.")
    return ANSWERS[name]


def _from_package(obj) -> bool:
    """Whether ``obj`` is one of rcm_edu's modules, functions or classes (the parameters' dataclasses apart)."""
    if isinstance(obj, types.ModuleType):
        return obj.__name__.split(".")[0] == "rcm_edu"
    if isinstance(obj, type):
        return obj.__module__.split(".")[0] == "rcm_edu" and obj not in (RCMParams, CameraSpec)
    code = getattr(obj, "__code__", None) if isinstance(obj, types.FunctionType) else None
    return code is not None and Path(code.co_filename).resolve().is_relative_to(_PACKAGE_DIR)


def package_functions_used(student_fn: Callable) -> tuple[str, ...]:
    """The names by which ``student_fn`` reaches rcm_edu's functions, classes or modules: its globals, closure and
    defaults, and what it imports (the parameters, ``RCMParams`` and ``CameraSpec``, are data any answer may use).

    A checker passes ``lambda p, l1: rcm_edu.ik(p)``: fine for practice, not for a grade. A graded test cell
    asserts that this is empty, so the answer is the student's own (the functions it defines inside are searched too).
    It reads what the function refers to, not what it runs: a determined student can hide a call (``getattr``,
    ``eval``), which a reader of the answer sees.

    >>> from rcm_edu import ik
    >>> package_functions_used(lambda p, l1: ik(p)), package_functions_used(lambda p, l1: np.hypot(p[0], p[1]))
    (('ik',), ())
    """
    if not callable(student_fn):
        raise InputTypeError(f"package_functions_used: student_fn must be a function, got {describe(student_fn)}")
    fn = getattr(student_fn, "__func__", student_fn)
    if _from_package(fn):
        return (getattr(fn, "__name__", repr(fn)),)
    code = getattr(fn, "__code__", None)
    if code is None:
        return ()
    found = set()
    globs = getattr(fn, "__globals__", {})

    def visit(code):
        for name in code.co_names:
            if name in globs and _from_package(globs[name]):
                found.add(name)
        found.update(i.argval for i in dis.get_instructions(code)  # an import inside the function
                     if i.opname == "IMPORT_NAME" and str(i.argval).split(".")[0] == "rcm_edu")
        for const in code.co_consts:
            if isinstance(const, types.CodeType):
                visit(const)

    visit(code)
    for name, cell in zip(code.co_freevars, fn.__closure__ or (), strict=False):
        with contextlib.suppress(ValueError):  # a cell not yet filled holds nothing
            if _from_package(cell.cell_contents):
                found.add(name)
    found.update(getattr(d, "__name__", repr(d)) for d in (fn.__defaults__ or ()) if _from_package(d))
    return tuple(sorted(found))
