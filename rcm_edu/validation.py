"""Argument checks for every public entry point: what a valid number, array, pose, image size or duration is.

Each check returns the value converted (a ``float``, an ``int``, a float array) or raises:

- :class:`~rcm_edu.errors.InputTypeError` (an ``InputError`` that is also a ``TypeError``) for a
  value of the wrong type: a string, a bool, a complex number or ``None`` where a real number is
  meant, a float (even ``640.0``) where an integer is, an object of another class. Nothing is
  coerced: ``"0.3"`` is not 0.3, ``True`` is not 1, ``0.5+1j`` is not 0.5.
- :class:`~rcm_edu.errors.InputError` for a value of the right type that is NaN, infinite, out of
  its range or of the wrong shape.

Both are ``ValueError``\\ s. Messages say what is wrong, where (``where``: the function or class
that was given the argument, e.g. ``"Teleop.command"``) and by how much; :func:`first_bad` names the
first bad element of a batch the same way in every message (``p[2]``, ``... at index 2``).

The package's limits on work per call are here too: :data:`MAX_IMAGE_SIDE` and
:data:`MAX_IMAGE_PIXELS` for anything that renders, :data:`MAX_MOTION_TIME` for a simulated motion.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from .errors import InputError, InputTypeError

#: The largest image side (pixels) a camera may have. Rendering costs about 70 to 115 bytes per pixel.
MAX_IMAGE_SIDE = 4096
#: The most pixels an image may have (8 megapixels: about 0.6 to 0.9 GB to render).
MAX_IMAGE_PIXELS = 8_000_000
#: The longest motion one call may simulate (trajectory plus hold), s of simulated time. At 1 kHz that
#: is 60,000 physics steps, a few seconds of wall time; the longest move planned by default lasts
#: about 1.2 s, a teleop's slow way home about 7 s.
MAX_MOTION_TIME = 60.0


def _at(where: str) -> str:
    return f"{where}: " if where else ""


def describe(x) -> str:
    """A value as a message shows it: its type and a short repr.

    >>> describe("0.3"), describe(True)
    ("str '0.3'", 'bool True')
    """
    text = repr(x)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{type(x).__name__} {text}"


def is_real(x) -> bool:
    """Whether ``x`` is one real number that is not a bool: an int, a float, a numpy integer or float, a 0-d array."""
    if isinstance(x, (bool, np.bool_)):
        return False
    if isinstance(x, np.ndarray):
        return x.ndim == 0 and x.dtype.kind in "iuf"
    return isinstance(x, numbers.Real)


def real(x, name: str, where: str = "", *, low: float | None = None, high: float | None = None,
         low_open: bool = False, high_open: bool = False, unit: str = "") -> float:
    """``x`` as a finite float within ``[low, high]`` (open ends with ``low_open``/``high_open``).

    >>> real(0.05, "dt", "Teleop.command", low=0.001, high=1.0, unit="s")
    0.05
    >>> real("0.05", "dt", "Teleop.command")
    Traceback (most recent call last):
    ...
    rcm_edu.errors.InputTypeError: Teleop.command: dt must be a real number, got str '0.05'
    >>> real(3600, "duration", "RCMSim.move_tip_to", high=60.0, unit="s")
    Traceback (most recent call last):
    ...
    rcm_edu.errors.InputError: RCMSim.move_tip_to: duration = 3600 s is above its limit 60 s by 3540 s
    """
    if not is_real(x):
        raise InputTypeError(f"{_at(where)}{name} must be a real number, got {describe(x)}")
    try:
        value = float(x)
    except OverflowError:
        raise InputError(f"{_at(where)}{name} = {x!r} is too large for a float") from None
    if not math.isfinite(value):
        raise InputError(f"{_at(where)}{name} must be finite, got {value!r}")
    _check_range(value, name, where, low, high, low_open, high_open, unit)
    return value


def integer(x, name: str, where: str = "", *, low: int | None = None, high: int | None = None,
            unit: str = "") -> int:
    """``x`` as an ``int`` within ``[low, high]``; a float (even ``2.0``) and a bool are refused.

    >>> integer(640.0, "width", "CameraSpec")
    Traceback (most recent call last):
    ...
    rcm_edu.errors.InputTypeError: CameraSpec: width must be an integer, got float 640.0
    """
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (numbers.Integral, np.integer)):
        raise InputTypeError(f"{_at(where)}{name} must be an integer, got {describe(x)}")
    value = int(x)
    _check_range(value, name, where, low, high, False, False, unit)
    return value


def _check_range(value, name, where, low, high, low_open, high_open, unit) -> None:
    u = f" {unit}" if unit else ""
    if low is not None and (value < low or (low_open and value == low)):
        bound = "above" if low_open else "at least"
        raise InputError(f"{_at(where)}{name} = {value:g}{u} must be {bound} {low:g}{u}"
                         + (f" (below it by {low - value:.3g}{u})" if value != low else ""))
    if high is not None and (value > high or (high_open and value == high)):
        if high_open:
            raise InputError(f"{_at(where)}{name} = {value:g}{u} must be below {high:g}{u}"
                             + (f" (above it by {value - high:.3g}{u})" if value != high else ""))
        raise InputError(f"{_at(where)}{name} = {value:g}{u} is above its limit {high:g}{u} by {value - high:.4g}{u}")


def real_range(x, name: str, where: str = "") -> tuple[float, float]:
    """``x``, a ``(low, high)`` pair of finite real numbers with ``low < high``, as two floats.

    >>> real_range((0.05, 0.45), "d_limits", "RCMParams")
    (0.05, 0.45)
    >>> real_range((0.45, 0.05), "d_limits", "RCMParams")
    Traceback (most recent call last):
    ...
    rcm_edu.errors.InputError: RCMParams: d_limits must be a (low, high) range with low < high, got (0.45, 0.05)
    """
    try:
        size = len(x)
    except TypeError:  # a number, None, a 0-d array
        size = None
    if isinstance(x, (str, bytes)) or size != 2:
        raise InputTypeError(f"{_at(where)}{name} must be a (low, high) pair of numbers, got {describe(x)}")
    low, high = real(x[0], f"{name}[0]", where), real(x[1], f"{name}[1]", where)
    if not low < high:
        raise InputError(f"{_at(where)}{name} must be a (low, high) range with low < high, got ({low!r}, {high!r})")
    return low, high


def flag(x, name: str, where: str = "") -> bool:
    """``x`` as a bool; only ``True``/``False`` (or numpy's) are flags, not 0, 1 or a string."""
    if not isinstance(x, (bool, np.bool_)):
        raise InputTypeError(f"{_at(where)}{name} must be True or False, got {describe(x)}")
    return bool(x)


def instance(x, types, name: str, where: str = ""):
    """``x`` itself when it is an instance of ``types`` (a class or a tuple of classes).

    >>> from rcm_edu.params import RCMParams
    >>> instance("x", RCMParams, "params", "ik")
    Traceback (most recent call last):
    ...
    rcm_edu.errors.InputTypeError: ik: params must be a RCMParams, got str 'x'
    """
    if not isinstance(x, types):
        kinds = types if isinstance(types, tuple) else (types,)
        wanted = " or ".join("None" if t is type(None) else t.__name__ for t in kinds)
        raise InputTypeError(f"{_at(where)}{name} must be a {wanted}, got {describe(x)}")
    return x


def default(x, cls, name: str, where: str = ""):
    """``cls()`` when ``x`` is None, else ``x`` checked to be a ``cls`` (e.g. ``params`` -> ``RCMParams()``)."""
    return cls() if x is None else instance(x, cls, name, where)


def choice(x, options, name: str, where: str = ""):
    """``x`` when it is one of ``options`` (strings compared exactly)."""
    if not isinstance(x, str) or x not in options:
        shown = ", ".join(repr(o) for o in options)
        error = InputError if isinstance(x, str) else InputTypeError
        raise error(f"{_at(where)}{name} must be one of {shown}, got {describe(x)}")
    return x


def motion_time(x, name: str, where: str = "", *, allow_zero: bool = True) -> float:
    """A duration of simulated motion, s: finite, ``>= 0`` (``> 0`` unless ``allow_zero``), at most
    :data:`MAX_MOTION_TIME`."""
    return real(x, name, where, low=0.0, low_open=not allow_zero, high=MAX_MOTION_TIME, unit="s")


def real_array(x, name: str, where: str = "") -> np.ndarray:
    """``x`` as a float array of any shape; strings, bools, complex numbers, ``None`` and ragged lists are refused.

    >>> real_array([1, 2.5], "u")
    array([1. , 2.5])
    >>> real_array([0.1 + 0.5j, 0.0], "p")
    Traceback (most recent call last):
    ...
    rcm_edu.errors.InputTypeError: p must hold real numbers, got complex values (dtype complex128)
    """
    if x is None or isinstance(x, (str, bytes)):
        raise InputTypeError(f"{_at(where)}{name} must be an array of real numbers, got {describe(x)}")
    try:
        arr = np.asarray(x)
    except (TypeError, ValueError) as exc:  # ragged nesting, an object numpy cannot read
        raise InputError(f"{_at(where)}{name} must be an array of real numbers of one shape; {exc}") from None
    kind = arr.dtype.kind
    if kind in "iuf" and isinstance(x, (list, tuple)) and _holds_a_bool(x):  # [True, 0.5, 0.0] reads as floats
        raise InputTypeError(f"{_at(where)}{name} must hold real numbers, got a bool in {describe(x)}")
    if kind == "O":
        bad = [v for v in arr.flat if not is_real(v)][:1]
        if bad:
            raise InputTypeError(f"{_at(where)}{name} must hold real numbers, got an element {describe(bad[0])}")
        try:
            return arr.astype(float)
        except OverflowError:
            raise InputError(f"{_at(where)}{name} holds a number too large for a float") from None
    if kind in "iuf":
        return arr.astype(float, copy=False)
    what = {"b": "bools", "c": "complex values", "U": "strings", "S": "bytes"}.get(kind, f"{arr.dtype} values")
    raise InputTypeError(f"{_at(where)}{name} must hold real numbers, got {what} (dtype {arr.dtype})")


def _holds_a_bool(x) -> bool:
    """Whether a nested list or tuple holds a bool anywhere (numpy would read it as 0 or 1)."""
    return any(isinstance(v, (bool, np.bool_)) or (isinstance(v, (list, tuple)) and _holds_a_bool(v)) for v in x)


def first_bad(bad, name: str = "") -> tuple[tuple[int, ...], str]:
    """Where the first True of the mask ``bad`` (which holds one) is, in C order, and how a message names it.

    Returns ``(index, place)``: ``index`` a tuple for indexing the array ``bad`` was computed from (``()`` for
    a 0-d mask). With ``name``, ``place`` names the element, ``"name[i, j]"`` (``"name"`` alone for a 0-d
    mask); without, it is the phrase ``" at index i"`` (``" at index (i, j)"``, ``""`` for a 0-d mask) that
    follows a message's description of a value taken from a batch.

    >>> first_bad(np.array([[False, False], [True, True]]), "T")
    ((1, 0), 'T[1, 0]')
    >>> first_bad(np.array([False, False, True]))
    ((2,), ' at index 2')
    >>> first_bad(np.array([[False, True]])), first_bad(np.array(True))
    (((0, 1), ' at index (0, 1)'), ((), ''))
    """
    bad = np.asarray(bad, dtype=bool)
    index = tuple(int(i) for i in np.argwhere(bad)[0]) if bad.ndim else ()
    if name:
        return index, f"{name}[{', '.join(map(str, index))}]" if index else name
    return index, "" if not index else f" at index {index[0] if len(index) == 1 else index}"


def check_finite(x, name: str, where: str = "") -> np.ndarray:
    """Return ``x`` as a float array, or raise :class:`InputError` naming its first NaN or infinity.

    >>> check_finite([[0.0, 1.0], [np.inf, 2.0]], "T")
    Traceback (most recent call last):
    ...
    rcm_edu.errors.InputError: T must be finite; T[1, 0] is inf
    """
    arr = real_array(x, name, where)
    finite = np.isfinite(arr)
    if not finite.all():
        index, at = first_bad(~finite, name)
        raise InputError(f"{_at(where)}{name} must be finite; {at} is {arr[index]}")
    return arr


def as_vectors(x, name: str, size: int = 3, where: str = "") -> np.ndarray:
    """Return ``x`` as a finite float array of shape (..., size), or raise :class:`InputError`.

    >>> as_vectors([1, 2, float("nan")], "p")
    Traceback (most recent call last):
    ...
    rcm_edu.errors.InputError: p must be finite; p[2] is nan
    """
    arr = real_array(x, name, where)
    if arr.ndim == 0 or arr.shape[-1] != size:
        raise InputError(f"{_at(where)}{name} must have shape (..., {size}), got shape {arr.shape}")
    return check_finite(arr, name, where)


def as_vector(x, name: str, size: int = 3, where: str = "") -> np.ndarray:
    """Return ``x`` as one finite float vector of shape (size,), or raise :class:`InputError`."""
    arr = as_vectors(x, name, size, where)
    if arr.shape != (size,):
        raise InputError(f"{_at(where)}{name} must have shape ({size},), got shape {arr.shape}")
    return arr


def as_poses(T, name: str, where: str = "") -> np.ndarray:
    """Return ``T`` as a finite float array of homogeneous transforms (..., 4, 4), or raise :class:`InputError`.

    Only the shape and finiteness are checked, not that the rotation part is orthonormal.

    >>> as_poses(np.eye(3), "T_world_C")
    Traceback (most recent call last):
    ...
    rcm_edu.errors.InputError: T_world_C must have shape (..., 4, 4), got shape (3, 3)
    """
    arr = real_array(T, name, where)
    if arr.shape[-2:] != (4, 4):
        raise InputError(f"{_at(where)}{name} must have shape (..., 4, 4), got shape {arr.shape}")
    return check_finite(arr, name, where)


def broadcast_shape(shapes: dict[str, tuple[int, ...]], where: str = "") -> tuple[int, ...]:
    """The shape the arrays of ``shapes`` (name -> shape) broadcast to, or :class:`InputError` naming them.

    >>> broadcast_shape({"u": (2,), "v": (3,)}, "PinholeCamera.pixel_to_image")
    Traceback (most recent call last):
    ...
    rcm_edu.errors.InputError: PinholeCamera.pixel_to_image: u of shape (2,) and v of shape (3,) do not broadcast
    """
    try:
        return np.broadcast_shapes(*shapes.values())
    except ValueError:
        shown = " and ".join(f"{name} of shape {shape}" for name, shape in shapes.items())
        raise InputError(f"{_at(where)}{shown} do not broadcast") from None


def check_image_size(width, height, owner: str) -> tuple[int, int]:
    """``(width, height)`` in pixels, or raise: positive integers, at most :data:`MAX_IMAGE_SIDE` a side and
    :data:`MAX_IMAGE_PIXELS` in all. Checked before anything is allocated.

    >>> check_image_size(640.5, 480, "PinholeCamera")
    Traceback (most recent call last):
    ...
    rcm_edu.errors.InputTypeError: PinholeCamera size must be positive integers (pixels), got 640.5x480: width \
is a float
    >>> check_image_size(4096, 4096, "CameraSpec")
    Traceback (most recent call last):
    ...
    rcm_edu.errors.InputError: CameraSpec size 4096x4096 is 16,777,216 pixels, above the limit of 8,000,000 \
(8 megapixels) by 8,777,216
    """
    shown = f"{width}x{height}" if all(is_real(n) for n in (width, height)) else f"{width!r}x{height!r}"
    for name, n in (("width", width), ("height", height)):
        if isinstance(n, (bool, np.bool_)) or not isinstance(n, (numbers.Integral, np.integer)):
            raise InputTypeError(f"{owner} size must be positive integers (pixels), got {shown}: "
                                 f"{name} is a {type(n).__name__}")
        if n <= 0:
            raise InputError(f"{owner} size must be positive integers (pixels), got {shown}: {name} is {n}")
        if n > MAX_IMAGE_SIDE:
            raise InputError(f"{owner} {name} = {n} px is above the limit of {MAX_IMAGE_SIDE} px a side "
                             f"by {n - MAX_IMAGE_SIDE} px")
    pixels = int(width) * int(height)
    if pixels > MAX_IMAGE_PIXELS:
        limit = f"{MAX_IMAGE_PIXELS:,} ({MAX_IMAGE_PIXELS / 1e6:g} megapixels)"
        raise InputError(f"{owner} size {width}x{height} is {pixels:,} pixels, above the limit of {limit} "
                         f"by {pixels - MAX_IMAGE_PIXELS:,}")
    return int(width), int(height)


def check_clip_planes(near, far, owner: str) -> tuple[float, float]:
    """``(near, far)`` (m) when they are finite real numbers with ``0 < near < far``, or raise :class:`InputError`.

    >>> check_clip_planes(0.01, float("inf"), "linearize_depth")
    Traceback (most recent call last):
    ...
    rcm_edu.errors.InputError: linearize_depth needs finite clipping planes 0 < near < far, got near=0.01 m, far=inf m
    """
    for name, value in (("near", near), ("far", far)):
        if not is_real(value):
            raise InputTypeError(f"{owner} needs real clipping planes (m): {name} is {describe(value)}")
    try:
        near_m, far_m = float(near), float(far)
    except OverflowError:
        near_m = far_m = math.inf
    if not (math.isfinite(near_m) and math.isfinite(far_m) and 0 < near_m < far_m):
        raise InputError(
            f"{owner} needs finite clipping planes 0 < near < far, got near={near!r} m, far={far!r} m"
        )
    return near_m, far_m
