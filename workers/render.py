"""Offscreen rendering of a rollout: a camera that follows the robot, frames written as GIF or MP4.

Works without a GPU through Mesa: EGL (``MUJOCO_GL=egl``, the default, Debian's ``libegl1 libegl-mesa0``) or
OSMesa (``MUJOCO_GL=osmesa``, Debian's ``libosmesa6``). mujoco.Renderer binds its GL backend once, when
mujoco is first imported, from ``MUJOCO_GL`` as it was then; this module opens its own context when the
first frame is drawn instead, so a process that imported mujoco earlier (the CLI, a test session) still
renders offscreen, and EGL falls back to OSMesa. The drawing is MuJoCo's own (mjv_updateScene, mjr_render).

A ``FrameRecorder`` is an observer for ``Task.observe``: it only reads the model and data it is shown.
"""

from __future__ import annotations

import copy
import importlib
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Self

import mujoco
import numpy as np

#: Backends tried, in order, when MUJOCO_GL names none of them.
OFFSCREEN_BACKENDS = ("egl", "osmesa")
VIDEO_SUFFIXES = (".gif", ".mp4")


class RenderError(RuntimeError):
    """Rendering is impossible here (no GL backend, a bad size or file type); the message says what to do."""


@dataclass(frozen=True)
class CameraSettings:
    """By default a tracking camera that follows ``body``'s subtree centre of mass (mjCAMERA_TRACKING).

    ``azimuth`` 0 looks along +x (where the robots walk) from behind; ``distance`` None scales with the
    robot's size. ``track = False`` gives a fixed camera aimed at ``lookat`` instead (a whole-path view).
    """

    body: str = "torso"
    distance: float | None = None
    azimuth: float = 30.0
    elevation: float = -20.0
    track: bool = True
    lookat: tuple[float, float, float] = (0.0, 0.0, 0.3)


def open_gl_context(width: int, height: int) -> tuple[Any, str]:
    """A current offscreen GL context and the backend's name: MUJOCO_GL's if set, else EGL then OSMesa."""
    wanted = os.environ.get("MUJOCO_GL", "").strip().lower()
    backends = (wanted,) if wanted in OFFSCREEN_BACKENDS else OFFSCREEN_BACKENDS
    problems = []
    for backend in backends:
        try:
            module = importlib.import_module(f"mujoco.{backend}")
            context = module.GLContext(width, height)
            context.make_current()
        except Exception as exc:  # noqa: BLE001 - any failure means: try the next backend
            problems.append(f"{backend}: {type(exc).__name__}: {exc}")
            continue
        return context, backend
    raise RenderError(
        "no offscreen OpenGL context (" + "; ".join(problems) + "). Rendering needs Mesa: EGL "
        "(apt-get install libegl1 libegl-mesa0; MUJOCO_GL=egl) or OSMesa (apt-get install libosmesa6; "
        "MUJOCO_GL=osmesa)"
    )


class OffscreenView:
    """One model drawn offscreen at a fixed size through a tracking camera.

    The fast default draws no shadows, reflections or multisampling: with Mesa's software rasteriser each
    of those costs a multiple of the frame time. ``quality`` turns all three on (the model's own settings).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        width: int,
        height: int,
        camera: CameraSettings = CameraSettings(),
        quality: bool = False,
    ) -> None:
        offwidth, offheight = model.vis.global_.offwidth, model.vis.global_.offheight
        if width > offwidth or height > offheight:
            raise RenderError(
                f"{width}x{height} is larger than the model's offscreen buffer {offwidth}x{offheight} "
                "(<visual><global offwidth=.. offheight=../> in its MJCF)"
            )
        self.model = model
        self.width, self.height = width, height
        self.context, self.backend = open_gl_context(width, height)
        self.scene = mujoco.MjvScene(model, maxgeom=10_000)
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = quality
        self.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = quality
        # The GL resources come from a copy, so that the task's cached model is never changed.
        gl_model = copy.copy(model)
        if not quality:
            gl_model.vis.quality.offsamples = 0
        self.mjr = mujoco.MjrContext(gl_model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.mjr)
        self.option = mujoco.MjvOption()
        self.camera = _tracking_camera(model, camera)
        self.viewport = mujoco.MjrRect(0, 0, width, height)
        self._pixels = np.empty((height, width, 3), dtype=np.uint8)

    def render(self, data: mujoco.MjData) -> np.ndarray:
        """The current state as an (height, width, 3) uint8 image, top row first."""
        self.context.make_current()
        mujoco.mjv_updateScene(
            self.model, data, self.option, None, self.camera, mujoco.mjtCatBit.mjCAT_ALL, self.scene
        )
        mujoco.mjr_render(self.viewport, self.scene, self.mjr)
        mujoco.mjr_readPixels(self._pixels, None, self.viewport, self.mjr)
        return np.flipud(self._pixels).copy()

    def close(self) -> None:
        self.mjr.free()
        self.context.free()


def _tracking_camera(model: mujoco.MjModel, settings: CameraSettings) -> mujoco.MjvCamera:
    try:
        body = model.body(settings.body).id
    except KeyError:
        body = 1 if model.nbody > 1 else 0
    camera = mujoco.MjvCamera()
    if settings.track:
        camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        camera.trackbodyid = body
    else:
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.lookat[:] = settings.lookat
    camera.distance = settings.distance if settings.distance is not None else _robot_distance(model, body)
    camera.azimuth = settings.azimuth
    camera.elevation = settings.elevation
    return camera


def _robot_distance(model: mujoco.MjModel, body: int) -> float:
    """A camera distance that shows the whole robot with room around it: about 5 robot radii."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    root = model.body_rootid[body]
    in_robot = [g for g in range(model.ngeom) if model.body_rootid[model.geom_bodyid[g]] == root]
    if not in_robot:
        return 2.0
    centre = data.subtree_com[root]
    radius = max(float(np.linalg.norm(data.geom_xpos[g] - centre)) + model.geom_rbound[g] for g in in_robot)
    return max(0.6, 5.0 * radius)


