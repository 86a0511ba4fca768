"""Off-screen ``rgb_array`` rendering of the simgap envs with ``mujoco.Renderer``.

MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when ``mujoco`` is first imported.
``import simgap`` imports this module before anything imports ``mujoco``. On Linux with no
``DISPLAY`` or ``WAYLAND_DISPLAY``, and with ``MUJOCO_GL`` unset, it sets ``MUJOCO_GL=egl``
so headless machines render. If your program imports ``mujoco`` before ``simgap``, set
``MUJOCO_GL=egl`` yourself.
"""

from __future__ import annotations

import os
import sys


def _default_gl_backend() -> None:
    """Choose EGL on a headless Linux unless the user chose a backend."""
    headless = not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if sys.platform.startswith("linux") and headless:
        os.environ.setdefault("MUJOCO_GL", "egl")


_default_gl_backend()

import mujoco  # noqa: E402  (must follow the backend choice above)
import numpy as np  # noqa: E402

#: Image size, pixels (the offscreen buffer the arm6 model allocates is 640 x 480).
HEIGHT, WIDTH = 480, 640


class SceneRenderer:
    """A free camera looking at the robot, plus coloured marker spheres (targets, paths).

    Args:
        model: the compiled model to draw.
        lookat: camera target, m (world frame).
        distance: camera distance from ``lookat``, m.
        azimuth: camera azimuth, degrees.
        elevation: camera elevation, degrees (negative looks down).

    """

    def __init__(
        self,
        model: mujoco.MjModel,
        lookat: tuple[float, float, float] = (0.0, 0.35, 0.55),
        distance: float = 3.0,
        azimuth: float = 150.0,
        elevation: float = -20.0,
    ) -> None:
        self._renderer = mujoco.Renderer(model, HEIGHT, WIDTH)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.lookat[:] = lookat
        self.camera.distance = distance
        self.camera.azimuth = azimuth
        self.camera.elevation = elevation

    def render(
        self,
        data: mujoco.MjData,
        markers: tuple[tuple[np.ndarray, float, tuple[float, float, float, float]], ...] = (),
    ) -> np.ndarray:
        """An ``(HEIGHT, WIDTH, 3)`` uint8 image of ``data``.

        Args:
            data: the state to draw (its kinematics must be current).
            markers: ``(position (3,) m, radius m, rgba)`` spheres drawn on top.

        """
        self._renderer.update_scene(data, camera=self.camera)
        scene = self._renderer.scene
        size = np.zeros(3)
        mat = np.eye(3).ravel()
        for pos, radius, rgba in markers:
            if scene.ngeom >= scene.maxgeom:
                break
            size[0] = radius
            mujoco.mjv_initGeom(
                scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE, size,
                np.asarray(pos, float), mat, np.asarray(rgba, np.float32),
            )
            scene.ngeom += 1
        return self._renderer.render()

    def close(self) -> None:
        """Free the OpenGL context."""
        self._renderer.close()
