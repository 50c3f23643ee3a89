"""Generates the small ONNX models the tests use in place of a real HaMeR export (which is licence-bound
and 2.7 GB). Every model has HaMeR's exact tensor names and shapes (docs/models.md, "HaMeR ONNX
contract"); outputs depend on the input crop in a known way, so tests can check the whole path:

    m = mean of img over H and W, per channel            (B, 3)
    pred_cam      = [8 + m0, 0.1 m1, 0.1 m2]             (B, 3)
    global_orient = Rz(m1)                                (B, 1, 3, 3)
    hand_pose[k]  = Rx(m2 (k + 1) / 15), k = 0..14        (B, 15, 3, 3)
    betas         = m @ W (fixed 3 x 10 matrix)           (B, 10)
    pred_keypoints_3d = TEMPLATE @ Rz(m1)^T               (B, 21, 3)   (hamer_mano.onnx only)

Models written (committed; re-run to regenerate, output is deterministic):
    hamer_tiny.onnx          HaMeR outputs without 3D joints (3D joints need a MANO file)
    hamer_mano.onnx          the same with pred_keypoints_3d (MANO folded in)
    broken_names.onnx        output `cam` instead of `pred_cam`
    broken_shapes.onnx       `betas` is (B, 9)
    broken_input.onnx        input `image` (B, 3, 224, 224)
    hamer_nan.onnx           pred_cam is NaN

Usage: python3 tests/models/make_models.py [OUT_DIR]   (default: this folder)
"""
import os
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OPSET = 17

# A right hand in metres, OpenPose order, wrist at the origin, fingers along -y (up in the image).
TEMPLATE = np.array(
    [[0, 0, 0],
     [-0.025, -0.02, 0.005], [-0.04, -0.04, 0.01], [-0.05, -0.055, 0.012], [-0.058, -0.07, 0.014],
     [-0.02, -0.085, 0.0], [-0.022, -0.115, 0.0], [-0.023, -0.135, 0.0], [-0.024, -0.15, 0.0],
     [0.0, -0.09, 0.0], [0.0, -0.122, 0.0], [0.0, -0.145, 0.0], [0.0, -0.162, 0.0],
     [0.02, -0.085, 0.0], [0.021, -0.113, 0.0], [0.022, -0.133, 0.0], [0.023, -0.148, 0.0],
     [0.035, -0.075, 0.0], [0.038, -0.097, 0.0], [0.04, -0.112, 0.0], [0.041, -0.125, 0.0]],
    dtype=np.float32,
)
W = (np.arange(30, dtype=np.float32).reshape(3, 10) - 15.0) / 100.0


def const(name, value):
    return helper.make_node("Constant", [], [name], value=numpy_helper.from_array(np.asarray(value, dtype=np.float32), name))


