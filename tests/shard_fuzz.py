"""Writes damaged copies of a built dataset, for the reader fuzz (tests/integration/trust.rs).

usage: shard_fuzz.py DATASET OUT_ROOT

Each variant is a dataset folder OUT_ROOT/<name>/ (the shard rewritten by pyarrow, the card and
sources.json copied) holding one damage: a null at every position of the schema (egohafl's own
nullable fields included), a null inside a fixed-size array, another shape or type, extreme values,
no rows, a missing column, a truncated file, ids that are not plain names. Prints one JSON object per line:
{"name", "dir", "uid", "mention"}: `uid` is the (original) uid of the first row the damage touched (the
first row's for damage to the whole file; the damaged uid where the damage is to the uid), so a reader
of one clip (`preview`) reads the damaged row;
`mention` is a text the readers' error must contain, or null where the damage is legal data that must
read (a null `camera_t` is a hand without 3D).
"""
import copy
import glob
import json
import math
import os
import shutil
import sys

import pyarrow as pa
import pyarrow.parquet as pq


def nullable(t):
    """The type with every nested field nullable (so that pyarrow accepts the nulls written)."""
    if pa.types.is_struct(t):
        return pa.struct([pa.field(f.name, nullable(f.type), True) for f in t])
    if pa.types.is_fixed_size_list(t):
        return pa.list_(pa.field("item", nullable(t.value_type), True), t.list_size)
    if pa.types.is_list(t):
        return pa.list_(pa.field("item", nullable(t.value_type), True))
    return t


def loose(schema):
    return pa.schema([pa.field(f.name, nullable(f.type), True) for f in schema], metadata=schema.metadata)


def first_hand(rows, want_mano=False):
    for r in rows:
        for fr in r["annotation"]:
            for h in fr["hands"]:
                if not want_mano or h["mano_params"] is not None:
                    return h
    raise SystemExit("the dataset has no hand to damage")


