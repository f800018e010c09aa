"""Error types of rcm_edu.

Every error subclasses :class:`ValueError`, so a caller can catch bad input with one
``except ValueError``. Each message says what was wrong, where, and by how much.
"""


class InputError(ValueError):
    """An argument is NaN or infinite, out of its range, or has the wrong shape."""


class InputTypeError(InputError, TypeError):
    """An argument has the wrong type (a string, a bool or a complex where a real number is meant, a float where
    an integer is, an object of another class): an :class:`InputError` that is also a :class:`TypeError`."""


class JointLimitError(ValueError):
    """A joint vector ``q = (theta1, theta2, d)`` lies outside the joint limits."""


class UnreachableError(ValueError):
    """A tip target lies outside the needle's stroke or the joint limits."""


class NoSurfaceError(ValueError):
    """A camera pixel sees no surface (background, outside the image, or no depth)."""


class TrainingDataError(ValueError):
    """A learned model is asked to be evaluated on data it was trained on."""


class ClosedError(ValueError, RuntimeError):
    """An object (a sim, a model, a viewer, an app, a teleop) is used after its ``close()``.

    Also a :class:`RuntimeError`, as a closed viewer's error was before there was one class for all.
    """


class SimClosedError(ClosedError):
    """A simulation is used after its ``close()`` (its PyBullet client id may already serve another world)."""
