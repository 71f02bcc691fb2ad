"""Offscreen video of a climb (report Fig. 17): MuJoCo's renderer through EGL, MP4 by imageio.

A :class:`VideoRecorder` renders the scene's own MjModel from one of its cameras (``track``, a
free camera :class:`Framing` eases onto the agent's extent; ``route``, the whole wall), adds the
route, the goal and the COM as decoration geoms (:func:`decorate`) and an overlay of ticks and
holds into the frame. Frame k is the state at the first control tick with ``time >= k / fps``
(:func:`expected_frames`: ``floor(T * fps) + 1`` whatever the control rate). The MP4 is written
beside its target and renamed onto it once the recorder closes without an error
(:mod:`stick_mj.infra.atomic`). The framing, the encoder and its ``+faststart`` index, and the
render options that are off by default for a software EGL context: docs/physics.md, "Video and rerun".
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import numpy as np

from stick_mj.infra import interrupt
from stick_mj.infra.atomic import atomic_path
from stick_mj.infra.exceptions import SceneError, field_error

CAMERAS = ("track", "route")

ROUTE_RGBA = np.array([0.55, 0.55, 0.55, 1.0], dtype=np.float32)
GOAL_RGBA = np.array([1.0, 0.8, 0.0, 1.0], dtype=np.float32)
COM_RGBA = np.array([0.9, 0.1, 0.1, 1.0], dtype=np.float32)
REACHED_RGBA = np.array([0.2, 0.45, 0.95, 1.0], dtype=np.float32)
WALL_RGBA = np.array([0.60, 0.56, 0.50, 1.0], dtype=np.float32)
"""The wall's colour when textures are off."""


@dataclass(frozen=True)
class VideoOptions:
    """Size, rate and camera of the video."""

    width: int = 640
    height: int = 480
    fps: int = 30
    camera: str = "track"
    marker_radius: float = 0.02
    """Radius of the goal and COM markers, m."""
    line_width: float = 2.0
    """Width of the route lines, pixels."""
    multisample: int = 0
    """MSAA samples of the offscreen buffer (the model's default 4 is costly on llvmpipe: docs/physics.md)."""
    skybox: bool = False
    """Draw the model's skybox (the wall fills the frame, so it only costs time)."""
    textures: bool = False
    """Draw textures (the wall's checker); off, the wall is a plain colour, a cheaper frame."""
    slices: int = 8
    """Slices of spheres and capsules (stacks: half as many); MuJoCo's default 28 costs more."""
    frame_margin: float = 0.25
    """The ``track`` view's room around the agent's bodies on each side, m (docs/physics.md, Framing)."""
    frame_ease: float = 0.5
    """Time constant of the ``track`` view's easing, s."""
    route_alpha: float = 0.35
    """Opacity of the route's lines."""

    def check(self) -> None:
        for name, least in (("width", 1), ("height", 1), ("fps", 1), ("multisample", 0), ("slices", 3)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise field_error(SceneError, "video", name, value, f"must be a whole number >= {least}")
        if self.width % 2 or self.height % 2:
            raise field_error(SceneError, "video", "size", (self.width, self.height), "H.264 needs even sizes")
        if self.camera not in CAMERAS:
            raise field_error(SceneError, "video", "camera", self.camera, f"must be one of {', '.join(CAMERAS)}")
        for name, lo, hi in (("frame_margin", 0.0, 100.0), ("frame_ease", 0.0, 100.0), ("route_alpha", 0.0, 1.0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not lo <= value <= hi:
                raise field_error(SceneError, "video", name, value, f"must be a number in [{lo:g}, {hi:g}]")


@dataclass(frozen=True)
class Overlay:
    """What one frame shows beyond the model: wall-plane points (x, z) and text lines."""

    goal: tuple[float, float] | None
    com: tuple[float, float]
    reached: Sequence[tuple[float, float]] = ()
    text: Sequence[str] = ()
    marks: Sequence[tuple[tuple[float, float], float, np.ndarray]] = ()
    """Further markers: (point, radius in marker radii, RGBA)."""


def decorate(scn, route_points: np.ndarray, overlay: Overlay, plane_y: float, *, marker_radius: float = 0.02,
             line_width: float = 2.0, route_alpha: float = 1.0) -> None:
    """Add the route, reached holds, goal, COM and ``overlay.marks`` to an ``MjvScene`` as decoration geoms.

    Wall-plane points (x, z) become world points ``(x, plane_y - dy, z)``: slightly in front
    of the agent's plane (toward the cameras at -y), so markers are not hidden by the holds.
    Geoms beyond ``scn.maxgeom`` are dropped.
    """
    import mujoco

    def new_geom():
        if scn.ngeom >= scn.maxgeom:
            return None
        scn.ngeom += 1
        return scn.geoms[scn.ngeom - 1]

    def world(p: Sequence[float], dy: float) -> np.ndarray:
        return np.array([p[0], plane_y - dy, p[1]], dtype=float)

    def sphere(p: Sequence[float], radius: float, rgba: np.ndarray) -> None:
        g = new_geom()
        if g is not None:
            mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([radius, 0.0, 0.0]), world(p, 0.03),
                                np.eye(3).ravel(), np.asarray(rgba, dtype=np.float32))

    points = np.asarray(route_points, dtype=float).reshape(-1, 2)
    for a, b in zip(points[:-1], points[1:], strict=True):
        if np.allclose(a, b):
            continue
        g = new_geom()
        if g is None:
            break
        rgba = ROUTE_RGBA * np.array([1, 1, 1, route_alpha], dtype=np.float32)
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba)
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, line_width, world(a, 0.005), world(b, 0.005))
    for p in overlay.reached:
        sphere(p, 0.6 * marker_radius, REACHED_RGBA)
    if overlay.goal is not None:
        sphere(overlay.goal, 1.6 * marker_radius, GOAL_RGBA)
    sphere(overlay.com, marker_radius, COM_RGBA)
    for p, scale, rgba in overlay.marks:
        sphere(p, scale * marker_radius, rgba)


