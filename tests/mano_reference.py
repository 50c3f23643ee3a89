"""Makes a synthetic MANO model with the real shapes (778 vertices, 16 joints, 10 betas, 135 pose
blend features) and runs the `smplx` package's MANO layer on random poses, so egohafl's Rust forward
kinematics can be compared with it. The model is written twice: `MANO_RIGHT.pkl` (what smplx loads, as
MANO ships it) and `mano.npz` (egohafl's converted form, docs/models.md).

Usage: python3 tests/mano_reference.py DIR N_POSES
Writes DIR/MANO_RIGHT.pkl, DIR/mano.npz, DIR/cases.json (betas and 16 rotation matrices per pose) and
DIR/expected.npz (smplx's vertices (N, 778, 3) and joints (N, 16, 3)), all in float64.
"""
import json
import os
import pickle
import sys

import numpy as np
import smplx
import torch
from smplx.lbs import batch_rodrigues

d, n = sys.argv[1], int(sys.argv[2])
os.makedirs(d, exist_ok=True)
rng = np.random.default_rng(7)
V, J = 778, 16
j_reg = rng.random((J, V)) * (rng.random((J, V)) < 0.05)
j_reg /= j_reg.sum(1, keepdims=True)
weights = rng.dirichlet(np.ones(J) * 0.3, size=V)
model = {
    "v_template": rng.normal(0, 0.05, (V, 3)),
    "shapedirs": rng.normal(0, 0.01, (V, 3, 10)),
    "posedirs": rng.normal(0, 0.01, (V, 3, 135)),
    "J_regressor": j_reg,
    "weights": weights,
    "kintree_table": np.array([[2**32 - 1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14], list(range(16))], dtype=np.int64),
    "f": rng.integers(0, V, (1538, 3)).astype(np.uint32),
    "hands_components": np.eye(45),
    "hands_mean": np.zeros(45),
}
with open(os.path.join(d, "MANO_RIGHT.pkl"), "wb") as f:
    pickle.dump(model, f, protocol=2)
np.savez_compressed(os.path.join(d, "mano.npz"), **{k: model[k] for k in ("v_template", "shapedirs", "posedirs", "J_regressor", "weights", "kintree_table")})

mano = smplx.MANO(model_path=d, is_rhand=True, use_pca=False, flat_hand_mean=True, dtype=torch.float64)
betas = torch.tensor(rng.normal(0, 1, (n, 10)))
aa = torch.tensor(rng.normal(0, 0.6, (n, 16, 3)))
with torch.no_grad():
    out = mano(betas=betas, global_orient=aa[:, :1].reshape(n, 3), hand_pose=aa[:, 1:].reshape(n, 45))
    rots = batch_rodrigues(aa.reshape(-1, 3)).reshape(n, 16, 9)
cases = [{"betas": betas[i].tolist(), "rots": rots[i].tolist()} for i in range(n)]
json.dump(cases, open(os.path.join(d, "cases.json"), "w"))
np.savez(os.path.join(d, "expected.npz"), vertices=out.vertices.numpy(), joints=out.joints.numpy())
print(out.vertices.shape[1], out.joints.shape[1])
