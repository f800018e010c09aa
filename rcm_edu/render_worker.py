"""Full-resolution camera frames rendered in a worker process, off the kernel's event loop.

TinyRenderer takes 0.2 to 0.4 s for a 1280x720 frame and holds the GIL all along, so a render on the
kernel's event loop freezes the page (no widget message, no live preview) for that long. A
:class:`RenderWorker` renders in a child process instead, a fresh interpreter
(``python -m rcm_edu.render_worker``: spawned, none of the kernel's threads or sockets forked, and,
unlike ``multiprocessing``'s spawn start method, without re-running the parent's main script) holding a
PyBullet ``DIRECT`` world of its own built like the sim's: ``RCMSim(sim.params, scene=sim.scene)`` has
the same bodies with the same ids, shapes and colours (checked: the worker reports its body ids). A
request carries the robot's joint positions as PyBullet holds them in the sim (or a pose ``q`` to render
from) and the camera; the worker puts its robot there and renders as :meth:`rcm_edu.RCMSim.render` does
(its camera pose, view and projection matrices and arrays, so the same pixels), then writes colour, metric
depth and body ids into memory shared with the parent (a Linux ``memfd``: 15 bytes a pixel, copied once,
instead of 14 MB pickled through the pipe at 1280x720) and answers with the camera pose and ``q`` of its
robot; the parent makes the :class:`~rcm_edu.frame.Frame`.
Other state of the sim (contacts, a payload, velocities) does not change a picture and is not mirrored.

Requests and replies go through one thread of the parent that only waits on the pipe (a Unix socket
pair, multiprocessing's :class:`~multiprocessing.connection.Connection` protocol):
:meth:`RenderWorker.render` returns a :class:`concurrent.futures.Future` at once, which asyncio code awaits
with ``asyncio.wrap_future`` while its loop runs on. The worker listens on no port, ignores the kernel's
interrupts (SIGINT), and exits when the parent closes it or dies (its end of the socket then reads
end-of-file); its output goes to the null device (no line in a notebook's cells).
"""

from __future__ import annotations

import mmap
import os
import signal
import socket
import subprocess
import sys
import weakref
from concurrent.futures import Future, ThreadPoolExecutor
from multiprocessing.connection import Connection
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .errors import ClosedError, InputError
from .frame import Frame
from .validation import instance

if TYPE_CHECKING:
    from .camera import PinholeCamera
    from .params import CameraSpec
    from .sim import RCMSim

__all__ = ["RenderWorker", "WorkerError"]

#: The directory that holds the rcm_edu package: the worker imports the same rcm_edu as its parent.
_PACKAGE_ROOT = str(Path(__file__).resolve().parent.parent)
#: How long :meth:`RenderWorker.close` waits for the worker to exit before it kills it, s.
EXIT_WAIT = 2.0
#: A frame's arrays in the shared memory, in this order: name, dtype, channels.
LAYOUT = (("rgb", np.uint8, 3), ("depth", np.float64, 1), ("seg", np.int32, 1))


class WorkerError(RuntimeError):
    """The render worker could not start, has stopped, or failed to render: the message says which and why."""


def frame_views(buffer, width: int, height: int) -> dict[str, np.ndarray]:
    """The arrays of a ``width`` x ``height`` frame in ``buffer`` (:data:`LAYOUT`), as views of it.

    >>> sizes = {name: array.nbytes for name, array in frame_views(bytearray(15 * 6), 3, 2).items()}
    >>> sizes
    {'rgb': 18, 'depth': 48, 'seg': 24}
    """
    views, offset = {}, 0
    for name, dtype, channels in LAYOUT:
        shape = (height, width, channels) if channels > 1 else (height, width)
        count = height * width * channels
        views[name] = np.frombuffer(buffer, dtype, count, offset).reshape(shape)
        offset += count * np.dtype(dtype).itemsize
    return views


def frame_bytes(width: int, height: int) -> int:
    """The shared memory a ``width`` x ``height`` frame takes (:data:`LAYOUT`): 15 bytes a pixel."""
    return width * height * sum(np.dtype(dtype).itemsize * channels for _, dtype, channels in LAYOUT)


