"""The sympy derivation of the RRP needle robot: the seed's transforms, FK, IK, Jacobian.

This module is the one model the numeric code comes from: :func:`generated_source`
prints the numpy functions in ``rcm_edu/_generated.py`` from the expressions below, and
a test proves that file up to date. Regenerate it with ``python -m rcm_edu.symbolic``.

Frames (Craig's notation, ``X_Y T`` is frame Y expressed in frame X):
{W} world, origin on the table top below the remote centre, z up; {A} after motor A
(yaw ``theta1`` about world z); {B} after motor B (pitch ``theta2`` about the horizontal
axis through the remote centre ``(0, 0, l1)``); {C} at the needle tip, z along the needle
from the remote centre to the tip; {cam} the eye-in-hand camera's optical frame.
Introduced in ``notebooks/01_fk.ipynb`` (FK) and ``notebooks/02_ik.ipynb`` (IK, Jacobian).
"""

from __future__ import annotations

import sympy as sp

theta1, theta2 = sp.symbols("theta1 theta2", real=True)
d = sp.Symbol("d", positive=True)
l1, a, b = sp.symbols("l1 a b", positive=True)
x, y, z = sp.symbols("x y z", real=True)
JOINTS = (theta1, theta2, d)


def rot_z(angle) -> sp.Matrix:
    """Homogeneous 4x4 rotation by ``angle`` (rad) about z."""
    c, s = sp.cos(angle), sp.sin(angle)
    return sp.Matrix([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])


def rot_x(angle) -> sp.Matrix:
    """Homogeneous 4x4 rotation by ``angle`` (rad) about x."""
    c, s = sp.cos(angle), sp.sin(angle)
    return sp.Matrix([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])


def translation(px, py, pz) -> sp.Matrix:
    """Homogeneous 4x4 translation by ``(px, py, pz)`` (m)."""
    return sp.Matrix([[1, 0, 0, px], [0, 1, 0, py], [0, 0, 1, pz], [0, 0, 0, 1]])


def W_A_T() -> sp.Matrix:
    """``W_A T``: motor A turns frame A by ``theta1`` about world z (as in the seed)."""
    return rot_z(theta1)


def A_B_T_as_printed() -> sp.Matrix:
    """``A_B T`` exactly as the seed prints it: row 2 reads ``0 0 2 0``, row 3 starts ``-sin theta1``.

    >>> rotation_defect(A_B_T_as_printed()) == sp.zeros(3, 3)
    False
    """
    c2, s2 = sp.cos(theta2), sp.sin(theta2)
    return sp.Matrix([[c2, -s2, 0, 0], [0, 0, 2, 0], [-sp.sin(theta1), -c2, 0, l1], [0, 0, 0, 1]])


def A_B_T() -> sp.Matrix:
    """``A_B T`` corrected: ``Trans(0, 0, l1) . Rx(-90 deg) . Rz(theta2)``, a rigid transform.

    >>> A_B_T()
    Matrix([
    [ cos(theta2), -sin(theta2), 0,  0],
    [           0,            0, 1,  0],
    [-sin(theta2), -cos(theta2), 0, l1],
    [           0,            0, 0,  1]])
    """
    return translation(0, 0, l1) * rot_x(-sp.pi / 2) * rot_z(theta2)


def B_C_T() -> sp.Matrix:
    """``B_C T``: the needle tip, ``d`` along frame B's -x, z turned onto the needle (as in the seed)."""
    return sp.Matrix([[0, 0, -1, -d], [0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1]])


def C_cam_T() -> sp.Matrix:
    """``C_cam T``: the camera ``a`` behind the tip along the needle and ``b`` along C's -y.

    The seed writes it ``^{cam}_{c}T``; in Craig's notation it is the camera expressed in C.
    The optical frame keeps C's axes: x right in the image, y down, z along the needle.
    """
    return translation(0, -b, -a)


def rotation_defect(T: sp.Matrix) -> sp.Matrix:
    """``R^T R - I`` of the rotation block of ``T``, simplified: zero for a rigid transform."""
    R = T[:3, :3]
    return sp.simplify(R.T * R - sp.eye(3))