def build(path, *, names=True, betas_len=10, input_name="img", size=256, with_joints=False, nan=False):
    B = "batch"
    nodes = [
        helper.make_node("ReduceMean", [input_name], ["m"], axes=[2, 3], keepdims=0),
        helper.make_node("Split", ["m"], ["m0", "m1", "m2"], axis=1, num_outputs=3) if OPSET >= 18 else
        helper.make_node("Split", ["m"], ["m0", "m1", "m2"], axis=1),
        const("eight", [8.0]), const("tenth", [0.1]), const("zero_c", [0.0]), const("one_c", [1.0]),
        helper.make_node("Add", ["m0", "eight"], ["s"]),
        helper.make_node("Mul", ["m1", "tenth"], ["tx"]),
        helper.make_node("Mul", ["m2", "tenth"], ["ty"]),
    ]
    if nan:
        nodes += [helper.make_node("Div", ["zero_c", "zero_c"], ["nanv"]), helper.make_node("Mul", ["s", "nanv"], ["s_out"])]
    else:
        nodes += [helper.make_node("Identity", ["s"], ["s_out"])]
    cam_name = "pred_cam" if names else "cam"
    nodes += [helper.make_node("Concat", ["s_out", "tx", "ty"], [cam_name], axis=1)]
    # global_orient = Rz(m1)
    nodes += [
        helper.make_node("Cos", ["m1"], ["c1"]), helper.make_node("Sin", ["m1"], ["s1"]),
        helper.make_node("Neg", ["s1"], ["ns1"]),
        helper.make_node("Mul", ["m1", "zero_c"], ["z1"]), helper.make_node("Add", ["z1", "one_c"], ["o1"]),
        helper.make_node("Concat", ["c1", "ns1", "z1", "s1", "c1", "z1", "z1", "z1", "o1"], ["go9"], axis=1),
        const("go_shape", np.array([-1, 1, 3, 3])),
    ]
    nodes[-1] = helper.make_node("Constant", [], ["go_shape"], value=numpy_helper.from_array(np.array([-1, 1, 3, 3], dtype=np.int64), "go_shape"))
    nodes += [helper.make_node("Reshape", ["go9", "go_shape"], ["global_orient"])]
    # hand_pose[k] = Rx(m2 (k + 1) / 15)
    ks = (np.arange(1, 16, dtype=np.float32) / 15.0).reshape(1, 15)
    nodes += [
        const("ks", ks),
        helper.make_node("Mul", ["m2", "ks"], ["ang"]),
        helper.make_node("Cos", ["ang"], ["ca"]), helper.make_node("Sin", ["ang"], ["sa"]),
        helper.make_node("Neg", ["sa"], ["nsa"]),
        helper.make_node("Mul", ["ang", "zero_c"], ["za"]), helper.make_node("Add", ["za", "one_c"], ["oa"]),
        helper.make_node("Constant", [], ["ax2"], value=numpy_helper.from_array(np.array([2], dtype=np.int64), "ax2")),
    ]
    comps = ["oa", "za", "za", "za", "ca", "nsa", "za", "sa", "ca"]
    for i, c in enumerate(comps):
        nodes.append(helper.make_node("Unsqueeze", [c, "ax2"], [f"u{i}"]))
    nodes += [
        helper.make_node("Concat", [f"u{i}" for i in range(9)], ["hp9"], axis=2),
        helper.make_node("Constant", [], ["hp_shape"], value=numpy_helper.from_array(np.array([-1, 15, 3, 3], dtype=np.int64), "hp_shape")),
        helper.make_node("Reshape", ["hp9", "hp_shape"], ["hand_pose"]),
    ]
    wb = W if betas_len == 10 else W[:, :betas_len]
    nodes += [const("W", wb), helper.make_node("MatMul", ["m", "W"], ["betas"])]
    outputs = [
        helper.make_tensor_value_info("global_orient", TensorProto.FLOAT, [B, 1, 3, 3]),
        helper.make_tensor_value_info("hand_pose", TensorProto.FLOAT, [B, 15, 3, 3]),
        helper.make_tensor_value_info("betas", TensorProto.FLOAT, [B, betas_len]),
        helper.make_tensor_value_info(cam_name, TensorProto.FLOAT, [B, 3]),
    ]
    if with_joints:
        nodes += [
            helper.make_node("Constant", [], ["r_shape"], value=numpy_helper.from_array(np.array([-1, 3, 3], dtype=np.int64), "r_shape")),
            helper.make_node("Reshape", ["global_orient", "r_shape"], ["R"]),
            helper.make_node("Transpose", ["R"], ["Rt"], perm=[0, 2, 1]),
            const("T", TEMPLATE),
            helper.make_node("MatMul", ["T", "Rt"], ["pred_keypoints_3d"]),
        ]
        outputs.append(helper.make_tensor_value_info("pred_keypoints_3d", TensorProto.FLOAT, [B, 21, 3]))
    graph = helper.make_graph(
        nodes, "hamer_test", [helper.make_tensor_value_info(input_name, TensorProto.FLOAT, [B, 3, size, size])], outputs
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="egohafl-tests")
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, path)


if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.dirname(os.path.abspath(__file__))
    os.makedirs(out, exist_ok=True)
    build(os.path.join(out, "hamer_tiny.onnx"))
    build(os.path.join(out, "hamer_mano.onnx"), with_joints=True)
    build(os.path.join(out, "broken_names.onnx"), names=False)
    build(os.path.join(out, "broken_shapes.onnx"), betas_len=9)
    build(os.path.join(out, "broken_input.onnx"), input_name="image", size=224)
    build(os.path.join(out, "hamer_nan.onnx"), nan=True)
    print("wrote models to", out)
