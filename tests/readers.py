"""Reads a dataset folder written by `egohafl build` with four independent readers and prints, as JSON,
what each saw: rows and hands per split. Used by tests/integration/readers.rs.

Usage: python3 tests/readers.py DATASET_DIR
"""
import glob
import json
import os
import sys

root = sys.argv[1]
shards = sorted(glob.glob(os.path.join(root, "data", "*.parquet")))
splits = sorted({os.path.basename(p).split("-")[0] for p in shards})
out = {"shards": len(shards)}


def hands_of(rows):
    return sum(len(f["hands"] or []) for r in rows for f in r["annotation"])


import pyarrow.parquet as pq

res = {}
for s in splits:
    t = pq.read_table([p for p in shards if os.path.basename(p).startswith(s + "-")])
    res[s] = {"rows": t.num_rows, "hands": hands_of(t.select(["annotation"]).to_pylist())}
    # Page index and content-defined chunking leave their marks in the footer.
    md = pq.ParquetFile([p for p in shards if os.path.basename(p).startswith(s + "-")][0]).metadata
    res[s]["compression"] = md.row_group(0).column(0).compression
    res[s]["has_offset_index"] = md.row_group(0).column(0).has_offset_index
    res[s]["has_column_index"] = md.row_group(0).column(0).has_column_index
out["pyarrow"] = res

import polars as pl

res = {}
for s in splits:
    df = pl.read_parquet(os.path.join(root, "data", f"{s}-*.parquet"))
    hands = df.select(pl.col("annotation").list.eval(pl.element().struct.field("hands").list.len()).list.sum()).to_series().sum()
    res[s] = {"rows": df.height, "hands": int(hands or 0)}
out["polars"] = res

import duckdb

res = {}
con = duckdb.connect()
for s in splits:
    pattern = os.path.join(root, "data", f"{s}-*.parquet")
    rows = con.execute(f"SELECT count(*) FROM read_parquet('{pattern}')").fetchone()[0]
    hands = con.execute(
        f"SELECT coalesce(sum(len(f.hands)), 0) FROM (SELECT unnest(annotation) AS f FROM read_parquet('{pattern}'))"
    ).fetchone()[0]
    res[s] = {"rows": int(rows), "hands": int(hands)}
out["duckdb"] = res

os.environ.setdefault("HF_DATASETS_OFFLINE", "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
import datasets

datasets.disable_progress_bars()
ds = datasets.load_dataset(root)
res = {}
for s in ds:
    res[s] = {"rows": ds[s].num_rows, "hands": hands_of(ds[s])}
out["datasets"] = res
out["datasets_features"] = sorted(ds[splits[0]].features.keys())
print(json.dumps(out))