def fk_chain() -> sp.Matrix:
    """``W_C T = W_A T . A_B T . B_C T``, the pose of the tip frame C in the world."""
    return sp.simplify(W_A_T() * A_B_T() * B_C_T())


def tip_expr() -> sp.Matrix:
    """The tip position in {W}, m: ``(-d c1 c2, -d s1 c2, l1 + d s2)``.

    >>> tip_expr().T
    Matrix([[-d*cos(theta1)*cos(theta2), -d*sin(theta1)*cos(theta2), d*sin(theta2) + l1]])
    """
    return fk_chain()[:3, 3]


def needle_axis_expr() -> sp.Matrix:
    """Frame C's z axis in {W}: the unit vector along the needle, from the remote centre to the tip."""
    return fk_chain()[:3, 2]


def rcm_residual() -> sp.Matrix:
    """``tip - d * axis - (0, 0, l1)``, simplified: zero for every q, so the needle's axis
    passes through the remote centre (at distance d behind the tip).

    >>> rcm_residual() == sp.zeros(3, 1)
    True
    """
    return sp.simplify(tip_expr() - d * needle_axis_expr() - sp.Matrix([0, 0, l1]))


def ik_exprs() -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    """Geometric IK on the branch ``cos(theta2) >= 0``: ``(theta1, theta2, d)`` for the tip ``(x, y, z)``.

    ``theta1 = atan2(-y, -x)`` (the seed's ``atan(y/x)`` loses the quadrant),
    ``theta2 = atan2(z - l1, sqrt(x^2 + y^2))``, ``d = |p - (0, 0, l1)|``.
    """
    rho = sp.sqrt(x**2 + y**2)
    return (sp.atan2(-y, -x), sp.atan2(z - l1, rho), sp.sqrt(x**2 + y**2 + (z - l1) ** 2))


def seed_ik_exprs() -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    """The seed's IK as printed: ``theta1 = atan(y/x)``; right only where the tip's x < 0."""
    rho = sp.sqrt(x**2 + y**2)
    return (sp.atan(y / x), sp.atan((z - l1) / rho), sp.sqrt(x**2 + y**2 + (z - l1) ** 2))


def fk_of_ik_residual() -> sp.Matrix:
    """``tip(ik(p)) - p``, simplified: zero for every p off the vertical axis (``x^2 + y^2 > 0``).

    >>> fk_of_ik_residual() == sp.zeros(3, 1)
    True
    """
    solution = dict(zip(JOINTS, ik_exprs(), strict=True))
    return sp.simplify(tip_expr().subs(solution) - sp.Matrix([x, y, z]))


def ik_of_fk_residual() -> sp.Matrix:
    """``ik(fk(q))`` against ``q`` on the branch ``cos(theta2) > 0``, ``d > 0``, simplified.

    Angles are compared through their sine and cosine (equal modulo 2 pi); ``d`` directly.
    The rows are ``sin, cos`` differences of theta1, of theta2, then the ``d`` difference:
    all zero, which proves the IK inverts the FK on that branch.

    >>> ik_of_fk_residual() == sp.zeros(5, 1)
    True
    """
    c2 = sp.Symbol("c2", positive=True)  # cos(theta2) > 0 on this branch
    s2 = sp.Symbol("s2", real=True)
    on_branch = {sp.cos(theta2): c2, sp.sin(theta2): s2}
    tip = tip_expr().subs(on_branch)
    solved = [e.subs({x: tip[0], y: tip[1], z: tip[2]}) for e in ik_exprs()]
    unit = {s2**2: 1 - c2**2}
    rows = [
        sp.sin(solved[0]) - sp.sin(theta1),
        sp.cos(solved[0]) - sp.cos(theta1),
        sp.sin(solved[1]) - s2,
        sp.cos(solved[1]) - c2,
        solved[2] - d,
    ]
    return sp.Matrix([sp.simplify(sp.simplify(r).subs(unit)) for r in rows])


def jacobian_expr() -> sp.Matrix:
    """The tip Jacobian ``d tip / d (theta1, theta2, d)`` (3x3; columns in m/rad, m/rad, m/m)."""
    return tip_expr().jacobian(sp.Matrix(JOINTS))


