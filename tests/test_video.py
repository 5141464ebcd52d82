"""`eval --video`: MP4 files of closed-loop trials, rendered offscreen.

Rendering needs an offscreen GL context, which MuJoCo picks when it is first imported,
so these checks run in a subprocess with MUJOCO_GL=egl and skip where none can be made.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

ENV = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}


def _python(code: str, timeout: int = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=ENV, timeout=timeout
    )


def _skip_without_gl(res: subprocess.CompletedProcess) -> None:
    if res.returncode != 0 and "offscreen OpenGL" in res.stderr:
        pytest.skip("no offscreen GL here: " + res.stderr.strip().splitlines()[-1])


def test_trial_video_frames_and_outcome_band(tmp_path):
    """Each capture is one frame; close() holds the last with a green (success) band."""
    path = tmp_path / "t.mp4"
    code = f"""
import av, numpy as np
from egospeedup.errors import UsageError
from egospeedup.sim.env import UR5eEnv
from egospeedup.sim.tasks import eval_configs
from egospeedup.eval.video import TrialVideo, HOLD_S, BAND_PX, SUCCESS_RGB
env = UR5eEnv('block'); env.reset_to(eval_configs('block', 1)[0])
before = env.get_state().copy()
try:
    v = TrialVideo(env.model, {str(path)!r}, fps=10)
except UsageError as e:
    raise SystemExit('offscreen OpenGL: ' + str(e))
for _ in range(5):
    v.capture(env.data)
assert (env.get_state() == before).all(), 'rendering changed the simulation'
v.close(True)
frames = [f.to_ndarray(format='rgb24') for f in av.open({str(path)!r}).decode(video=0)]
band = frames[-1][: BAND_PX - 4].reshape(-1, 3).mean(0)
print('N', len(frames), 'STD', frames[0].std(), 'BAND', *band.round().astype(int))
"""
    res = _python(code)
    if res.returncode != 0 and "offscreen OpenGL" in res.stdout + res.stderr:
        pytest.skip("no offscreen GL here")
    assert res.returncode == 0, res.stderr
    words = res.stdout.split()
    assert int(words[words.index("N") + 1]) == 5 + 10  # 5 captures + 1 s held at 10 fps
    assert float(words[words.index("STD") + 1]) > 1.0  # a picture, not a blank frame
    i = words.index("BAND")
    r, g, b = (int(x) for x in words[i + 1 : i + 4])
    assert g > 120 and r < 90 and b < 110  # ≈ SUCCESS_RGB after yuv420 compression


def test_video_needs_output_and_not_replay(tiny_run, cli, tmp_path):
    from egospeedup.errors import UsageError
    from egospeedup.eval.runner import EvalConfig, evaluate_runs

    with pytest.raises(UsageError, match="-o REPORT_DIR"):  # the CLI always has a folder
        evaluate_runs([tiny_run / "run"], EvalConfig("block", video=1), None)
    rc, _, err = cli("eval", "--replay", tmp_path / "x.h5", "--video", 1, "-o", tmp_path / "r")
    assert rc == 2 and "--replay" in err and not (tmp_path / "r").exists()
    rc, _, err = cli("eval", tiny_run / "run", "--task", "block", "--video", -1)
    assert rc == 2 and "--video" in err


@pytest.mark.slow
def test_eval_video_end_to_end(tiny_run, tmp_path):
    """`eval --video 1` writes one decodable MP4 per run and does not change the trials."""
    out = tmp_path / "rep"
    res = subprocess.run(
        [
            *(sys.executable, "-m", "egospeedup", "eval", str(tiny_run / "run")),
            *("--task", "block", "--trials", "2", "--video", "1", "--workers", "2", "-o", str(out)),
        ],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=600,
    )
    _skip_without_gl(res)
    assert res.returncode == 0, res.stderr
    rep = json.loads((out / "eval.json").read_text())
    videos = [t["video"] for t in rep["trials"]]
    assert videos == ["videos/run_c000_s0.mp4", None]
    assert sorted(p.name for p in (out / "videos").iterdir()) == ["run_c000_s0.mp4"]
    assert not list(out.glob(".videos.*"))
    check = _python(
        f"import av; c = av.open({str(out / videos[0])!r}); "
        "print(sum(1 for _ in c.decode(video=0)))"
    )
    assert int(check.stdout) == rep["trials"][0]["steps"] + 1 + 10
    from egospeedup.eval.runner import EvalConfig, evaluate_runs

    plain = evaluate_runs([tiny_run / "run"], EvalConfig("block", trials=2))
    key = lambda r: [(t["success"], t["time"], t["failure"], t["steps"]) for t in r["trials"]]
    assert key(plain) == key(rep)
