"""Reads a demo file written by mpirl (test case "HDF5: file for the h5py check")
with h5py and checks that Python users see the documented layout and values.

Usage: python3 check_h5py.py FILE
"""
import sys

import h5py
import numpy as np


def text(value):
    """mpirl writes fixed-length UTF-8 strings; h5py returns them as bytes."""
    return value.decode("utf-8") if isinstance(value, (bytes, np.bytes_)) else str(value)


def main(path):
    with h5py.File(path, "r") as f:
        assert text(f.attrs["dataset_id"]) == "point-h5py-v0", f.attrs["dataset_id"]
        assert text(f.attrs["env_name"]) == "point"
        assert text(f.attrs["minari_version"]) != ""
        assert int(f.attrs["total_episodes"]) == 2
        assert int(f.attrs["total_steps"]) == 5 + 7
        assert int(f.attrs["obs_dim"]) == 3
        assert int(f.attrs["act_dim"]) == 2
        assert [text(s) for s in f.attrs["task_names"]] == ["left", "right"]
        assert sorted(f.keys()) == ["episode_0", "episode_1"], list(f.keys())

        for e in range(2):
            g = f[f"episode_{e}"]
            steps = 5 + 2 * e
            assert int(g.attrs["id"]) == e
            assert int(g.attrs["total_steps"]) == steps
            assert int(g.attrs["task_id"]) == 1 - e
            assert bool(g.attrs["success"]) == (e == 0)
            assert int(g.attrs["seed"]) == (123 if e == 0 else 2**63 + 5)

            obs = g["observations"][()]
            assert obs.dtype == np.float32, obs.dtype
            assert obs.shape == (steps + 1, 3), obs.shape
            t, i = np.meshgrid(np.arange(steps + 1), np.arange(3), indexing="ij")
            np.testing.assert_array_equal(obs, (100 * e + 10 * t + i + 0.25).astype(np.float32))

            act = g["actions"][()]
            assert act.shape == (steps, 2), act.shape
            t, j = np.meshgrid(np.arange(steps), np.arange(2), indexing="ij")
            np.testing.assert_array_equal(act, (-(t + j) * 0.5).astype(np.float32))

            rew = g["rewards"][()]
            assert rew.shape == (steps,)
            np.testing.assert_array_equal(rew, (np.arange(steps) * 0.125).astype(np.float32))

            for name in ("terminations", "truncations"):
                flags = g[name][()]
                assert flags.dtype == np.bool_, (name, flags.dtype)
                assert flags.shape == (steps,)
            expected_last = np.zeros(steps, dtype=bool)
            expected_last[-1] = True
            np.testing.assert_array_equal(g["terminations"][()], expected_last if e == 0 else np.zeros(steps, bool))
            np.testing.assert_array_equal(g["truncations"][()], expected_last if e == 1 else np.zeros(steps, bool))
    print(f"h5py read {path}: layout and values as written by mpirl")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
