"""MP4 videos of simulated trials, rendered offscreen from a scene camera.

Rendering needs an offscreen OpenGL context: set ``MUJOCO_GL=egl`` (or ``osmesa``)
before MuJoCo is first imported; :func:`ensure_offscreen_gl` does so when the variable
is unset. Encoding is H.264 (libx264, yuv420p) through PyAV, in-process, one thread
per writer so a worker pool keeps one core per worker.

Frames are taken once per control period, so a video plays at ``1 / ctrl_dt`` frames
per second (10 fps) in real time. Shadows and reflections are switched off: with Mesa's
software renderer they cost ~5x the rest of the frame (measured: 640x480 with shadows
~340 ms, without ~70 ms). Rendering only reads ``mjData``; it never changes a trial.

Nothing here is imported unless a video is asked for (PyAV and a GL context are heavy).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from egospeedup.errors import UsageError

#: Frame size in pixels (MuJoCo's default offscreen buffer is 640 x 480).
WIDTH, HEIGHT = 640, 480
#: x264 constant-rate factor: 0 lossless ... 51 worst; 23 is x264's default.
CRF = 23
#: Seconds the last frame is held, with a band showing the outcome.
HOLD_S = 1.0
#: Outcome band colours (RGB) and height in pixels.
SUCCESS_RGB = (40, 170, 60)
FAILURE_RGB = (200, 40, 40)
BAND_PX = 14


def ensure_offscreen_gl() -> None:
    """Choose EGL for MuJoCo's offscreen rendering unless the user chose a backend."""
    os.environ.setdefault("MUJOCO_GL", "egl")


def outcome_band(frame: np.ndarray, success: bool) -> np.ndarray:
    """A copy of ``frame`` (H, W, 3) uint8 with a coloured band along its top edge."""
    out = frame.copy()
    out[:BAND_PX] = SUCCESS_RGB if success else FAILURE_RGB
    return out


class TrialVideo:
    """Render one camera of a running simulation and encode it to an MP4 file.

    Usage: ``v = TrialVideo(model, path, fps)``, then ``v.capture(data)`` after every
    control step, and ``v.close(success)`` at the end (``v.abort()`` on error).

    Raises:
        UsageError: if no offscreen GL context can be created or the encoder is missing.
    """

    def __init__(
        self,
        model,
        path: str | Path,
        fps: float,
        camera: str = "workspace",
        width: int = WIDTH,
        height: int = HEIGHT,
    ) -> None:
        import mujoco

        av = _import_av()
        self._renderer = _renderer(model, height, width)
        flags = self._renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self._camera = camera
        self._fps = fps
        self.path = Path(path)
        self._container = av.open(str(self.path), mode="w", format="mp4")
        self._stream = self._container.add_stream("libx264", rate=round(fps))
        self._stream.width, self._stream.height = width, height
        self._stream.pix_fmt = "yuv420p"
        self._stream.thread_count = 1
        self._stream.options = {"crf": str(CRF), "preset": "veryfast"}
        self._av = av
        self._last: np.ndarray | None = None
        self.frames = 0

    def capture(self, data) -> None:
        """Render the camera's view of ``data`` and append it as one frame."""
        self._renderer.update_scene(data, camera=self._camera)
        # update_scene rebuilds the scene but keeps its flags; render() returns a new array.
        self._write(self._renderer.render())

    def _write(self, rgb: np.ndarray) -> None:
        frame = self._av.VideoFrame.from_ndarray(rgb, format="rgb24")
        for packet in self._stream.encode(frame):
            self._container.mux(packet)
        self._last = rgb
        self.frames += 1

    def close(self, success: bool) -> None:
        """Hold the last frame for :data:`HOLD_S` with the outcome band, flush, close."""
        if self._last is not None:
            last = outcome_band(self._last, success)
            for _ in range(max(1, round(HOLD_S * self._fps))):
                self._write(last)
        for packet in self._stream.encode():
            self._container.mux(packet)
        self._container.close()
        self._renderer.close()

    def abort(self) -> None:
        """Close without finishing; remove the partial file."""
        try:
            self._container.close()
        finally:
            self._renderer.close()
            self.path.unlink(missing_ok=True)


def _import_av():
    try:
        import av
    except ImportError as e:  # a broken install, not bad input
        raise UsageError(f"--video needs PyAV (pip install av): {e}") from None
    return av


def _renderer(model, height: int, width: int):
    import mujoco

    try:
        return mujoco.Renderer(model, height, width)
    except Exception as e:  # MuJoCo raises plain Exceptions for GL failures
        raise UsageError(
            "--video needs offscreen OpenGL; set MUJOCO_GL=egl or MUJOCO_GL=osmesa "
            "before MuJoCo is first imported in the process "
            f"(MUJOCO_GL={os.environ.get('MUJOCO_GL', 'unset')}): {e}"
        ) from None


def check_offscreen(model) -> None:
    """Fail early, with one clear error, where videos cannot be made.

    Raises:
        UsageError: if PyAV is missing or no offscreen GL context can be created.
    """
    _import_av()
    _renderer(model, 16, 16).close()


def file_label(label: str) -> str:
    """A method label made safe for a file name."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in label).strip(".") or "run"


def install_videos(staging: Path, target: Path) -> None:
    """Replace ``target`` (the previous videos, if any) by the finished ``staging`` folder."""
    import shutil

    umask = os.umask(0)
    os.umask(umask)
    staging.chmod(0o777 & ~umask)  # mkdtemp made it private
    old = None
    if target.exists():
        old = target.with_name(f".{target.name}.old.{os.getpid()}")
        os.replace(target, old)
    os.replace(staging, target)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