class FrameRecorder:
    """An observer that draws every frame it is shown; use it as a context manager, or call ``close``.

    Frames go to ``sink`` (a ``VideoFile.append``) if given, else they are kept in ``frames``. It never
    raises inside a rollout: the first error stops recording and is kept in ``error``, so a broken GL setup
    cannot be mistaken for a failed trial; ``check`` raises it afterwards.
    """

    def __init__(
        self,
        width: int = 320,
        height: int = 240,
        camera: CameraSettings = CameraSettings(),
        quality: bool = False,
        sink: Callable[[np.ndarray], None] | None = None,
    ) -> None:
        self.width, self.height = width, height
        self.camera = camera
        self.quality = quality
        self.sink = sink
        self.frames: list[np.ndarray] = []
        self.times: list[float] = []
        self.error: Exception | None = None
        self._view: OffscreenView | None = None

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        if self.error is not None:
            return
        try:
            if self._view is None:
                self._view = OffscreenView(model, self.width, self.height, self.camera, self.quality)
            frame = self._view.render(data)
            if self.sink is not None:
                self.sink(frame)
            else:
                self.frames.append(frame)
            self.times.append(float(data.time))
        except Exception as exc:  # noqa: BLE001 - kept and raised by check(), after the rollout
            self.error = exc

    @property
    def count(self) -> int:
        """Frames drawn so far."""
        return len(self.times)

    @property
    def backend(self) -> str | None:
        return self._view.backend if self._view is not None else None

    def check(self) -> None:
        """Raise the error that stopped recording, if any."""
        if isinstance(self.error, RenderError):
            raise self.error
        if self.error is not None:
            raise RenderError(f"rendering failed: {type(self.error).__name__}: {self.error}") from self.error

    def close(self) -> None:
        if self._view is not None:
            self._view.close()
            self._view = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class VideoFile:
    """A ``.gif`` (Pillow) or ``.mp4`` (H.264 through imageio-ffmpeg) written frame by frame.

    An MP4 streams to ffmpeg; a GIF keeps each frame only as its palette image (one byte a pixel) until
    ``close``, so a long replay never holds its RGB frames in memory.
    """

    def __init__(self, path: str | Path, fps: float) -> None:
        check_video_path(path)
        self.path = Path(path)
        self.fps = fps
        self.count = 0
        self._gif: list[Any] = []
        self._mp4: Any = None

    def append(self, frame: np.ndarray) -> None:
        if self.path.suffix.lower() == ".gif":
            from PIL import Image

            # Octree keeps small saturated regions (a distant beacon) that median cut merges into the floor.
            self._gif.append(Image.fromarray(frame).quantize(colors=256, method=Image.Quantize.FASTOCTREE))
        else:
            if self._mp4 is None:
                import imageio.v2 as imageio

                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._mp4 = imageio.get_writer(
                    self.path, fps=self.fps, codec="libx264", quality=7, macro_block_size=8
                )
            self._mp4.append_data(frame)
        self.count += 1

    def close(self) -> Path:
        """Finish the file and return its path; refuses a video without frames."""
        if self._mp4 is not None:
            self._mp4.close()
            self._mp4 = None
        if self._gif:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            first, *rest = self._gif
            first.save(
                self.path, save_all=True, append_images=rest, duration=round(1000.0 / self.fps), loop=0
            )
            self._gif = []
        if self.count == 0:
            raise RenderError(f"{self.path}: no frame was rendered")
        return self.path


def write_video(frames: list[np.ndarray], path: str | Path, fps: float) -> Path:
    """Write frames as ``.gif`` or ``.mp4`` (see VideoFile); returns the path."""
    video = VideoFile(path, fps)
    for frame in frames:
        video.append(frame)
    return video.close()


def check_video_path(path: str | Path) -> None:
    """Refuse a video file type that VideoFile cannot write, before any simulation runs."""
    suffix = Path(path).suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise RenderError(f"{path}: unknown video type {suffix or '(none)'!r}; use .gif or .mp4")