def main():
    src, root = sys.argv[1], sys.argv[2]
    shard = sorted(glob.glob(os.path.join(src, "data", "*.parquet")))[0]
    table = pq.read_table(shard)
    rows = table.to_pylist()
    uid = rows[0]["uid"]
    schema = loose(table.schema)
    variants = []

    def emit(name, rows2, mention, schema2=None, raw=None, uid_now=None):
        d = os.path.join(root, name)
        os.makedirs(os.path.join(d, "data"), exist_ok=True)
        for f in ("README.md", "sources.json"):
            if os.path.exists(os.path.join(src, f)):
                shutil.copy(os.path.join(src, f), d)
        path = os.path.join(d, "data", os.path.basename(shard))
        if raw is not None:
            with open(path, "wb") as f:
                f.write(raw)
        else:
            pq.write_table(pa.Table.from_pylist(rows2, schema=schema2 or schema), path)
        touched = next((i for i, (a, b) in enumerate(zip(rows, rows2 or [])) if a != b), 0)
        shown = uid_now or (rows[touched]["uid"] if rows else uid)
        variants.append({"name": name, "dir": d, "uid": shown, "mention": mention})

    # A null at every position (top-level column, frame field, hand field, MANO field, array element).
    # Legal nulls are the writer's nullable fields (dataset/schema.rs); the reader refuses the rest.
    legal_top = {"intrinsics_cost"}
    for f in table.schema:
        r2 = copy.deepcopy(rows)
        if f.name in ("fx", "fy", "cx", "cy"):
            r2[0][f.name] = None  # part of a K
            emit(f"null-{f.name}", r2, "partly null")
            continue
        r2[0][f.name] = None
        emit(f"null-{f.name}", r2, None if f.name in legal_top else f"`{f.name}`")
    r2 = copy.deepcopy(rows)
    for c in ("fx", "fy", "cx", "cy"):
        r2[0][c] = None
    emit("null-k", r2, None)
    for name in ("frame_index", "timestamp", "hands"):
        r2 = copy.deepcopy(rows)
        r2[0]["annotation"][0][name] = None
        emit(f"null-frame-{name}", r2, f"`{name}` of frame 0")
    r2 = copy.deepcopy(rows)
    r2[0]["annotation"][0] = None
    emit("null-frame", r2, "frame 0 is null")
    r2 = copy.deepcopy(rows)
    r2[0]["sentences"] = [None]
    emit("null-sentence", r2, "`sentences` holds a null")
    legal_hand = {"camera_t", "mano_params", "keypoints_3d", "reprojection_error", "rejection"}
    for name in first_hand(rows).keys():
        r2 = copy.deepcopy(rows)
        first_hand(r2)[name] = None
        emit(f"null-hand-{name}", r2, None if name in legal_hand else f"`{name}` of hand")
    for name in ("global_orient", "hand_pose", "betas"):
        r2 = copy.deepcopy(rows)
        first_hand(r2, want_mano=True)["mano_params"][name] = None
        emit(f"null-mano-{name}", r2, f"`mano_params.{name}`")
    for name in ("box_center", "keypoints_2d", "camera_t", "keypoints_3d"):
        r2 = copy.deepcopy(rows)
        h = first_hand(r2, want_mano=True)
        h[name][0] = None
        emit(f"null-in-{name}", r2, f"`{name}` of hand")
    r2 = copy.deepcopy(rows)
    for r in r2:
        for fr in r["annotation"]:
            if fr["hands"]:
                fr["hands"][0] = None
                break
        else:
            continue
        break
    emit("null-hand", r2, "is null")

    # Other shapes and types: refused by the schema check.
    def retype(path, new):
        fields = []
        for f in schema:
            if f.name == path:
                fields.append(pa.field(f.name, new, True))
            else:
                fields.append(f)
        return pa.schema(fields)

    r2 = copy.deepcopy(rows)
    emit("int64-vid_w", r2, "`vid_w`", retype("vid_w", pa.int64()))
    r2 = copy.deepcopy(rows)
    for r in r2:
        r["sentences"] = [s.encode() for s in r["sentences"]]
    emit("binary-sentences", r2, "`sentences`", retype("sentences", pa.list_(pa.binary())))
    hand_t = schema.field("annotation").type.value_type.field("hands").type.value_type
    bad_hand = pa.struct([pa.field(f.name, pa.list_(pa.float32(), 3) if f.name == "box_center" else f.type, True) for f in hand_t])
    frame_t = schema.field("annotation").type.value_type
    bad_frame = pa.struct([pa.field(f.name, pa.list_(bad_hand) if f.name == "hands" else f.type, True) for f in frame_t])
    r2 = copy.deepcopy(rows)
    for r in r2:
        for fr in r["annotation"]:
            for h in fr["hands"]:
                h["box_center"] = h["box_center"] + [0.0]
    emit("box_center-of-3", r2, "`annotation`", retype("annotation", pa.list_(bad_frame)))
    emit("no-annotation", [{k: v for k, v in r.items() if k != "annotation"} for r in rows], "`annotation` is missing",
         pa.schema([f for f in schema if f.name != "annotation"]))

    # Legal shapes with extreme values: read, and drawn or exported without a panic.
    r2 = copy.deepcopy(rows)
    h = first_hand(r2, want_mano=True)
    h["box_center"] = [math.nan, math.inf]
    h["box_size"] = 1e30
    h["keypoints_2d"] = [1e30 if i % 2 else -math.inf for i in range(42)]
    h["camera_t"] = [0.0, 0.0, 0.0]
    h["keypoints_3d"] = [math.nan] * 63
    emit("extreme-hand", r2, None)
    r2 = copy.deepcopy(rows)
    for r in r2:
        for fr in r["annotation"]:
            for h in fr["hands"]:
                if h["camera_t"] is not None:
                    h["camera_t"] = [1e30, -1e30, 1e30]
    emit("extreme-camera_t", r2, None)
    for name, value in (("vid_w", 0), ("vid_h", -7), ("vid_w", 2**31 - 1)):
        r2 = copy.deepcopy(rows)
        r2[0][name] = value
        emit(f"{name}-{value}", r2, None)
    r2 = copy.deepcopy(rows)
    r2[0]["annotation"][0]["timestamp"] = math.nan
    emit("nan-timestamp", r2, "`timestamp` of frame 0 is NaN")
    r2 = copy.deepcopy(rows)
    r2[0]["clip_start"] = math.inf
    emit("inf-clip_start", r2, "a time of the clip")
    r2 = copy.deepcopy(rows)
    r2[0]["annotation"] = []
    emit("no-frames", r2, "`annotation` holds no frames")
    r2 = copy.deepcopy(rows)
    for fr in r2[0]["annotation"]:
        fr["hands"] = []
        fr["frame_index"] = -(2**62)
    emit("no-hands", r2, None)
    r2 = copy.deepcopy(rows)
    r2[0]["uid"] = r2[0]["uid"] + "\u2028\u00e9"
    r2[0]["caption"] = "\u0000\u202e" * 1000
    emit("odd-text", r2, None)
    r2 = copy.deepcopy(rows)
    r2[0]["caption"] = "\u0000\u202e" * 5000
    emit("long-caption", r2, "`caption` is 20000 bytes; at most 16384")
    r2 = copy.deepcopy(rows)
    r2[0]["uid"] = r2[0]["uid"] + "\u0001"
    emit("control-uid", r2, "a control character", uid_now=r2[0]["uid"])
    r2 = copy.deepcopy(rows)
    r2[0]["video_id"] = "../../outside"
    emit("path-video_id", r2, "a path separator")
    emit("no-rows", [], None)
    with open(shard, "rb") as f:
        data = f.read()
    emit("truncated", None, "not Parquet", raw=data[: len(data) // 2])
    emit("not-parquet", None, "not Parquet", raw=b"PAR1" + b"\x00" * 64)
    for v in variants:
        print(json.dumps(v))


if __name__ == "__main__":
    main()