def _serve(conn: Connection, memory: int) -> None:  # pragma: no cover -- the worker process (tested from outside)
    """The worker's main loop: build worlds and render frames as ``conn`` asks, until end-of-file.

    Messages: ``("world", params, scene)`` -> ``("world", body ids)``; ``("render", positions, q, camera)``
    -> the frame's arrays in the shared memory file ``memory`` and ``("frame", T_world_cam, q)``; a failure ->
    ``("error", type name, message)``.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the kernel's interrupt button is not for the worker
    from ._pybullet import pybullet
    from .sim import RCMSim, _camera_image

    sim, shared = None, None
    try:
        while True:
            try:
                message = conn.recv()
            except (EOFError, OSError):  # the parent closed its end or died
                return
            try:
                if message[0] == "world":
                    if sim is not None:
                        sim.close()
                    sim = RCMSim(message[1], scene=message[2])
                    conn.send(("world", _body_ids(sim)))
                    continue
                _, positions, q, camera = message
                for j, value in zip(sim.joint_indices, positions, strict=True):
                    pybullet.resetJointState(sim.robot_id, j, value, 0.0, physicsClientId=sim.client)
                if q is not None:
                    sim.reset(q)
                T = sim.camera_pose()
                arrays = dict(zip(("rgb", "depth", "seg"), _camera_image(sim.client, camera, T), strict=True))
                size = frame_bytes(camera.width, camera.height)
                if shared is None or len(shared) < size:  # the parent has grown the file for this size
                    if shared is not None:
                        shared.close()
                    shared = mmap.mmap(memory, os.fstat(memory).st_size)
                views = frame_views(shared, camera.width, camera.height)
                for name, view in views.items():
                    np.copyto(view, arrays[name], casting="no")  # RCMSim.render's arrays; the parent makes the Frame
                del views, view, arrays  # no view of the map left: it can be closed and remapped
                conn.send(("frame", T, sim.q))
            except (EOFError, OSError):
                return
            except Exception as exc:  # noqa: BLE001 -- the parent gets the reason; the worker serves on
                conn.send(("error", type(exc).__name__, str(exc)))
    finally:
        if sim is not None:
            sim.close()


def _body_ids(sim: RCMSim) -> tuple:
    """The ids a frame's segmentation refers to: (robot, table, targets...)."""
    return (sim.robot_id, sim.table_id, *sim.target_ids)


def _stop(process: subprocess.Popen, conn: Connection, executor: ThreadPoolExecutor, memory: int) -> None:
    """End the worker (SIGTERM, then SIGKILL if it has not exited after :data:`EXIT_WAIT` s) and reap it, then the
    pipe's thread (a request it waits for reads end-of-file, queued ones are cancelled) and the shared memory."""
    executor.shutdown(wait=False, cancel_futures=True)
    process.terminate()
    try:
        process.wait(EXIT_WAIT)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
    executor.shutdown(wait=True)
    conn.close()
    os.close(memory)


