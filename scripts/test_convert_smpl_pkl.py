#!/usr/bin/python3
"""Self-test of convert_smpl_pkl.py without the licensed SMPL files.

Builds a pickle with the structure of the official SMPL .pkl (chumpy `Ch`
objects whose state holds the array in `x`, a scipy csc_matrix J_regressor,
uint32 kintree_table and faces, protocol 2), converts it, and checks every
output array. Optionally runs the C++ loader on the result:
  /usr/bin/python3 scripts/test_convert_smpl_pkl.py [--bench build/bin/bench]
The fake .pkl lives in a temporary folder and is deleted afterwards.
"""

import argparse
import os
import pickle
import subprocess
import sys
import tempfile
import types

import numpy as np
import scipy.sparse

HERE = os.path.dirname(os.path.abspath(__file__))


def fake_chumpy():
    """A module tree 'chumpy.ch' with a class Ch, so pickle records chumpy.ch.Ch."""
    chumpy = types.ModuleType("chumpy")
    ch = types.ModuleType("chumpy.ch")

    class Ch:
        def __init__(self, x):
            self.x = x
            self._dirty_vars = set()   # chumpy-like clutter in the state
            self._depends_on_deps = {}
        # Pickled like chumpy objects with protocol 2: NEWOBJ of chumpy.ch.Ch, then
        # the instance __dict__ as state.

    Ch.__module__ = "chumpy.ch"
    Ch.__qualname__ = "Ch"
    ch.Ch = Ch
    chumpy.ch = ch
    sys.modules["chumpy"] = chumpy
    sys.modules["chumpy.ch"] = ch
    return Ch


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bench", help="path of the bench app, to load the result from C++")
    args = ap.parse_args()
    Ch = fake_chumpy()
    rng = np.random.default_rng(0)
    V, F = 6890, 13776
    parents = [4294967295, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21]
    jreg = np.abs(rng.normal(size=(24, V))) * (rng.random((24, V)) < 0.01)
    jreg /= jreg.sum(1, keepdims=True)
    w = np.abs(rng.normal(size=(V, 24)))
    model = {
        "v_template": Ch(rng.normal(size=(V, 3)) * 0.3),
        "shapedirs": Ch(rng.normal(size=(V, 3, 300)) * 0.01),  # v1.1-style 300 betas
        "posedirs": rng.normal(size=(V, 3, 207)) * 0.001,    # plain ndarray, as in some files
        "J_regressor": scipy.sparse.csc_matrix(jreg),
        "weights": Ch(w / w.sum(1, keepdims=True)),
        "kintree_table": np.array([parents, list(range(24))], dtype=np.uint32),
        "f": rng.integers(0, V, size=(F, 3)).astype(np.uint32),
        "J": Ch(rng.normal(size=(24, 3))),
        "bs_style": "lbs",
        "bs_type": "lrotmin",
        "vert_sym_idxs": np.arange(V),
    }
    with tempfile.TemporaryDirectory() as tmp:
        pkl = os.path.join(tmp, "fake_smpl.pkl")
        npz = os.path.join(tmp, "fake_smpl.npz")
        with open(pkl, "wb") as f:
            pickle.dump(model, f, protocol=2)
        # The converter must work where chumpy is not importable.
        env = dict(os.environ, PYTHONPATH="")
        subprocess.run([sys.executable, os.path.join(HERE, "convert_smpl_pkl.py"), pkl, npz],
                       check=True, env=env)
        out = np.load(npz)
        assert np.array_equal(out["v_template"], model["v_template"].x)
        assert np.array_equal(out["shapedirs"], model["shapedirs"].x)
        assert out["shapedirs"].shape == (V, 3, 300)
        assert np.array_equal(out["posedirs"], model["posedirs"])
        assert np.array_equal(out["J_regressor"], jreg)
        assert np.array_equal(out["weights"], model["weights"].x)
        assert out["kintree_table"].dtype == np.int64
        assert out["kintree_table"][0, 0] == 4294967295
        assert np.array_equal(out["kintree_table"][0, 1:], parents[1:])
        assert np.array_equal(out["f"], model["f"].astype(np.int64))
        assert list(out["coco_face_vertex_ids"]) == [332, 2800, 6260, 583, 4071]
        assert all(out[k].dtype == np.float64
                   for k in ("v_template", "shapedirs", "posedirs", "J_regressor", "weights"))
        if args.bench:
            subprocess.run([args.bench, "body", "--model", npz, "--batches", "2", "--threads", "1",
                            "--min-time", "0.01", "--repeats", "1", "--no-backward"], check=True)
    print("convert_smpl_pkl: self-test passed")


if __name__ == "__main__":
    main()