class Framing:
    """The ``track`` view as a free camera that keeps the agent's bodies filling the frame
    (docs/physics.md, Framing): the bodies of the tree the scene's ``track`` camera rides on."""

    def __init__(self, model, camera: int, options: VideoOptions):
        import mujoco

        self._mujoco = mujoco
        root = int(model.body_rootid[model.cam_bodyid[camera]])
        self.bodies = np.flatnonzero(model.body_rootid == root)
        self.tan = math.tan(math.radians(float(model.cam_fovy[camera])) / 2)
        self.aspect = options.width / options.height
        self.options = options
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.azimuth, self.camera.elevation = 90.0, 0.0  # looking +y at the wall, z up
        self._state: tuple[float, np.ndarray, float] | None = None  # time, look-at point, distance

    def target(self, data) -> tuple[np.ndarray, float]:
        """The look-at point (the middle of the bodies' box) and the distance that fits the box."""
        xpos = data.xpos[self.bodies]
        lo, hi = xpos.min(axis=0), xpos.max(axis=0)
        m = self.options.frame_margin
        half_w, half_h = 0.5 * (hi[0] - lo[0]) + m, 0.5 * (hi[2] - lo[2]) + m
        return 0.5 * (lo + hi), max(half_h / self.tan, half_w / (self.tan * self.aspect))

    def update(self, data):
        """The camera for ``data``'s state, eased from the last (the first frame: at once)."""
        look, distance = self.target(data)
        if self._state is not None:
            t0, look0, distance0 = self._state
            ease = self.options.frame_ease
            k = 1.0 if ease == 0 else 1.0 - math.exp(-max(0.0, float(data.time) - t0) / ease)
            look, distance = look0 + k * (look - look0), distance0 + k * (distance - distance0)
        self._state = (float(data.time), look, distance)
        self.camera.lookat[:] = look
        self.camera.distance = distance
        return self.camera


def expected_frames(duration: float, fps: int) -> int:
    """Frames a recorder takes over a run of ``duration`` seconds (see the module docstring)."""
    return math.floor(duration * fps + 1e-9) + 1


def frame_count(path: str | Path) -> int:
    """Decode an MP4 and count its frames (for tests and checks)."""
    import imageio.v2 as imageio

    with contextlib.closing(imageio.get_reader(str(path), format="FFMPEG")) as reader:
        return sum(1 for _ in reader)


