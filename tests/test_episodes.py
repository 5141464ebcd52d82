"""Robot HDF5 files: reading the index and validating the contract."""

from __future__ import annotations

import numpy as np
import pytest

from egospeedup.episodes import read_robot_index
from egospeedup.errors import InputError
from egospeedup.phases import read_phase_table
from tests.helpers import tiny_robot, write_csv


def test_natural_episode_order_and_defaults(tmp_path):
    eps = {
        f"demo_{i}": {"actions": np.zeros((4, 2)), "phase_boundaries": [0, 2, 4]}
        for i in (10, 2, 1)
    }
    idx = read_robot_index(tiny_robot(tmp_path / "r.h5", eps))
    assert idx.names == ["demo_1", "demo_2", "demo_10"]
    assert idx.fps is None and idx.num_phases == 2 and idx.phase_names is None  # no rate: none


@pytest.mark.parametrize(
    ("b", "match"),
    [
        ([0, 3, 3, 5], "strictly increasing"),
        ([1, 3, 5], "start at 0"),
        ([0, 3, 4], "end at T = 5"),
        ([0, 3, 6], "end at T = 5"),
    ],
)
def test_bad_boundaries(tmp_path, b, match):
    p = tiny_robot(
        tmp_path / "r.h5", {"demo_0": {"actions": np.zeros((5, 2)), "phase_boundaries": b}}
    )
    with pytest.raises(InputError, match=match) as exc:
        read_robot_index(p)
    assert exc.value.where == "episode 'demo_0'"


def test_phase_count_must_agree_across_episodes(tmp_path):
    p = tiny_robot(
        tmp_path / "r.h5",
        {
            "demo_0": {"actions": np.zeros((5, 2)), "phase_boundaries": [0, 2, 5]},
            "demo_1": {"actions": np.zeros((5, 2)), "phase_boundaries": [0, 1, 2, 5]},
        },
    )
    with pytest.raises(InputError, match="3 phases but the schema has 2"):
        read_robot_index(p)


def test_boundaries_from_phase_table(tmp_path):
    p = tiny_robot(tmp_path / "r.h5", {"demo_0": {"actions": np.zeros((5, 2))}})
    with pytest.raises(InputError, match="--robot-phases"):
        read_robot_index(p)
    t = read_phase_table(
        write_csv(tmp_path / "p.csv", "demo,phase,start,end\ndemo_0,0,0,2\ndemo_0,1,2,5")
    )
    idx = read_robot_index(p, t)
    np.testing.assert_array_equal(idx.episodes[0].boundaries, [0, 2, 5])
    assert idx.episodes[0].boundaries_from == str(t.path)


def test_phase_table_must_cover_whole_episode(tmp_path):
    p = tiny_robot(tmp_path / "r.h5", {"demo_0": {"actions": np.zeros((5, 2))}})
    t = read_phase_table(
        write_csv(tmp_path / "p.csv", "demo,phase,start,end\ndemo_0,0,1,2\ndemo_0,1,2,5")
    )
    with pytest.raises(InputError, match="start at 0") as exc:
        read_robot_index(p, t)
    assert exc.value.path == str(t.path)


def test_mixed_action_sizes(tmp_path):
    p = tiny_robot(
        tmp_path / "r.h5",
        {"demo_0": {"actions": np.zeros((5, 2))}, "demo_1": {"actions": np.zeros((5, 3))}},
    )
    with pytest.raises(InputError, match="action size 3"):
        read_robot_index(p, require_boundaries=False)