class RenderWorker:
    """A child process that renders frames of a sim's world at the sim's joint positions, off the caller's thread.

    The constructor starts it (:class:`WorkerError` where no process or shared memory can be had: then
    render in-process). The first request for a sim builds its world in the worker (about as long as an
    :class:`~rcm_edu.RCMSim`), later ones reuse it until a request names another sim (the click app's new
    targets). Close it (or use it in a ``with`` block): the worker process exits.

    >>> from rcm_edu import CameraSpec, RCMSim
    >>> with RCMSim(camera=CameraSpec(160, 90)) as sim, RenderWorker() as worker:
    ...     frame = worker.render(sim).result(timeout=120)
    ...     here = sim.render()
    ...     all(np.array_equal(getattr(frame, a), getattr(here, a)) for a in ("rgb", "depth", "seg", "T_world_cam"))
    True
    """

    def __init__(self):
        if not hasattr(os, "memfd_create"):
            raise WorkerError("the render worker needs os.memfd_create (Linux) for the frames it shares")
        memory = os.memfd_create("rcm_edu frames")
        parent, child = socket.socketpair()
        try:
            process = subprocess.Popen(
                [sys.executable, "-m", __name__, str(child.fileno()), str(memory)],
                pass_fds=(child.fileno(), memory), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL, env={**os.environ, "PYTHONPATH": os.pathsep.join(
                    filter(None, (_PACKAGE_ROOT, os.environ.get("PYTHONPATH"))))})
        except OSError as exc:
            parent.close()
            os.close(memory)
            raise WorkerError(f"the render worker could not start: {type(exc).__name__}: {exc}") from exc
        finally:
            child.close()
        self._process, self._conn, self._memory = process, Connection(parent.detach()), memory
        self._shared: mmap.mmap | None = None  # the parent's map of the memory, grown with the frames
        self._executor = ThreadPoolExecutor(1, thread_name_prefix="rcm_edu render worker")
        self._world = None  # (weak reference to the sim, params, scene) the worker's world is built like
        self._finalizer = weakref.finalize(self, _stop, process, self._conn, self._executor, memory)

    @property
    def pid(self) -> int:
        """The worker's process id."""
        return self._process.pid

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has run."""
        return not self._finalizer.alive

    def render(self, sim: RCMSim, q=None, camera: PinholeCamera | CameraSpec | None = None) -> Future:
        """Ask for the frame ``sim.render(camera)`` would give now (``q`` given: the frame from pose ``q``,
        like :func:`rcm_edu.pictures.render_from`); returns at once a :class:`~concurrent.futures.Future` of the
        :class:`~rcm_edu.frame.Frame`.

        The arguments are checked here, before anything is sent (the errors of :meth:`RCMSim.render` and
        :meth:`RCMSim.reset`), and the joint positions read now. The future raises :class:`WorkerError` when
        the worker has stopped or could not render. Requests are served in order.
        """
        from .sim import RCMSim, _pinhole

        where = "RenderWorker.render"
        if self.closed:
            raise ClosedError(f"{where}: this RenderWorker is closed: make a new one")
        instance(sim, RCMSim, "sim", where)
        positions = [state[0] for state in _joint_states(sim)]  # SimClosedError for a closed sim
        if q is not None:
            q = sim.params.check_q(q)
            if q.shape != (3,):
                raise InputError(f"{where} takes one pose q of shape (3,), got shape {q.shape}")
        camera = _pinhole(camera, sim.camera, where)
        world = (sim.params, sim.scene, _body_ids(sim))
        return self._executor.submit(self._exchange, weakref.ref(sim), world, positions, q, camera)

    def _exchange(self, sim_ref, world, positions, q, camera) -> Frame:
        """On the pipe's thread: mirror ``world`` unless it is the one built, send the request, wait for its frame."""
        try:
            if self._world is None or self._world[0]() is not sim_ref() or self._world[1:] != world[:2]:
                self._world = None
                self._conn.send(("world", world[0], world[1]))
                ids = self._reply("world")[0]
                if tuple(ids) != world[2]:
                    raise WorkerError(f"the worker's world has body ids {ids}, the sim's {world[2]}: it cannot "
                                      "stand in for the sim")
                self._world = (sim_ref, world[0], world[1])
            size = frame_bytes(camera.width, camera.height)
            if self._shared is None or len(self._shared) < size:
                if self._shared is not None:
                    self._shared.close()
                os.ftruncate(self._memory, size)
                self._shared = mmap.mmap(self._memory, size)
            self._conn.send(("render", positions, q, camera))
            T, q_frame = self._reply("frame")
        except (EOFError, OSError) as exc:
            try:  # end-of-file: it has closed its end, so it is exiting (or gone)
                code = self._process.wait(EXIT_WAIT)
            except subprocess.TimeoutExpired:
                code = None
            state = "is not answering" if code is None else f"has exited (code {code})"
            raise WorkerError(f"the render worker (process {self.pid}) {state}: {type(exc).__name__}"
                              f"{f': {exc}' if str(exc) else ''}") from exc
        views = frame_views(self._shared, camera.width, camera.height)
        return Frame(views["rgb"], views["depth"], views["seg"], camera, T, q_frame)  # copies: the next frame may come

    def _reply(self, kind: str) -> tuple:
        reply = self._conn.recv()
        if reply[0] == "error":
            raise WorkerError(f"the render worker failed: {reply[1]}: {reply[2]}")
        if reply[0] != kind:
            raise WorkerError(f"the render worker answered {reply[0]!r} to a {kind!r} request")
        return reply[1:]

    def close(self) -> None:
        """Stop the worker and its thread (a request in progress fails with :class:`WorkerError`). Idempotent;
        also done when the worker is garbage collected and at the interpreter's exit."""
        self._finalizer()

    def __enter__(self) -> RenderWorker:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"<RenderWorker {'closed' if self.closed else f'process {self.pid}'}>"


def _joint_states(sim: RCMSim):
    """PyBullet's state of the sim's three joints (raises SimClosedError for a closed sim)."""
    from ._pybullet import pybullet

    return pybullet.getJointStates(sim.robot_id, sim.joint_indices, physicsClientId=sim.client)


if __name__ == "__main__":  # pragma: no cover -- the worker process: python -m rcm_edu.render_worker SOCKET MEMORY
    _serve(Connection(int(sys.argv[1])), int(sys.argv[2]))
