"""The tiny renderer in a process of its own, shooting one frame while the simulation drives on.

pybullet's tiny renderer is single-threaded: recording at the audit's 2 Hz camera,
``getCameraImage`` is most of a frame's wall time, and the physics, the labels and the bag wait
for it. A :class:`RenderProcess` builds the same world from the same
seed in a second process. For each frame the simulation sends it the robot's
:class:`~flint_sim.robot.RobotState` and the :class:`~flint_sim.render.Shot`, drives on
towards the next frame, and develops the renderer's image (labels, shadows, photometry) when it
comes back. Frames are developed in time order in the simulation's process, so with one render
process every draw and every byte a recording writes are those of rendering in-process; with
more, a few pixels differ by a grey level or two (``RecordConfig.render_processes``; tested).

Only for drives whose controller does not look at the frames (the demonstrator of ``flint sim
record``): a frame reaches the caller one camera period late.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import traceback
from collections import deque
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import TYPE_CHECKING

from flint.core.errors import FlintError
from flint_sim.config import CameraConfig, DriverConfig, PhysicsConfig, WorldConfig

if TYPE_CHECKING:
    from flint_sim.render import RawFrame, Shot
    from flint_sim.robot import RobotState

#: Seconds to wait for a failed render process to exit, for its exit code.
JOIN_S = 5.0
#: Seconds a closed render process has to exit before it is terminated.
CLOSE_S = 1.0


class RenderProcessError(FlintError):
    """The render process failed or died; the message carries its traceback or exit code."""


@dataclass(frozen=True)
class WorldSpec:
    """What builds a simulation's world: its own arguments, so the render process builds the
    same world (layout, scene, robot and camera) from the same seed."""

    world: WorldConfig
    seed: int
    camera: CameraConfig
    physics: PhysicsConfig
    driver: DriverConfig


class RenderProcess:
    """A process holding a copy of the world that renders frames on request, in order.

    :meth:`submit` does not wait; :meth:`receive` returns the oldest submitted frame's image.
    A fresh interpreter (``python -c``, not ``multiprocessing``'s spawn, which would import the
    caller's main script again, or fork, which pybullet's clients do not survive) talking over a
    socket pair; it builds its world while the caller builds its own, prints nothing to stdout,
    and ends when the socket closes.
    """

    def __init__(self, spec: WorldSpec) -> None:
        ours, theirs = socket.socketpair()
        fd = theirs.fileno()
        self._process = subprocess.Popen(
            [sys.executable, "-c", f"from flint_sim.render_process import serve; serve({fd})"],
            pass_fds=[fd],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,  # pybullet's banner and URDF warnings
        )
        theirs.close()
        self._conn = Connection(ours.detach())
        self.in_flight = 0
        """Frames submitted and not yet received."""
        self._send(spec)

    def _send(self, message: object) -> None:
        try:
            self._conn.send(message)
        except OSError as exc:
            raise self._died() from exc

    def submit(self, state: RobotState, shot: Shot) -> None:
        """Ask for the frame ``shot`` with the robot standing as ``state`` says."""
        self._send((state, shot))
        self.in_flight += 1

    def receive(self) -> RawFrame:
        """The renderer's image of the oldest frame submitted and not yet received."""
        if self.in_flight == 0:
            raise RenderProcessError("receive() with no frame submitted")
        try:
            reply = self._conn.recv()
        except (EOFError, OSError) as exc:
            raise self._died() from exc
        self.in_flight -= 1
        if isinstance(reply, str):
            raise RenderProcessError(f"the render process failed:\n{reply}")
        return reply

    def _died(self) -> RenderProcessError:
        try:
            code: int | None = self._process.wait(timeout=JOIN_S)
        except subprocess.TimeoutExpired:
            code = None
        return RenderProcessError(
            f"the render process died (exit code {code}; its stderr is above); out of memory? "
            "record with render_processes=0 to render in this process"
        )

    def close(self) -> None:
        """Stop the process: it ends when the socket closes, or is terminated if it does not
        within ``CLOSE_S`` (still building its world: it holds nothing worth keeping)."""
        self._conn.close()
        try:
            self._process.wait(timeout=CLOSE_S)
        except subprocess.TimeoutExpired:
            self._process.terminate()
            self._process.wait()


class RenderPool:
    """``n`` render processes shooting frames in turn: frame k by process k mod n, so up to
    ``n`` frames are shot at once (the tiny renderer is single-threaded), received in order."""

    def __init__(self, spec: WorldSpec, n: int) -> None:
        if n < 1:
            raise ValueError(f"a render pool needs at least one process, got {n}")
        self._processes: list[RenderProcess] = []
        try:
            for _ in range(n):
                self._processes.append(RenderProcess(spec))
        except BaseException:
            self.close()
            raise
        self._next = 0
        self._order: deque[RenderProcess] = deque()

    @property
    def size(self) -> int:
        return len(self._processes)

    @property
    def in_flight(self) -> int:
        return len(self._order)

    def submit(self, state: RobotState, shot: Shot) -> None:
        """Ask the next process in turn for the frame ``shot`` (see :meth:`RenderProcess.submit`)."""
        process = self._processes[self._next]
        process.submit(state, shot)
        self._order.append(process)
        self._next = (self._next + 1) % len(self._processes)

    def receive(self) -> RawFrame:
        """The oldest frame submitted and not yet received."""
        if not self._order:
            raise RenderProcessError("receive() with no frame submitted")
        return self._order.popleft().receive()

    def drain(self) -> None:
        """Receive and drop every frame in flight."""
        while self._order:
            self.receive()

    def close(self) -> None:
        for process in self._processes:
            process.close()
        self._processes = []
        self._order.clear()


def serve(fd: int) -> None:
    """The render process, on socket ``fd``: build the world the first message describes, then
    pose the robot and shoot each frame asked for, until the socket closes.

    A failure is sent back as its traceback, in place of every frame asked for from then on.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the caller's to handle
    conn = Connection(fd)
    failure: str | None = None
    try:
        spec = conn.recv()
        _import_pybullet_quietly()
        from flint_sim.simulation import Simulation

        sim = Simulation(
            spec.world, spec.seed, camera=spec.camera, physics=spec.physics, driver=spec.driver
        )
    except EOFError:
        return
    except Exception:
        failure = traceback.format_exc()
    while True:
        try:
            request = conn.recv()
        except EOFError:
            break
        if failure is None:
            try:
                sim.robot.stand(request[0])
                assert sim.rig is not None
                conn.send(sim.rig.shoot(request[1]))
                continue
            except Exception:
                failure = traceback.format_exc()
        conn.send(failure)
    if failure is None:
        sim.close()


def _import_pybullet_quietly() -> None:
    """Import pybullet with its build-time banner (written to stderr) silenced: the caller
    printed its own, and the render process's stderr is kept for its errors."""
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        import pybullet  # noqa: F401
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
