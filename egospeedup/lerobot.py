"""LeRobot datasets in and out: ``import-lerobot`` and ``export-lerobot``.

The published on-disk format is followed exactly (LeRobot's ``datasets/utils.py`` and
``lerobot_dataset.py``), without depending on the ``lerobot`` package: parquet through
pyarrow, videos through PyAV. Both are imported here only, so ``tempo`` and ``retime``
never load them.

**v3.0** (``meta/info.json`` ``codebase_version: "v3.0"``): frames of many episodes per
``data/chunk-XXX/file-XXX.parquet``; one row per episode in
``meta/episodes/chunk-XXX/file-XXX.parquet`` (``dataset_from_index``/``to_index``, the data
and video file of the episode, its ``from_timestamp``/``to_timestamp`` in the video);
``meta/tasks.parquet`` (task string as the index, ``task_index``); ``meta/stats.json``.
**v2.1** (and v2.0): one parquet per episode at ``data_path`` (``episode_chunk``,
``episode_index``), ``meta/episodes.jsonl``, ``meta/tasks.jsonl``, one MP4 per episode.

Name mapping (reversible): a numeric feature ``observation.<name>`` becomes
``obs/<name>`` (``observation.state`` -> ``obs/state``), ``action`` becomes ``actions``;
the original feature names, shapes, dtypes and ``names`` are kept as JSON in the
``/data`` attribute ``lerobot_features``, the task strings in ``lerobot_tasks``, and
export maps them back.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from egospeedup.errors import InputError, UsageError

VERSIONS = ("v2.0", "v2.1", "v3.0")
"""The codebase_version values this module reads (it writes v3.0)."""
OBS_PREFIX = "observation."
CAMERA_DTYPES = ("video", "image")
FRAME_COLUMNS = ("timestamp", "frame_index", "episode_index", "index", "task_index")
"""Bookkeeping columns of every frame (not features of the robot)."""
CHUNKS_SIZE = 1000
"""Files per chunk folder (LeRobot's DEFAULT_CHUNK_SIZE)."""
V3_DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
V3_VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
V3_EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"


def obs_name(feature: str) -> str:
    """``observation.state`` -> ``state`` (the obs/ key of a feature)."""
    return feature[len(OBS_PREFIX) :] if feature.startswith(OBS_PREFIX) else feature


def feature_name(obs_key: str) -> str:
    """``state`` -> ``observation.state`` (the inverse of :func:`obs_name`)."""
    return obs_key if obs_key.startswith(OBS_PREFIX) else OBS_PREFIX + obs_key


# ----------------------------------------------------------------------------- reading
@dataclass(frozen=True)
class Episode:
    index: int
    length: int
    tasks: list[str]
    data_file: Path
    videos: dict[str, tuple[Path, float, float]]
    """camera feature -> (file, from_timestamp, to_timestamp)."""
    source: str | None = None
    """The robot file's episode name export-lerobot recorded (``egospeedup/source_episode``)."""
    boundaries: tuple[int, ...] | None = None
    """Its phase boundaries in frames (``egospeedup/phase_boundaries``)."""


def _info(root: Path) -> dict:
    path = root / "meta" / "info.json"
    if not root.is_dir():
        what = "is a file" if root.is_file() else "no such folder"
        raise InputError(root, "", f"{what}; expected a LeRobot dataset folder (meta/info.json)")
    if not path.is_file():
        raise InputError(root, "", "is not a LeRobot dataset: it has no meta/info.json")
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(path, "", f"not valid JSON ({exc})") from None
    version = info.get("codebase_version")
    if version not in VERSIONS:
        raise InputError(
            path,
            "codebase_version",
            f"{version!r} is not supported; expected one of {', '.join(VERSIONS)}",
        )
    for key in ("fps", "features"):
        if key not in info:
            raise InputError(path, "", f"has no {key!r}; expected LeRobot's info.json fields")
    return info


def _read_parquet(path: Path, columns: list[str] | None = None):
    import pyarrow as pa
    import pyarrow.parquet as pq

    if not path.is_file():
        raise InputError(path, "", "no such file; the dataset lists it but it is missing")
    try:
        return pq.read_table(path, columns=columns)
    except (pa.ArrowInvalid, OSError) as exc:
        raise InputError(path, "", f"not a readable parquet file ({exc})") from None
    except KeyError as exc:
        raise InputError(path, "", f"has no column {exc}") from None


def _episodes(root: Path, info: dict) -> list[Episode]:
    version = info["codebase_version"]
    cams = [k for k, f in info["features"].items() if f.get("dtype") in CAMERA_DTYPES]
    out = []
    if version == "v3.0":
        files = sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
        if not files:
            raise InputError(
                root, "meta/episodes", "has no chunk-*/file-*.parquet; expected the episodes table"
            )
        for f in files:
            rows = _read_parquet(f).to_pylist()
            for r in rows:
                try:
                    data = root / info.get("data_path", V3_DATA_PATH).format(
                        chunk_index=int(r["data/chunk_index"]), file_index=int(r["data/file_index"])
                    )
                    vids = {
                        k: (
                            root
                            / info.get("video_path", V3_VIDEO_PATH).format(
                                video_key=k,
                                chunk_index=int(r[f"videos/{k}/chunk_index"]),
                                file_index=int(r[f"videos/{k}/file_index"]),
                            ),
                            float(r[f"videos/{k}/from_timestamp"]),
                            float(r[f"videos/{k}/to_timestamp"]),
                        )
                        for k in cams
                        if info["features"][k]["dtype"] == "video"
                        and f"videos/{k}/chunk_index" in r
                    }
                    out.append(
                        Episode(
                            int(r["episode_index"]),
                            int(r["length"]),
                            list(r.get("tasks") or []),
                            data,
                            vids,
                            *_recorded(r),
                        )
                    )
                except KeyError as exc:
                    raise InputError(
                        f, f"episode {r.get('episode_index')}", f"has no column {exc}"
                    ) from None
    else:
        path = root / "meta" / "episodes.jsonl"
        if not path.is_file():
            raise InputError(root, "", f"is a {version} dataset without meta/episodes.jsonl")
        chunks = int(info.get("chunks_size", CHUNKS_SIZE))
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if not line.strip():
                continue
            try:
                r = json.loads(line)
                ep = int(r["episode_index"])
                c = ep // chunks
                data = root / info["data_path"].format(episode_chunk=c, episode_index=ep)
                vids = {
                    k: (
                        root
                        / info["video_path"].format(episode_chunk=c, video_key=k, episode_index=ep),
                        0.0,
                        float("inf"),
                    )
                    for k in cams
                    if info["features"][k]["dtype"] == "video" and info.get("video_path")
                }
                out.append(
                    Episode(
                        ep, int(r["length"]), list(r.get("tasks") or []), data, vids, *_recorded(r)
                    )
                )
            except (json.JSONDecodeError, KeyError, ValueError) as exc:
                raise InputError(path, f"line {n}", f"not an episode record ({exc})") from None
    if not out:
        raise InputError(root, "", "lists no episodes")
    return sorted(out, key=lambda e: e.index)


SOURCE_EPISODE = "egospeedup/source_episode"
PHASE_BOUNDARIES = "egospeedup/phase_boundaries"
"""Columns export-lerobot adds to each episode's row: the robot file's episode name and
its phase boundaries in frames (LeRobot ignores columns it does not know)."""


def _recorded(row: dict) -> tuple[str | None, tuple[int, ...] | None]:
    """(source episode name, phase boundaries) an episode row records, None where not."""
    name, b = row.get(SOURCE_EPISODE), row.get(PHASE_BOUNDARIES)
    return (
        str(name) if name is not None else None,
        tuple(int(x) for x in b) if b is not None else None,
    )


def _column(table, name: str, path: Path, shape: tuple[int, ...]) -> np.ndarray:
    """A feature column as (N, *shape) float32/float64; checks the per-frame shape."""
    col = table.column(name).to_pylist()
    try:
        arr = np.asarray(col, dtype=np.float64)
    except (ValueError, TypeError):
        raise InputError(
            path, f"column {name!r}", f"ragged or non-numeric values; expected shape {list(shape)}"
        ) from None
    want = tuple(int(s) for s in shape)
    got = arr.shape[1:]
    if got != want and not (want == (1,) and got == ()):
        raise InputError(
            path, f"column {name!r}", f"frames have shape {list(got)}, info.json says {list(want)}"
        )
    return arr.reshape(len(arr), *want)


@dataclass(frozen=True)
class ImportSummary:
    path: Path
    episodes: int
    frames: int
    obs_keys: list[str]
    skipped_cameras: list[str]


def import_lerobot(
    dataset: str | Path, out_path: str | Path, *, images: bool = False, progress: bool = False
) -> ImportSummary:
    """A local LeRobot dataset (v3.0, v2.1) -> a robot file of this tool's contract.

    One ``/data/<name>`` per episode in episode order: the robot file's episode name that
    ``export-lerobot`` recorded, else ``demo_<episode_index>``; ``actions`` from
    ``action``; ``obs/<name>`` per numeric ``observation.*`` feature (a feature that
    export concatenated from several keys, ``--state``/``--env-state``, is split back into
    them), and per camera with ``images`` (decoded to uint8 (T, H, W, 3)); ``next_obs``;
    ``phase_boundaries`` and ``/data`` ``phase_names`` where export recorded them;
    ``/data`` ``fps``, ``total``, ``env_args`` (the source's, where recorded),
    ``lerobot_features``, ``lerobot_tasks``, ``lerobot_source`` (with ``robot_type``);
    robomimic's ``num_samples`` and ``mask/train``. Frames are ordered by
    ``frame_index`` within each episode.

    Raises:
        InputError: not a LeRobot folder, an unknown version, a listed episode whose
            files are missing, a feature of unexpected shape, a missing video with images,
            recorded names or boundaries that do not fit the episodes.
        UsageError: the output exists.
    """
    from egospeedup.atomic import atomic_output
    from egospeedup.display import progress_bar
    from egospeedup.episodes import validate_boundaries

    root, out_path = Path(dataset), Path(out_path)
    if out_path.exists():
        raise UsageError(f"{out_path} already exists; choose another output or remove it")
    info = _info(root)
    info_path = root / "meta" / "info.json"
    feats = info["features"]
    if "action" not in feats:
        raise InputError(info_path, "features", "has no 'action' feature")
    ours = info.get("egospeedup") or {}
    numeric = [
        k
        for k, f in feats.items()
        if k.startswith(OBS_PREFIX)
        and f.get("dtype") not in CAMERA_DTYPES
        and k not in FRAME_COLUMNS
    ]
    cams = [k for k, f in feats.items() if f.get("dtype") in CAMERA_DTYPES]
    episodes = _episodes(root, info)
    names = _episode_names(root, episodes)
    tasks = _tasks(root, info)
    parts = _split_features(info_path, feats, numeric, ours.get("groups") or {})
    keys = {k: obs_name(k) for k in (cams if images else [])}
    fmap = {f: "obs/" + k for f, k in keys.items()}
    kept = {f: feats[f] for f in keys}
    for feature, pieces in parts.items():
        for key, lo, hi in pieces:
            fmap[feature_name(key) if len(pieces) > 1 else feature] = "obs/" + key
            kept[feature_name(key) if len(pieces) > 1 else feature] = _sub_feature(
                feats[feature], lo, hi
            )
    phase_names = ours.get("phase_names")
    cache: dict[Path, object] = {}
    with atomic_output(out_path) as tmp, h5py.File(tmp, "w") as f:
        data = f.create_group("data")
        total = 0
        with progress_bar(len(episodes), "import", "ep", progress) as bar:
            for ep, name in zip(episodes, names):
                if ep.data_file not in cache:
                    cache.clear()  # one data file in memory at a time (episodes are in order)
                    cache[ep.data_file] = _read_parquet(ep.data_file)
                table = cache[ep.data_file]
                rows = _episode_rows(table, ep, ep.data_file)
                t = table.take(rows)
                g = data.create_group(name)
                act = _column(t, "action", ep.data_file, feats["action"]["shape"])
                g.create_dataset("actions", data=act.reshape(len(act), -1).astype(np.float32))
                obs = {}
                for k, pieces in parts.items():
                    v = _column(t, k, ep.data_file, feats[k]["shape"])
                    v = v.reshape(len(v), -1).astype(np.float32)
                    for key, lo, hi in pieces:
                        obs[key] = v[:, lo:hi]
                if images:
                    for k in cams:
                        obs[keys[k]] = _camera_frames(root, info, ep, k, t)
                for k, v in obs.items():
                    g.create_dataset(f"obs/{k}", data=v)
                    g.create_dataset(f"next_obs/{k}", data=np.concatenate([v[1:], v[-1:]]))
                T = len(act)
                if ep.boundaries is not None:
                    b = np.asarray(ep.boundaries, dtype=np.int64)
                    validate_boundaries(
                        ep.data_file,
                        f"episode {ep.index} ({PHASE_BOUNDARIES})",
                        b,
                        T,
                        len(phase_names) if phase_names else None,
                    )
                    g.attrs["phase_boundaries"] = b
                g.attrs["num_samples"] = T
                g.attrs["lerobot_tasks"] = json.dumps(ep.tasks)
                total += T
                bar.update(1)
        data.attrs["fps"] = float(info["fps"])
        data.attrs["total"] = total
        if phase_names:
            data.attrs["phase_names"] = np.array(
                [str(x) for x in phase_names], dtype=h5py.string_dtype()
            )
        env_args = ours.get("env_args") or {
            "env_name": f"lerobot:{info.get('robot_type') or 'unknown'}",
            "type": 0,
            "env_kwargs": {},
        }
        data.attrs["env_args"] = json.dumps(env_args)
        data.attrs["lerobot_features"] = json.dumps(
            {"map": fmap | {"action": "actions"}, "features": {**feats, **kept}}
        )
        data.attrs["lerobot_tasks"] = json.dumps(tasks)
        data.attrs["lerobot_source"] = json.dumps(
            {
                "path": str(root),
                "codebase_version": info["codebase_version"],
                "robot_type": info.get("robot_type"),
            }
        )
        f.create_dataset("mask/train", data=np.array([n.encode() for n in names], dtype="S"))
    obs_keys = sorted([k for p in parts.values() for k, _, _ in p] + list(keys.values()))
    return ImportSummary(out_path, len(episodes), total, obs_keys, [] if images else cams)


def _episode_names(root: Path, episodes: list[Episode]) -> list[str]:
    """The robot file's episode names export recorded, where every episode has one and
    they are distinct; else ``demo_<episode_index>``."""
    recorded = [e.source for e in episodes]
    if any(n is None for n in recorded):
        return [f"demo_{e.index}" for e in episodes]
    bad = [n for n in recorded if not n or "/" in n or recorded.count(n) > 1]
    if bad:
        raise InputError(
            root,
            SOURCE_EPISODE,
            f"episode names {sorted(set(bad))} are empty, hold '/' or repeat; expected one "
            "distinct HDF5 group name per episode",
        )
    return [str(n) for n in recorded]


def _split_features(
    info_path: Path, feats: dict, numeric: list[str], groups: dict
) -> dict[str, list[tuple[str, int, int]]]:
    """Numeric feature -> the obs keys it becomes, as ``(key, lo, hi)`` column ranges: a
    feature that export concatenated (info.json ``egospeedup.groups``: ``[[key, width],
    ...]``) splits back into its keys, every other one is ``obs/<name>`` whole.

    Raises:
        InputError: a recorded group whose widths do not add up to the feature's.
    """
    out = {}
    for k in numeric:
        width = int(np.prod(feats[k].get("shape") or [1]))
        pieces = groups.get(k)
        if not pieces:
            out[k] = [(obs_name(k), 0, width)]
            continue
        try:
            widths = [int(w) for _, w in pieces]
        except (TypeError, ValueError):
            raise InputError(
                info_path, f"egospeedup.groups.{k}", "expected [[key, width], ...]"
            ) from None
        if sum(widths) != width:
            raise InputError(
                info_path,
                f"egospeedup.groups.{k}",
                f"widths {widths} add up to {sum(widths)}; the feature has {width}",
            )
        edges = np.cumsum([0, *widths])
        out[k] = [(str(key), int(edges[i]), int(edges[i + 1])) for i, (key, _) in enumerate(pieces)]
    return out


def _sub_feature(feature: dict, lo: int, hi: int) -> dict:
    """The feature record of columns ``lo:hi`` of a (concatenated) feature."""
    names = feature.get("names")
    width = int(np.prod(feature.get("shape") or [1]))
    sub = names[lo:hi] if isinstance(names, list) and len(names) == width else None
    if hi - lo == width:
        return feature
    return {"dtype": feature.get("dtype", "float32"), "shape": [hi - lo], "names": sub}


def _episode_rows(table, ep: Episode, path: Path) -> np.ndarray:
    for col in ("episode_index", "frame_index"):
        if col not in table.column_names:
            raise InputError(path, "", f"has no {col!r} column")
    e = np.asarray(table.column("episode_index").to_numpy())
    rows = np.nonzero(e == ep.index)[0]
    if len(rows) == 0:
        raise InputError(
            path, f"episode {ep.index}", "is listed in the metadata but has no frames here"
        )
    frame = np.asarray(table.column("frame_index").to_numpy())[rows]
    rows = rows[np.argsort(frame, kind="stable")]
    if len(rows) != ep.length:
        raise InputError(
            path, f"episode {ep.index}", f"has {len(rows)} frames; the metadata says {ep.length}"
        )
    return rows


def _tasks(root: Path, info: dict) -> dict[str, str]:
    """task_index -> task string (v3: meta/tasks.parquet, v2: meta/tasks.jsonl)."""
    if info["codebase_version"] == "v3.0":
        path = root / "meta" / "tasks.parquet"
        if not path.is_file():
            return {}
        t = _read_parquet(path)
        cols = t.column_names
        idx = t.column("task_index").to_pylist()
        name_col = "task" if "task" in cols else next((c for c in cols if c != "task_index"), None)
        names = t.column(name_col).to_pylist() if name_col else [str(i) for i in idx]
        return {str(i): str(n) for i, n in zip(idx, names)}
    path = root / "meta" / "tasks.jsonl"
    if not path.is_file():
        return {}
    out = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.strip():
            r = json.loads(line)
            out[str(r["task_index"])] = str(r["task"])
    return out


def _camera_frames(root: Path, info: dict, ep: Episode, key: str, table) -> np.ndarray:
    feat = info["features"][key]
    if feat["dtype"] == "image":  # PNG bytes in the parquet file
        import io

        from PIL import Image

        cells = table.column(key).to_pylist()
        frames = []
        for c in cells:
            raw = c.get("bytes") if isinstance(c, dict) else c
            if raw is None:
                path = root / c.get("path", "")
                if not path.is_file():
                    raise InputError(path, f"episode {ep.index}", f"image of {key!r} is missing")
                raw = path.read_bytes()
            frames.append(np.asarray(Image.open(io.BytesIO(raw)).convert("RGB")))
        return np.stack(frames).astype(np.uint8)
    if key not in ep.videos:
        raise InputError(root, f"episode {ep.index}", f"has no video entry for {key!r}")
    path, t0, t1 = ep.videos[key]
    if not path.is_file():
        raise InputError(
            path, f"episode {ep.index}", f"video of {key!r} is missing (needed by --images)"
        )
    import av

    fps = float(info["fps"])
    frames = []
    with av.open(str(path)) as c:
        stream = c.streams.video[0]
        for fr in c.decode(stream):
            ts = float(fr.pts * stream.time_base) if fr.pts is not None else len(frames) / fps
            if ts < t0 - 0.5 / fps:
                continue
            if ts >= t1 - 0.5 / fps or len(frames) >= ep.length:
                break
            frames.append(fr.to_ndarray(format="rgb24"))
    if len(frames) != ep.length:
        raise InputError(
            path,
            f"episode {ep.index}",
            f"holds {len(frames)} frames of {key!r}; expected {ep.length}",
        )
    return np.stack(frames).astype(np.uint8)


# ----------------------------------------------------------------------------- writing
@dataclass(frozen=True)
class ExportSummary:
    path: Path
    episodes: int
    frames: int
    source_frames: int
    videos: list[str]


STATE = OBS_PREFIX + "state"
ENV_STATE = OBS_PREFIX + "environment_state"
"""LeRobot's standard low-dimensional inputs: the robot's state and the environment's
(e.g. object poses). Its stock policies read these two keys (ACT and Diffusion Policy
need images or ``observation.environment_state`` beside ``observation.state``)."""


def _feature_groups(
    numeric: list[str], fname: dict[str, str], state: tuple[str, ...], env: tuple[str, ...]
) -> dict[str, list[str]]:
    """Output feature -> the obs keys concatenated into it: ``state`` into :data:`STATE`,
    ``env`` into :data:`ENV_STATE`, every other numeric key alone.

    Raises:
        UsageError: an unknown or repeated key, or a group that would replace a feature.
    """
    chosen = [*state, *env]
    unknown = [k for k in chosen if k not in numeric]
    if unknown:
        raise UsageError(
            f"--state/--env-state name {', '.join(unknown)}, not a numeric observation; "
            f"expected some of {', '.join(numeric) or 'none'}"
        )
    twice = sorted({k for k in chosen if chosen.count(k) > 1})
    if twice:
        raise UsageError(f"--state/--env-state name {', '.join(twice)} more than once")
    out = {fname[k]: [k] for k in numeric if k not in chosen}
    for target, keys in ((STATE, state), (ENV_STATE, env)):
        if not keys:
            continue
        if target in out:
            raise UsageError(
                f"the file already has a feature {target} (obs/{out[target][0]}); leave it out "
                f"of --state/--env-state or let it be {target}"
            )
        out[target] = list(keys)
    return out


def export_lerobot(
    retimed: str | Path,
    out_dir: str | Path,
    *,
    task: str | None = None,
    state: tuple[str, ...] = (),
    env_state: tuple[str, ...] = (),
    robot_type: str | None = None,
    fps: float | None = None,
    progress: bool = False,
) -> ExportSummary:
    """A retimed robot file -> a LeRobot v3.0 dataset resampled in time by its tempo.

    Frame k of an episode sits at the instant ``s_k`` of the walk ``retime --resample``
    takes too (:func:`egospeedup.resample.resample_episode`, one end-of-episode rule):
    observations are interpolated there (integer ones, cameras included: the recorded
    step ``floor(s_k)``), the action is ``a(s_k + v(s_k) - 1)``, the first entry of the
    retimed chunk at ``s_k``. A stock policy trained on it at the original fps executes
    the human-informed tempo. A file retimed with ``--factor 1`` exports unchanged.

    Each numeric ``obs/<key>`` becomes ``observation.<key>``, except the keys in ``state``
    and ``env_state``, concatenated in the given order into :data:`STATE` and
    :data:`ENV_STATE` (their ``names`` concatenated alike), the two inputs LeRobot's stock
    policies read. What ``import-lerobot`` needs to give the file back is recorded: each
    episode's name and phase boundaries (in frames) in its row, the phase names, the
    concatenated keys and their widths and the source's ``env_args`` in info.json
    ``egospeedup``.

    Args:
        robot_type: info.json ``robot_type``; None: the one an imported file recorded,
            ``ur5e`` for this tool's own simulation, else null (never a robot it is not).
        fps: the rate for a file that records none (its ``/data`` ``fps``).

    Raises:
        InputError: a file without per-step ``tempo`` (not retimed) or bad episodes.
        UsageError: the output exists, no rate is known, ``fps`` disagrees with the
            file's, ``state`` / ``env_state`` name a key that is not a numeric
            observation, name one twice, or would replace a feature of that name, or a
            phase would have no frame.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    from egospeedup.display import progress_bar
    from egospeedup.episodes import open_robot_file, read_actions, read_robot_index
    from egospeedup.resample import resample_episode, resample_rows, resampled_actions

    retimed, out = Path(retimed), Path(out_dir)
    if out.exists():
        raise UsageError(f"{out} already exists; choose another output folder or remove it")
    index = read_robot_index(retimed, None, require_boundaries=False)
    if fps is not None and not (np.isfinite(fps) and fps > 0):
        raise UsageError(f"--fps must be a positive number of Hz, got {fps}")
    if fps is not None and index.fps is not None and fps != index.fps:
        raise UsageError(
            f"--fps {fps:g} but {retimed} records fps {index.fps:g} (/data attribute); "
            "leave --fps out"
        )
    fps = index.fps if index.fps is not None else fps
    if fps is None:
        raise UsageError(
            f"{retimed} records no fps (/data attribute); pass --fps, the rate its steps "
            "were recorded at"
        )
    with open_robot_file(retimed) as f:
        d = f["data"]
        meta = json.loads(d.attrs["lerobot_features"]) if "lerobot_features" in d.attrs else None
        src_feats = (meta or {}).get("features", {})
        inv = {v: k for k, v in (meta or {}).get("map", {}).items()}
        first = d[index.names[0]]
        if "tempo" not in first:
            raise InputError(
                retimed,
                f"episode {index.names[0]!r}",
                "has no 'tempo'; export needs a retimed file: egospeedup retime FILE --tempo "
                "TEMPO.csv (or --factor F; --factor 1 keeps the recorded tempo) -o RETIMED.h5",
            )
        obs_keys = sorted(first["obs"]) if "obs" in first else []
        cams = [
            k for k in obs_keys if first["obs"][k].dtype == np.uint8 and first["obs"][k].ndim == 4
        ]
        numeric = [k for k in obs_keys if k not in cams and first["obs"][k].ndim <= 2]
        fname = {
            k: inv.get(f"obs/{k}", feature_name(k) if k not in cams else OBS_PREFIX + "images." + k)
            for k in obs_keys
        }
        groups = _feature_groups(numeric, fname, tuple(state), tuple(env_state))
        task_text = (
            task
            or next(iter(json.loads(d.attrs.get("lerobot_tasks", "{}")).values()), None)
            or "egospeedup"
        )
        tmp = Path(
            tempfile.mkdtemp(
                prefix=f".{out.name}.", dir=out.parent if out.parent.exists() else None
            )
        )
        try:
            columns: dict[str, list] = {c: [] for c in ["action", *groups, *FRAME_COLUMNS]}
            episodes_rows, frames_all, stats_acc = [], 0, {}
            cam_frames: dict[str, list[np.ndarray]] = {k: [] for k in cams}
            with progress_bar(len(index.episodes), "export", "ep", progress) as bar:
                for e, ep in enumerate(index.episodes):
                    g = d[ep.name]
                    v = np.asarray(g["tempo"][()], dtype=np.float64)
                    s, b = resample_episode(f"{retimed}: episode {ep.name!r}", v, ep.boundaries)
                    a = np.asarray(read_actions(f, retimed, ep.name), np.float64)
                    act = resampled_actions(a, v, s).astype(np.float32)
                    K = len(s)
                    ep_cols = {"action": act}
                    for name, keys in groups.items():
                        parts = [
                            resample_rows(np.asarray(g["obs"][k][()], np.float64), s).reshape(K, -1)
                            for k in keys
                        ]
                        ep_cols[name] = np.concatenate(parts, axis=1).astype(np.float32)
                    for k in cams:
                        cam_frames[k].append(resample_rows(np.asarray(g["obs"][k][()]), s))
                    for name, arr in ep_cols.items():
                        columns[name] += [row.reshape(-1).tolist() for row in arr]
                        stats_acc.setdefault(name, []).append(arr.reshape(K, -1))
                    columns["timestamp"] += (np.arange(K) / fps).astype(np.float32).tolist()
                    columns["frame_index"] += list(range(K))
                    columns["episode_index"] += [e] * K
                    columns["index"] += list(range(frames_all, frames_all + K))
                    columns["task_index"] += [0] * K
                    row = {
                        "episode_index": e,
                        "tasks": [task_text],
                        "length": K,
                        "dataset_from_index": frames_all,
                        "dataset_to_index": frames_all + K,
                        "data/chunk_index": 0,
                        "data/file_index": 0,
                        "meta/episodes/chunk_index": 0,
                        "meta/episodes/file_index": 0,
                        SOURCE_EPISODE: ep.name,
                        "egospeedup/source_length": len(v),
                        PHASE_BOUNDARIES: None if b is None else [int(x) for x in b],
                    }
                    for k in cams:
                        row |= {
                            f"videos/{fname[k]}/chunk_index": 0,
                            f"videos/{fname[k]}/file_index": 0,
                            f"videos/{fname[k]}/from_timestamp": frames_all / fps,
                            f"videos/{fname[k]}/to_timestamp": (frames_all + K) / fps,
                        }
                    for name, arr in ep_cols.items():
                        for stat, val in _stats(arr.reshape(K, -1)).items():
                            row[f"stats/{name}/{stat}"] = val
                    episodes_rows.append(row)
                    frames_all += K
                    bar.update(1)
            features = {}
            for name in ["action", *groups]:
                dim = len(columns[name][0])
                parts = groups.get(name, [None])
                names: list = []
                for k in parts:
                    src = src_feats.get(fname[k] if k is not None else name, {})
                    n = len(columns[name][0]) if k is None else first["obs"][k][0].size
                    own = src.get("names")
                    label = fname[k] if k is not None else name
                    names += (
                        list(own)
                        if own is not None and len(own) == n
                        else [f"{label}_{i}" for i in range(n)]
                    )
                features[name] = {"dtype": "float32", "shape": [dim], "names": names}
            for k in cams:
                h, w, c = cam_frames[k][0].shape[1:]
                features[fname[k]] = {
                    "dtype": "video",
                    "shape": [int(h), int(w), int(c)],
                    "names": ["height", "width", "channels"],
                    "info": {"video.fps": fps, "video.codec": "h264", "video.pix_fmt": "yuv420p"},
                }
            features |= {
                "timestamp": {"dtype": "float32", "shape": [1], "names": None},
                "frame_index": {"dtype": "int64", "shape": [1], "names": None},
                "episode_index": {"dtype": "int64", "shape": [1], "names": None},
                "index": {"dtype": "int64", "shape": [1], "names": None},
                "task_index": {"dtype": "int64", "shape": [1], "names": None},
            }
            arrays = {}
            for name, vals in columns.items():
                if name in FRAME_COLUMNS:
                    typ = pa.float32() if name == "timestamp" else pa.int64()
                    arrays[name] = pa.array(vals, type=typ)
                elif len(vals[0]) == 1:  # shape (1,): a scalar column, as LeRobot reads it
                    arrays[name] = pa.array([x[0] for x in vals], type=pa.float32())
                else:
                    arrays[name] = pa.array(vals, type=pa.list_(pa.float32()))
            data_path = tmp / V3_DATA_PATH.format(chunk_index=0, file_index=0)
            data_path.parent.mkdir(parents=True)
            pq.write_table(pa.table(arrays), data_path)
            ep_path = tmp / V3_EPISODES_PATH.format(chunk_index=0, file_index=0)
            ep_path.parent.mkdir(parents=True)
            pq.write_table(pa.Table.from_pylist(episodes_rows), ep_path)
            _write_tasks(tmp / "meta" / "tasks.parquet", [task_text])
            stats = {n: _stats(np.concatenate(parts)) for n, parts in stats_acc.items()}
            for k in cams:
                vpath = tmp / V3_VIDEO_PATH.format(video_key=fname[k], chunk_index=0, file_index=0)
                allf = np.concatenate(cam_frames[k])
                _encode_video(vpath, allf, fps)
                px = allf.reshape(-1, allf.shape[-1]).astype(np.float64) / 255.0
                stats[fname[k]] = {
                    "min": px.min(0).reshape(-1, 1, 1).tolist(),
                    "max": px.max(0).reshape(-1, 1, 1).tolist(),
                    "mean": px.mean(0).reshape(-1, 1, 1).tolist(),
                    "std": px.std(0).reshape(-1, 1, 1).tolist(),
                    "count": [len(allf)],
                }
            (tmp / "meta" / "stats.json").write_text(json.dumps(stats, indent=2) + "\n")
            info = {
                "codebase_version": "v3.0",
                "robot_type": robot_type or _recorded_robot(d.attrs),
                "total_episodes": len(index.episodes),
                "total_frames": frames_all,
                "total_tasks": 1,
                "chunks_size": CHUNKS_SIZE,
                "data_files_size_in_mb": 100,
                "video_files_size_in_mb": 200,
                "fps": round(fps) if abs(fps - round(fps)) < 1e-9 else fps,
                "splits": {"train": f"0:{len(index.episodes)}"},
                "data_path": V3_DATA_PATH,
                "video_path": V3_VIDEO_PATH if cams else None,
                "features": features,
                "egospeedup": {
                    "source": str(retimed),
                    "retime_method": str(d.attrs.get("retime_method", "")),
                    "resampling": "s_{k+1} = s_k + v(s_k), T - 1 kept; obs at s_k, action "
                    "a(s_k + v(s_k) - 1)",
                    "phase_names": list(index.phase_names) if index.phase_names else None,
                    "groups": {
                        name: [[k, int(first["obs"][k][0].size)] for k in keys]
                        for name, keys in groups.items()
                        if name in (STATE, ENV_STATE)
                    },
                    "env_args": _json_attr(d.attrs, "env_args"),
                },
            }
            (tmp / "meta" / "info.json").write_text(json.dumps(info, indent=4) + "\n")
            tmp.chmod(0o755)
            tmp.rename(out)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    return ExportSummary(
        out,
        len(index.episodes),
        frames_all,
        sum(e.length for e in index.episodes),
        [fname[k] for k in cams],
    )


def _json_attr(attrs, key: str):
    """A JSON attribute, parsed (None where absent or not JSON)."""
    raw = attrs.get(key)
    if raw is None:
        return None
    try:
        return json.loads(raw.decode() if isinstance(raw, bytes) else str(raw))
    except ValueError:
        return None


def _recorded_robot(attrs) -> str | None:
    """The robot type a file records: the one an imported file's LeRobot source named,
    ``ur5e`` for this tool's simulation, else None."""
    source = _json_attr(attrs, "lerobot_source") or {}
    if source.get("robot_type"):
        return str(source["robot_type"])
    env = _json_attr(attrs, "env_args") or {}
    from egospeedup.episodes import SIM_ENV_TYPE

    return "ur5e" if isinstance(env, dict) and env.get("type") == SIM_ENV_TYPE else None


def _stats(x: np.ndarray) -> dict[str, list]:
    """LeRobot's per-feature statistics of (N, D) values."""
    x = np.asarray(x, dtype=np.float64)
    return {
        "min": x.min(0).tolist(),
        "max": x.max(0).tolist(),
        "mean": x.mean(0).tolist(),
        "std": x.std(0).tolist(),
        "count": [len(x)],
    }


def _write_tasks(path: Path, tasks: list[str]) -> None:
    """meta/tasks.parquet as pandas writes it: the task string is the (named) index."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table(
        {"task_index": pa.array(range(len(tasks)), type=pa.int64()), "task": pa.array(tasks)}
    )
    pandas_meta = {
        "index_columns": ["task"],
        "column_indexes": [],
        "columns": [
            {
                "name": "task_index",
                "field_name": "task_index",
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": None,
            },
            {
                "name": "task",
                "field_name": "task",
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": None,
            },
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.0",
    }
    table = table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})
    pq.write_table(table, path)


def _encode_video(path: Path, frames: np.ndarray, fps: float) -> None:
    import av

    path.parent.mkdir(parents=True, exist_ok=True)
    h, w = frames.shape[1:3]
    with av.open(str(path), "w") as c:
        s = c.add_stream("libx264", rate=round(fps))
        s.width, s.height, s.pix_fmt = w - w % 2, h - h % 2, "yuv420p"
        for fr in frames:
            img = av.VideoFrame.from_ndarray(
                np.ascontiguousarray(fr[: h - h % 2, : w - w % 2]), format="rgb24"
            )
            for p in s.encode(img):
                c.mux(p)
        for p in s.encode():
            c.mux(p)
