#!/usr/bin/python3
"""Convert an official SMPL model .pkl into the project's SMPL-format .npz.

The official files (https://smpl.is.tue.mpg.de, registration and licence
needed; e.g. SMPL_NEUTRAL.pkl from "SMPL for Python", or
basicModel_neutral_lbs_10_207_0_v1.0.0.pkl from SMPLify) are Python 2 pickles
holding chumpy objects and a scipy sparse J_regressor. This script reads them
without chumpy: a custom Unpickler maps every chumpy class to a small stub that
keeps the pickled state, and the array value is taken from that state (`x`).
It needs only numpy and scipy from Debian (apt install python3-numpy
python3-scipy) and is needed once, never at run time: the C++ side reads the
.npz (lib/body/model_data.h, docs/body_models.md).

Usage:
  /usr/bin/python3 scripts/convert_smpl_pkl.py SMPL_NEUTRAL.pkl data/body_models/smpl_neutral.npz

Output keys: v_template [V,3], shapedirs [V,3,NB] (all components kept; the
loader slices), posedirs [V,3,207], J_regressor [24,V] dense, weights [V,24]
(all float64), kintree_table [2,24] int64 (root parent 4294967295), f [F,3]
int64, and for 6890-vertex models coco_face_vertex_ids [5] (nose, l-eye,
r-eye, l-ear, r-ear = 332, 2800, 6260, 583, 4071).
"""

import argparse
import io
import pickle
import sys

import numpy as np
import scipy.sparse

SMPL_COCO_FACE_VERTEX_IDS = [332, 2800, 6260, 583, 4071]


class ChumpyStub:
    """Stands in for any chumpy class: accepts any construction, keeps the state."""

    def __new__(cls, *args, **kwargs):
        return object.__new__(cls)

    def __init__(self, *args, **kwargs):
        pass

    def __setstate__(self, state):
        if isinstance(state, tuple) and len(state) == 2:  # (dict, slots)
            state = {**(state[0] or {}), **(state[1] or {})}
        self.__dict__["_state"] = state if isinstance(state, dict) else {"x": state}

    def value(self, key):
        state = self.__dict__.get("_state", {})
        # Terminal chumpy arrays (Ch) store their value in `x`.
        for name in ("x", "_x", "r", "_r"):
            v = state.get(name)
            if isinstance(v, np.ndarray):
                return v
            if isinstance(v, ChumpyStub):
                return v.value(key)
        arrays = [v for v in state.values() if isinstance(v, np.ndarray)]
        if len(arrays) == 1:
            return arrays[0]
        raise ValueError(f"key '{key}': chumpy object without an array value "
                         f"(state keys: {sorted(state)}); re-export it with chumpy installed")


class StubUnpickler(pickle.Unpickler):
    def find_class(self, module, name):
        if module == "chumpy" or module.startswith("chumpy."):
            return type(name, (ChumpyStub,), {})
        # Old scipy module paths (scipy.sparse.csc, ...) of pickled sparse matrices.
        if module.startswith("scipy.sparse") and hasattr(scipy.sparse, name):
            return getattr(scipy.sparse, name)
        return super().find_class(module, name)


def to_array(value, key):
    if isinstance(value, ChumpyStub):
        value = value.value(key)
    if scipy.sparse.issparse(value):
        value = value.toarray()
    return np.asarray(value)


def load_pkl(path):
    with open(path, "rb") as f:
        data = f.read()
    # Python 2 pickles: latin1 decodes their str objects and numpy buffers.
    return StubUnpickler(io.BytesIO(data), encoding="latin1").load()


def convert(src, dst):
    model = load_pkl(src)
    if not isinstance(model, dict):
        raise ValueError(f"{src}: expected a dict, got {type(model).__name__}")
    missing = [k for k in ("v_template", "shapedirs", "posedirs", "J_regressor", "weights",
                           "kintree_table", "f") if k not in model]
    if missing:
        raise ValueError(f"{src}: missing keys {missing} (has {sorted(model)})")
    for key, expected in (("bs_style", "lbs"), ("bs_type", "lrotmin")):
        if key in model and str(model[key]) != expected:
            print(f"warning: {src}: {key} = {model[key]!r}, expected {expected!r}", file=sys.stderr)

    out = {}
    for key in ("v_template", "shapedirs", "posedirs", "J_regressor", "weights"):
        out[key] = np.ascontiguousarray(to_array(model[key], key), dtype=np.float64)
    kintree = to_array(model["kintree_table"], "kintree_table").astype(np.int64)
    if kintree[0, 0] == -1:  # same meaning ("no parent"); keep the official spelling
        kintree[0, 0] = 4294967295
    out["kintree_table"] = kintree
    out["f"] = to_array(model["f"], "f").astype(np.int64)

    v = out["v_template"].shape[0]
    checks = {
        "v_template": (v, 3), "posedirs": (v, 3, 207), "J_regressor": (24, v),
        "weights": (v, 24), "kintree_table": (2, 24),
    }
    for key, shape in checks.items():
        if out[key].shape != shape:
            raise ValueError(f"{src}: key '{key}': expected shape {list(shape)}, "
                             f"got {list(out[key].shape)}")
    sd = out["shapedirs"]
    if sd.ndim != 3 or sd.shape[:2] != (v, 3):
        raise ValueError(f"{src}: key 'shapedirs': expected shape [V,3,NB], got {list(sd.shape)}")
    if out["f"].ndim != 2 or out["f"].shape[1] != 3:
        raise ValueError(f"{src}: key 'f': expected shape [F,3], got {list(out['f'].shape)}")
    if v == 6890:
        out["coco_face_vertex_ids"] = np.array(SMPL_COCO_FACE_VERTEX_IDS, dtype=np.int64)
    np.savez_compressed(dst, **out)
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("pkl", help="official SMPL model .pkl")
    parser.add_argument("npz", help="output .npz")
    args = parser.parse_args()
    try:
        out = convert(args.pkl, args.npz)
    except (OSError, ValueError, pickle.UnpicklingError) as e:
        print(f"convert_smpl_pkl: {e}", file=sys.stderr)
        return 1
    print(f"{args.npz}: V={out['v_template'].shape[0]} F={out['f'].shape[0]} "
          f"betas={out['shapedirs'].shape[2]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