def jacobian_det() -> sp.Expr:
    """``det J = d^2 cos(theta2)``: singular with the needle vertical or the tip at the remote centre.

    >>> jacobian_det()
    d**2*cos(theta2)
    """
    return sp.factor(sp.simplify(jacobian_expr().det()))


def camera_pose_expr() -> sp.Matrix:
    """``W_cam T = W_C T . C_cam T``, the camera's optical frame in the world."""
    return sp.simplify(fk_chain() * C_cam_T())


# -- code generation -------------------------------------------------------------------

_HEADER = '''"""Numeric kinematics generated from ``rcm_edu.symbolic``: do not edit by hand.

Regenerate with ``python -m rcm_edu.symbolic``; ``tests/test_symbolic.py`` proves this file
matches the sympy model. Every function broadcasts over the leading axes of its arguments
and returns an array of shape ``(..., *shape)``; its ``*_one`` twin takes Python floats (one
pose or point) and returns the same entries as a flat tuple, row by row. Units: m and rad.
"""

import math

import numpy


def _assemble(entries, shape, *args):
    """Stack scalar expressions (arrays or constants) into an array of shape (..., *shape)."""
    lead = numpy.broadcast(*args).shape
    columns = [numpy.broadcast_to(numpy.asarray(e, dtype=float), lead) for e in entries]
    return numpy.stack(columns, axis=-1).reshape(lead + shape)
'''


def _function_source(name: str, args: tuple[sp.Symbol, ...], matrix: sp.Matrix, doc: str) -> str:
    """Python source of two functions that evaluate ``matrix`` (common subexpressions shared): ``name``
    in numpy, broadcasting over arrays, and ``name_one`` in :mod:`math` on floats, returning a flat tuple."""
    from sympy.printing.numpy import NumPyPrinter
    from sympy.printing.pycode import PythonCodePrinter

    replacements, reduced = sp.cse(list(matrix), symbols=sp.numbered_symbols("_t"))
    arg_names = ", ".join(str(s) for s in args)
    shape = (matrix.shape[0],) if matrix.shape[1] == 1 else matrix.shape
    sources = []
    for suffix, printer, doc_tail in (
        ("", NumPyPrinter({"fully_qualified_modules": True}), ""),
        ("_one", PythonCodePrinter({"fully_qualified_modules": True}), " One pose, floats: a flat tuple."),
    ):
        lines = ["", "", f"def {name}{suffix}({arg_names}):", f'    """{doc}{doc_tail}"""']
        lines += [f"    {sym} = {printer.doprint(expr)}" for sym, expr in replacements]
        body = ", ".join(repr(float(e)) if suffix and e.is_Number else printer.doprint(e) for e in reduced)
        lines.append(f"    return ({body},)" if suffix else f"    return _assemble([{body}], {shape!r}, {arg_names})")
        sources.append("\n".join(lines) + "\n")
    return "".join(sources)


def generated_source() -> str:
    """The text of ``rcm_edu/_generated.py``, printed from this module's expressions."""
    functions = [
        ("fk", (theta1, theta2, d, l1), fk_chain(), "W_C T, the tip frame C in the world (..., 4, 4)."),
        ("tip", (theta1, theta2, d, l1), tip_expr(), "The tip position in the world frame, m (..., 3)."),
        ("jacobian", (theta1, theta2, d), jacobian_expr(), "d tip / d q (..., 3, 3)."),
        ("ik", (x, y, z, l1), sp.Matrix(ik_exprs()), "(theta1, theta2, d) for the tip (x, y, z) (..., 3)."),
        (
            "camera_pose",
            (theta1, theta2, d, l1, a, b),
            camera_pose_expr(),
            "W_cam T, the camera's optical frame in the world (..., 4, 4).",
        ),
    ]
    return _HEADER + "".join(_function_source(*f) for f in functions)


def main() -> None:
    """Write ``rcm_edu/_generated.py`` next to this file."""
    from pathlib import Path

    target = Path(__file__).with_name("_generated.py")
    target.write_text(generated_source())
    print(f"wrote {target}")


if __name__ == "__main__":
    main()
