"""Exports a HaMeR checkpoint to the ONNX contract egohafl's reconstruct stage reads (docs/models.md).

Run it where HaMeR is installed (https://github.com/geopavlakos/hamer, with its `_DATA/` folder from the
authors' download script and the MANO files you are licensed to use):

    python docs/export_hamer_onnx.py --checkpoint _DATA/hamer_ckpts/checkpoints/hamer.ckpt --out hamer.onnx

It writes `hamer.onnx` plus `hamer.onnx.data` (external weights: the ViT-H backbone is about 2.7 GB, over
protobuf's 2 GB limit; keep the two files side by side). The batch dimension is dynamic. Check the export
with `egohafl build` on any config that names it: egohafl refuses a model whose tensors do not match.

This script is not run by egohafl's tests (the weights are licence-bound and never downloaded by the
project); the tests use small models with the same tensors (tests/models/make_models.py).
"""
import argparse

import torch


class HamerContract(torch.nn.Module):
    """img (B, 3, 256, 256), normalised as HaMeR's ViTDetDataset does, in; the contract's tensors out."""

    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, img):
        out = self.model.forward_step({"img": img}, train=False)
        mano = out["pred_mano_params"]
        return (
            mano["global_orient"],   # (B, 1, 3, 3)
            mano["hand_pose"],       # (B, 15, 3, 3)
            mano["betas"],           # (B, 10)
            out["pred_cam"],         # (B, 3): s, tx, ty
            out["pred_keypoints_3d"],  # (B, 21, 3), metres, OpenPose order (MANO folded in)
        )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--out", default="hamer.onnx")
    ap.add_argument("--opset", type=int, default=17)
    ap.add_argument("--no-joints", action="store_true", help="leave MANO out: egohafl then needs [reconstruct] mano_model")
    args = ap.parse_args()

    from hamer.models import load_hamer

    model, _cfg = load_hamer(args.checkpoint)
    model.eval()
    wrapper = HamerContract(model).eval()
    names = ["global_orient", "hand_pose", "betas", "pred_cam", "pred_keypoints_3d"]
    if args.no_joints:
        names = names[:4]
        forward = wrapper.forward
        wrapper.forward = lambda img: forward(img)[:4]
    img = torch.zeros(2, 3, 256, 256)
    batch = torch.export.Dim("batch", min=1, max=1024)
    program = torch.onnx.export(
        wrapper,
        (img,),
        dynamo=True,
        input_names=["img"],
        output_names=names,
        dynamic_shapes={"img": {0: batch}},
        opset_version=args.opset,
    )
    program.save(args.out, external_data=True)
    print("wrote", args.out, "and", args.out + ".data")


if __name__ == "__main__":
    main()
