"""The recipe of the vendored palm detector: MediaPipe's converted `palm_detection_full.onnx` with
every `PRelu(x, a)` node replaced by `Relu(x) + a * (x - Relu(x))`.

The two are equal bit for bit in float32: for x > 0 the second term is `a * 0`, for x <= 0 the first is 0
and `x - 0` is x, so each output is either x or the one rounding of `a * x` that PRelu makes. ONNX
Runtime's CPU PRelu is a slow broadcasting kernel that also forces layout reorders around every
convolution; the four plain element-wise nodes run in about a third of its time, which makes the palm
detector about a quarter cheaper (docs/PERFORMANCE.md). No weight changes.

Usage: python rewrite_prelu.py ORIGINAL.onnx OUT.onnx   (needs `onnx`; check with --check ORIGINAL OUT)
"""
import sys

import numpy as np
import onnx
from onnx import helper


def rewrite(src, dst):
    m = onnx.load(src)
    nodes = []
    for n in m.graph.node:
        if n.op_type != "PRelu":
            nodes.append(n)
            continue
        x, a = n.input
        y = n.output[0]
        p = (n.name or y) + "_prelu"
        nodes += [
            helper.make_node("Relu", [x], [p + "_pos"], name=p + "_relu"),
            helper.make_node("Sub", [x, p + "_pos"], [p + "_neg"], name=p + "_sub"),
            helper.make_node("Mul", [p + "_neg", a], [p + "_scaled"], name=p + "_mul"),
            helper.make_node("Add", [p + "_pos", p + "_scaled"], [y], name=p + "_add"),
        ]
    del m.graph.node[:]
    m.graph.node.extend(nodes)
    onnx.checker.check_model(m)
    onnx.save(m, dst)


def check(src, dst, inputs):
    import onnxruntime as ort

    a, b = (ort.InferenceSession(p, providers=["CPUExecutionProvider"]) for p in (src, dst))
    for x in inputs:
        for u, v in zip(a.run(None, {"input_1": x}), b.run(None, {"input_1": x})):
            if not np.array_equal(u, v):
                sys.exit(f"outputs differ: max {np.abs(u - v).max()}")
    print(f"{len(inputs)} inputs: every output equal bit for bit")


if __name__ == "__main__":
    if sys.argv[1] == "--check":
        rng = np.random.default_rng(0)
        check(sys.argv[2], sys.argv[3], [rng.random((1, 192, 192, 3), dtype=np.float32) for _ in range(8)])
    else:
        rewrite(sys.argv[1], sys.argv[2])