class VideoRecorder:
    """Render frames of a running simulation into an MP4, atomically.

    Use as a context manager; call :meth:`capture` after every control tick (it renders only
    when a video frame is due) and :meth:`frame` to render one RGB image without writing.
    """

    def __init__(
        self,
        path: str | Path,
        model,
        route_points: np.ndarray,
        options: VideoOptions = VideoOptions(),
        plane_y: float = 0.0,
    ):
        options.check()
        import mujoco  # its GL backend was fixed at first import: MUJOCO_GL=egl (CLI, ./run, tests)

        self._mujoco = mujoco
        self.path = Path(path)
        self.model = model
        self.options = options
        self.plane_y = plane_y
        self.route_points = np.asarray(route_points, dtype=float).reshape(-1, 2)
        has_camera = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, options.camera) >= 0
        self._camera = options.camera if has_camera else -1  # -1: MuJoCo's free camera
        self._framing = None
        if has_camera and options.camera == "track":
            cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "track")
            if int(model.cam_mode[cam]) == int(mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM):  # the scene's, on the agent
                self._framing = Framing(model, cam, options)
        self._offwidth, self._offheight = int(model.vis.global_.offwidth), int(model.vis.global_.offheight)
        if options.width > self._offwidth or options.height > self._offheight:
            raise field_error(
                SceneError, "video", "size", (options.width, options.height),
                f"exceeds the model's offscreen buffer {self._offwidth}x{self._offheight} (visual/global offwidth)",
            )
        quality = model.vis.quality  # read once, when the GL context is made: set, make, restore
        kept = (int(quality.offsamples), int(quality.numslices), int(quality.numstacks))
        quality.offsamples, quality.numslices, quality.numstacks = (
            options.multisample, options.slices, max(2, options.slices // 2))
        try:
            try:
                self._renderer = mujoco.Renderer(model, options.height, options.width)
            except mujoco.FatalError as exc:  # no usable GL context: the MUJOCO_GL backend
                raise field_error(SceneError, "environment", "MUJOCO_GL", os.environ.get("MUJOCO_GL"),
                                  f"cannot render offscreen ({exc}); try MUJOCO_GL=egl") from None
            self._scene_option = mujoco.MjvOption()
            self._scene_option.flags[mujoco.mjtVisFlag.mjVIS_TEXTURE] = options.textures
            self._wall = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "wall")
        finally:
            quality.offsamples, quality.numslices, quality.numstacks = kept
        self._stack: contextlib.ExitStack | None = None
        self._writer = None
        self.frames = 0
        self._font = None

    # --- lifecycle --------------------------------------------------------------------------

    def __enter__(self) -> VideoRecorder:
        import imageio.v2 as imageio

        stack = contextlib.ExitStack()
        try:
            tmp = stack.enter_context(atomic_path(self.path))
            self._writer = imageio.get_writer(
                str(tmp), format="FFMPEG", fps=self.options.fps, codec="libx264", quality=6,
                pixelformat="yuv420p", macro_block_size=2, ffmpeg_log_level="error",
                output_params=["-preset", "veryfast", "-movflags", "+faststart"],
            )
            stack.callback(self._writer.close)  # LIFO: the encoder closes before the rename
        except BaseException as exc:  # unwind with the error: atomic_path must not rename a partial file
            stack.__exit__(type(exc), exc, exc.__traceback__)
            raise
        self._stack = stack
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        stack, self._stack = self._stack, None
        try:
            if stack is not None:
                stack.__exit__(exc_type, exc, tb)
        finally:
            self._renderer.close()

    def close(self) -> None:
        """Free the renderer of a recorder used only for :meth:`frame` (outside a with-block)."""
        self._renderer.close()

    # --- frames -----------------------------------------------------------------------------

    def due(self, time: float) -> bool:
        """Whether the state at simulation time ``time`` gives the next video frame."""
        return time + 1e-9 >= self.frames / self.options.fps

    def capture(self, data, overlay: Overlay) -> bool:
        """Render and append a frame if one is due at ``data.time``; return whether it did."""
        if self._writer is None:
            raise RuntimeError("VideoRecorder.capture outside its with-block")
        if not self.due(data.time):
            return False
        image = self.frame(data, overlay)
        if self.frames:
            self._writer.append_data(image)
        else:  # the first frame starts ffmpeg: a Ctrl-C inside that start orphaned an encoder,
            with interrupt.deferred():  # which wrote the file again after the clean-up removed it
                self._writer.append_data(image)
        self.frames += 1
        return True

    def frame(self, data, overlay: Overlay) -> np.ndarray:
        """One RGB frame ``(height, width, 3)`` uint8 of ``data`` with the overlay."""
        mujoco = self._mujoco
        r = self._renderer
        camera = self._camera if self._framing is None else self._framing.update(data)
        r.update_scene(data, camera=camera, scene_option=self._scene_option)
        scn = r.scene
        if not self.options.textures and self._wall >= 0:
            for k in range(scn.ngeom):
                g = scn.geoms[k]
                if g.objid == self._wall and g.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                    g.rgba = WALL_RGBA
                    break
        scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        scn.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = self.options.skybox
        decorate(scn, self.route_points, overlay, self.plane_y, marker_radius=self.options.marker_radius,
                 line_width=self.options.line_width, route_alpha=self.options.route_alpha)
        image = r.render()
        if overlay.text:
            image = self._text(image, overlay.text)
        return image

    def _text(self, image: np.ndarray, lines: Sequence[str]) -> np.ndarray:
        # white text on a black box in the top-left corner, drawn on a small canvas and
        # copied in (cheaper than converting the whole frame to PIL and back)
        from PIL import Image, ImageDraw, ImageFont

        if self._font is None:
            self._font = ImageFont.load_default(size=max(12, self.options.height // 30))
        text = "\n".join(lines)
        pad = 4
        probe = ImageDraw.Draw(Image.new("RGB", (1, 1)))
        left, top, right, bottom = probe.multiline_textbbox((pad, pad), text, font=self._font)
        h, w = image.shape[:2]
        box_w, box_h = min(w - 6, right + pad), min(h - 6, bottom + pad)
        canvas = Image.new("RGB", (box_w, box_h), (0, 0, 0))
        ImageDraw.Draw(canvas).multiline_text((pad, pad), text, fill=(255, 255, 255), font=self._font)
        out = image.copy() if not image.flags.writeable else image
        out[6:6 + box_h, 6:6 + box_w] = np.asarray(canvas)
        return out


def save_png(path: str | Path, image: np.ndarray) -> None:
    """Write one RGB frame as a PNG, atomically."""
    from PIL import Image

    with atomic_path(path) as tmp:
        Image.fromarray(image).save(tmp, format="PNG")
