"""Learned inverse kinematics: a neural network from tip positions to joints, against ``ik``.

The seed planned, and never built, "a neural network with world coordinates (x, y, z) as
input and motor values (theta1, theta2, d) as output, compared with the inverse
kinematics". This module builds it honestly:

- datasets from the forward kinematics, sampled uniformly over the joint limits
  (:func:`sample_joint_space`) or uniformly in the reachable volume
  (:func:`sample_workspace`), each split into disjoint training and held-out parts;
- theta1 encoded as ``(sin theta1, cos theta1)`` (:func:`encode_joints`) and decoded with
  atan2 (:func:`decode_joints`), so the jump of theta1 from +pi to -pi is not in the data;
- :class:`LearnedIK`: scikit-learn's ``MLPRegressor`` with standardised inputs and
  targets, evaluated in joint space and in task space (``|tip(net(p)) - p|``) on held-out
  data only.

World frame, SI units (m, rad). Introduced in ``notebooks/06_learned_ik.ipynb``. This module
imports scikit-learn (the ``learn`` extra); ``import rcm_edu`` does not.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from sklearn.compose import TransformedTargetRegressor
from sklearn.exceptions import ConvergenceWarning, NotFittedError
from sklearn.neural_network import MLPRegressor
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from threadpoolctl import threadpool_limits

from .errors import InputError, InputTypeError, TrainingDataError
from .kinematics import tip_position
from .params import RCMParams
from .validation import as_vectors, default, describe, first_bad, flag, integer, real

#: The documented accuracy of :class:`LearnedIK` with its default settings, trained on the
#: training part of ``sample_workspace(20_000, seed=0).split(0.2, seed=0)``: the median
#: task-space error on the held-out part stays below this (m). Measured about 4 mm; the
#: margin covers other BLAS builds and processors, where training takes another path.
MEDIAN_TASK_ERROR_THRESHOLD = 0.006

SAMPLINGS = ("joints", "workspace")


@dataclass(frozen=True)
class Dataset:
    """Inputs ``p`` (tip positions, world frame, m, shape (n, 3)) and labels ``q`` (joints).

    ``q = (theta1, theta2, d)`` in (rad, rad, m), shape (n, 3), with ``tip_position(q) == p``.
    ``sampling`` says how ``q`` was drawn (one of :data:`SAMPLINGS`).

    >>> data = sample_workspace(10)
    >>> train, test = data.split(0.2)
    >>> len(train), len(test)
    (8, 2)
    """

    p: np.ndarray
    q: np.ndarray
    sampling: str

    def __post_init__(self):
        p, q = as_vectors(self.p, "p"), as_vectors(self.q, "q")
        if p.ndim != 2 or p.shape != q.shape:
            raise InputError(f"Dataset needs p and q of the same shape (n, 3), got {p.shape} and {q.shape}")
        if self.sampling not in SAMPLINGS:
            raise InputError(f"Dataset.sampling must be one of {SAMPLINGS}, got {self.sampling!r}")
        object.__setattr__(self, "p", p)
        object.__setattr__(self, "q", q)

    def __len__(self) -> int:
        return len(self.p)

    def split(self, test_fraction: float = 0.2, seed: int = 0) -> tuple[Dataset, Dataset]:
        """Disjoint ``(train, test)`` parts by a seeded random permutation of the samples.

        ``test`` holds ``round(test_fraction * n)`` samples (at least one of each part).
        """
        test_fraction = real(test_fraction, "test_fraction", "Dataset.split")
        seed = integer(seed, "seed", "Dataset.split")
        n = len(self)
        n_test = round(test_fraction * n)
        if not (0 < test_fraction < 1 and 0 < n_test < n):
            raise InputError(
                f"test_fraction = {test_fraction!r} leaves {n_test} of {n} samples held out; "
                f"need 0 < test_fraction < 1 and at least one sample in each part"
            )
        order = np.random.default_rng(seed).permutation(n)
        test, train = order[:n_test], order[n_test:]
        return (Dataset(self.p[train], self.q[train], self.sampling),
                Dataset(self.p[test], self.q[test], self.sampling))


def _count(n) -> int:
    if isinstance(n, bool) or not (isinstance(n, int | np.integer) and n >= 1):
        raise InputError(f"the number of samples must be an integer >= 1, got {n!r}")
    return int(n)


def sample_joint_space(n: int, params: RCMParams | None = None, seed: int = 0) -> Dataset:
    """``n`` poses with each joint uniform over its limits, and their tips.

    Uniform in joint space is not uniform in space: the volume element about the remote
    centre is ``d^2 cos(theta2) dd dtheta2 dtheta1``, so these samples crowd near the remote
    centre (small d) and near the vertical needle (theta2 = -90 deg).

    >>> data = sample_joint_space(1000)
    >>> bool(np.all(data.q[:, 2] >= 0.05) and np.all(data.q[:, 2] <= 0.45))
    True
    """
    params = default(params, RCMParams, "params", "sample_joint_space")
    limits = params.limits
    q = np.random.default_rng(seed).uniform(limits[:, 0], limits[:, 1], size=(_count(n), 3))
    return Dataset(tip_position(q, params), q, "joints")


def sample_workspace(n: int, params: RCMParams | None = None, seed: int = 0) -> Dataset:
    """``n`` tips uniform in the reachable volume, and their joints (exact inverse-CDF sampling).

    The reachable set is the spherical shell sector about the remote centre with radius
    ``d`` in ``d_limits``, elevation ``theta2`` in ``theta2_limits`` and azimuth ``theta1`` in
    ``theta1_limits``. Its volume element ``d^2 cos(theta2) dd dtheta2 dtheta1`` factorises, so
    a uniform point has theta1 uniform, ``sin(theta2)`` uniform and ``d^3`` uniform between
    the limits' values. Every sample is reachable by construction.

    >>> data = sample_workspace(1000)
    >>> bool(np.allclose(np.linalg.norm(data.p - RCMParams().remote_centre, axis=1), data.q[:, 2]))
    True
    """
    params = default(params, RCMParams, "params", "sample_workspace")
    rng = np.random.default_rng(seed)
    n = _count(n)
    theta1 = rng.uniform(*params.theta1_limits, size=n)
    sin2 = rng.uniform(*np.sin(params.theta2_limits), size=n)
    cube = rng.uniform(*np.power(params.d_limits, 3), size=n)
    q = np.column_stack([theta1, np.arcsin(sin2), np.cbrt(cube)])
    return Dataset(tip_position(q, params), q, "workspace")


def encode_joints(q) -> np.ndarray:
    """``(theta1, theta2, d)`` to the network's targets ``(sin theta1, cos theta1, theta2, d)``, (..., 4).

    theta1 = +pi and -pi are one pose; as numbers they are 2 pi apart, and a regression
    would average them to 0, the opposite direction. Their sine and cosine are equal.

    >>> encode_joints([np.pi, -1.0, 0.2]).round(4)
    array([ 0. , -1. , -1. ,  0.2])
    """
    q = as_vectors(q, "q")
    return np.stack([np.sin(q[..., 0]), np.cos(q[..., 0]), q[..., 1], q[..., 2]], axis=-1)


def decode_joints(y) -> np.ndarray:
    """The network's ``(s, c, theta2, d)`` back to ``(theta1, theta2, d)``, (..., 3); theta1 = atan2(s, c).

    A network's ``(s, c)`` is not exactly on the unit circle; atan2 needs only its direction.
    theta1 comes out in [-pi, pi], motor A's range.

    >>> decode_joints([0.5, 0.5, -1.0, 0.2]).round(4)
    array([ 0.7854, -1.    ,  0.2   ])
    """
    y = as_vectors(y, "y", size=4)
    return np.stack([np.arctan2(y[..., 0], y[..., 1]), y[..., 2], y[..., 3]], axis=-1)


def wrap_angle(angle) -> np.ndarray:
    """``angle`` (rad) wrapped into [-pi, pi): the signed turn between two directions.

    >>> float(wrap_angle(2 * np.pi - 0.1).round(4))
    -0.1
    """
    return (np.asarray(angle, dtype=float) + np.pi) % (2 * np.pi) - np.pi


def joint_errors(q_pred, q_true) -> np.ndarray:
    """Absolute joint errors ``(|theta1 turn|, |dtheta2|, |dd|)`` in (rad, rad, m), shape (..., 3).

    theta1's error is the wrapped turn (``wrap_angle``), so +pi and -pi are 0 apart.
    """
    diff = as_vectors(q_pred, "q_pred") - as_vectors(q_true, "q_true")
    return np.abs(np.concatenate([wrap_angle(diff[..., :1]), diff[..., 1:]], axis=-1))


def task_errors(q_pred, p, params: RCMParams | None = None) -> np.ndarray:
    """Distance (m) from the tip at ``q_pred`` to the target ``p`` (world frame), shape (...,).

    >>> float(task_errors([0.0, -np.pi / 2, 0.2], [0.0, 0.0, 0.1]).round(12))
    0.0
    """
    p = as_vectors(p, "p")
    return np.linalg.norm(tip_position(q_pred, params) - p, axis=-1)


@dataclass(frozen=True)
class ErrorSummary:
    """Median, 95th percentile and maximum of an error, in its SI unit."""

    median: float
    p95: float
    max: float

    @classmethod
    def of(cls, errors) -> ErrorSummary:
        e = np.asarray(errors, dtype=float)
        return cls(float(np.median(e)), float(np.percentile(e, 95)), float(np.max(e)))


@dataclass(frozen=True)
class Evaluation:
    """How :class:`LearnedIK` does on held-out data.

    A record of measurements, not a ``*Result``: an evaluation is never refused (evaluating on training data
    raises :class:`~rcm_edu.errors.TrainingDataError`), so it has no ``ok`` (CONTRIBUTING.md).

    Attributes
    ----------
    q_pred : ndarray (n, 3)
        The network's joints for each held-out target (rad, rad, m).
    task_error : ndarray (n,)
        ``|tip(q_pred) - p|`` per target, m.
    joint_error : ndarray (n, 3)
        :func:`joint_errors` against the labels.
    task, theta1, theta2, d : ErrorSummary
        Summaries of those (m, rad, rad, m).
    outside_limits : float
        Share of predictions with a joint outside the limits (beyond 1e-9). The network
        knows no limits; clip ``q_pred`` to them before commanding a motor.
    """

    q_pred: np.ndarray
    task_error: np.ndarray
    joint_error: np.ndarray
    task: ErrorSummary
    theta1: ErrorSummary
    theta2: ErrorSummary
    d: ErrorSummary
    outside_limits: float


class LearnedIK:
    """A multi-layer perceptron from tip position ``p`` (world frame, m) to joints ``q``.

    The model is ``StandardScaler -> MLPRegressor`` on the inputs, inside a
    ``TransformedTargetRegressor`` that standardises the targets too: x, y, z and the
    targets have different units and spreads (d spans 0.4 m, sin theta1 spans 2), and the
    squared loss should weigh each target by its spread, not its unit. The defaults were
    chosen by measurement on this problem (20,000 samples, two hidden layers of 64): per
    epoch ReLU trains about 4 times faster than tanh and, at 50 epochs, was more accurate
    (median tip error 4.4 mm against 6.8 mm); L-BFGS reached 3.8 mm but in 8 times the time
    of 200 Adam epochs (4.1 mm), and records no loss per epoch. Adam runs in mini-batches
    of 256 (or the whole set if smaller); training runs exactly ``max_iter`` epochs
    (no early stop), so it is deterministic and its time bounded. scikit-learn's
    ``ConvergenceWarning`` for stopping there is expected and silenced. Training runs
    BLAS on one thread: its matrices of 256 x 64 gain nothing from a second one (on a
    shared 2-core machine, 3.9 s on one thread against 4.2 to 8.1 s on two).

    Parameters
    ----------
    params : RCMParams, optional
        The robot: its kinematics score the task-space error and its limits count the
        predictions outside them.
    hidden_layer_sizes : tuple of int
        Neurons per hidden layer.
    max_iter : int
        Training epochs.
    encode_theta1 : bool
        Learn ``(sin theta1, cos theta1)`` and decode with atan2 (default), or learn theta1
        itself, to see the wrap at +-pi wreck the fit.
    random_state : int
        Seed of the weight initialisation and the mini-batch shuffling.

    Attributes
    ----------
    model_ : sklearn.compose.TransformedTargetRegressor or None
        The fitted scikit-learn estimator (None before :meth:`fit`).

    A network has no notion of an unreachable target: outside the training volume it
    extrapolates and returns some pose without complaint. ``rcm_edu.ik`` says so
    (``UnreachableError``); use it to check a target first.

    >>> model = LearnedIK(hidden_layer_sizes=(8,), max_iter=2).fit(sample_workspace(200).split(0.5)[0])
    >>> model.predict([[-0.1, 0.0, 0.15], [0.0, -0.1, 0.2]]).shape
    (2, 3)
    """

    def __init__(self, params: RCMParams | None = None, hidden_layer_sizes: tuple[int, ...] = (64, 64),
                 max_iter: int = 100, encode_theta1: bool = True, random_state: int = 0):
        self.params = default(params, RCMParams, "params", "LearnedIK")
        where = "LearnedIK"
        if isinstance(hidden_layer_sizes, (str, bytes)) or not hasattr(hidden_layer_sizes, "__iter__"):
            raise InputTypeError(f"{where}: hidden_layer_sizes must be a tuple of layer sizes, got "
                                 f"{describe(hidden_layer_sizes)}")
        self.hidden_layer_sizes = tuple(integer(n, f"hidden_layer_sizes[{i}]", where, low=1, high=10_000)
                                        for i, n in enumerate(hidden_layer_sizes))
        if not self.hidden_layer_sizes:
            raise InputError(f"{where}: hidden_layer_sizes must hold at least one layer, got ()")
        self.max_iter = integer(max_iter, "max_iter", where, low=1, high=100_000, unit="epochs")
        self.encode_theta1 = flag(encode_theta1, "encode_theta1", where)
        self.random_state = integer(random_state, "random_state", where)
        self.model_: TransformedTargetRegressor | None = None
        self._training_rows: frozenset[bytes] = frozenset()

    def fit(self, train: Dataset) -> LearnedIK:
        """Train on ``train`` (a :class:`Dataset`); returns ``self``."""
        if not isinstance(train, Dataset):
            raise InputError(f"fit needs a Dataset (from sample_workspace or sample_joint_space), got {type(train)}")
        mlp = MLPRegressor(
            hidden_layer_sizes=self.hidden_layer_sizes, activation="relu", solver="adam",
            batch_size=min(256, len(train)), learning_rate_init=1e-3, max_iter=self.max_iter, tol=0.0,
            n_iter_no_change=self.max_iter + 1, random_state=self.random_state,
        )
        model = TransformedTargetRegressor(regressor=make_pipeline(StandardScaler(), mlp), transformer=StandardScaler())
        targets = encode_joints(train.q) if self.encode_theta1 else train.q
        with warnings.catch_warnings(), threadpool_limits(limits=1, user_api="blas"):
            warnings.simplefilter("ignore", ConvergenceWarning)
            model.fit(train.p, targets)
        self.model_ = model
        self._training_rows = frozenset(row.tobytes() for row in train.p)
        return self

    @property
    def loss_curve(self) -> np.ndarray:
        """Training loss per epoch (half the mean squared error of the standardised targets)."""
        return np.asarray(self._fitted().regressor_[-1].loss_curve_)

    def _fitted(self) -> TransformedTargetRegressor:
        if self.model_ is None:
            raise NotFittedError("LearnedIK is not trained yet: call fit(train) first")
        return self.model_

    def predict(self, p) -> np.ndarray:
        """Joints ``(theta1, theta2, d)`` the network gives for tip targets ``p`` (..., 3), m.

        Shape (..., 3) in (rad, rad, m); theta1 in [-pi, pi] when encoded. Not clipped to
        the joint limits, and not checked for reachability (see the class notes).
        """
        p = as_vectors(p, "p", where="LearnedIK.predict")
        out = self._fitted().predict(p.reshape(-1, 3))
        q = decode_joints(out) if self.encode_theta1 else out
        return q.reshape(p.shape)

    def evaluate(self, test: Dataset) -> Evaluation:
        """Joint- and task-space errors on ``test``, which must share no sample with the training set.

        Raises
        ------
        TrainingDataError
            A target of ``test`` was one of the training inputs.
        """
        self._fitted()
        if not isinstance(test, Dataset):
            raise InputError(f"evaluate needs a held-out Dataset (see Dataset.split), got {type(test)}")
        seen = np.array([row.tobytes() in self._training_rows for row in test.p])
        if seen.any():
            first, place = first_bad(seen, "test.p")
            raise TrainingDataError(
                f"{place} = {np.round(test.p[first], 4).tolist()} m is a training input "
                f"({int(seen.sum())} of {len(test)} test samples are): evaluate on held-out data only"
            )
        q_pred = self.predict(test.p)
        task = task_errors(q_pred, test.p, self.params)
        joint = joint_errors(q_pred, test.q)
        limits = self.params.limits
        outside = (q_pred < limits[:, 0] - 1e-9) | (q_pred > limits[:, 1] + 1e-9)
        return Evaluation(
            q_pred=q_pred, task_error=task, joint_error=joint, task=ErrorSummary.of(task),
            theta1=ErrorSummary.of(joint[:, 0]), theta2=ErrorSummary.of(joint[:, 1]), d=ErrorSummary.of(joint[:, 2]),
            outside_limits=float(outside.any(axis=1).mean()),
        )
