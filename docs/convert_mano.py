"""Converts MANO's `MANO_RIGHT.pkl` (from https://mano.is.tue.mpg.de, under its licence) to the `.npz`
egohafl's MANO forward kinematics reads: v_template (778,3), shapedirs (778,3,10), posedirs (778,3,135),
J_regressor (16,778, dense), weights (778,16), kintree_table (2,16).

    python docs/convert_mano.py MANO_RIGHT.pkl mano_right.npz

The pickle holds chumpy arrays and scipy sparse matrices; this unpickler reads them without chumpy
(which does not install on current numpy). Needs numpy and scipy.
"""
import pickle
import sys

import numpy as np


class _Chumpy:
    """Stands in for chumpy's array classes: keeps the pickled state, whose `x` is the numpy array."""

    def __init__(self, *a, **k):
        pass

    def __setstate__(self, state):
        self.__dict__.update(state if isinstance(state, dict) else {"x": state})


class _Unpickler(pickle.Unpickler):
    def find_class(self, module, name):
        if module.startswith("chumpy"):
            return _Chumpy
        return super().find_class(module, name)


def arr(v):
    if isinstance(v, _Chumpy):
        v = v.__dict__.get("x", v.__dict__.get("a"))
    if hasattr(v, "toarray"):
        v = v.toarray()
    return np.asarray(v, dtype=np.float64)


def main(src, dst):
    with open(src, "rb") as f:
        m = _Unpickler(f, encoding="latin1").load()
    out = {k: arr(m[k]) for k in ("v_template", "shapedirs", "posedirs", "J_regressor", "weights")}
    out["kintree_table"] = np.asarray(m["kintree_table"], dtype=np.int64)
    shapes = {"v_template": (778, 3), "shapedirs": (778, 3, 10), "posedirs": (778, 3, 135), "J_regressor": (16, 778), "weights": (778, 16), "kintree_table": (2, 16)}
    for k, s in shapes.items():
        assert out[k].shape == s, f"{k}: {out[k].shape} != {s}"
    np.savez(dst, **out)
    print("wrote", dst)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
