"""Checks the numbers of `egohafl report`'s page against the same statistics computed here from the
shards with pyarrow and NumPy, as a lab's notebook would.

Usage: python3 tests/report_check.py DATASET DOM.html [OTHER]
DOM.html is the page as a browser holds it (`chromium --headless --dump-dom`). Every element with a
`data-stat` is read (its exact `data-value`); each statistic below is computed independently and must be
there: counts exactly, every other number to 1e-6 relative; and every figure's bin counts in
summary.json (beside the page) equal NumPy's of the same values. With OTHER, its side (`against.`) too.
Prints a JSON line {"checked": N, "figures": [...]} and exits 1 on the first mismatch.
"""
import glob
import json
import math
import os
import sys
from html.parser import HTMLParser

import numpy as np
import pyarrow.parquet as pq

REASONS = ["not_reconstructed", "non_finite", "placement_failed", "behind_camera", "depth_window"]


class Dom(HTMLParser):
    def __init__(self):
        super().__init__()
        self.stats, self.figures = {}, []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "data-stat" in a:
            self.stats[a["data-stat"]] = float(a["data-value"])
        if tag == "svg" and "data-figure" in a:
            self.figures.append(a["data-figure"])


def rows(dataset):
    for path in sorted(glob.glob(f"{dataset}/data/*.parquet")):
        split = path.rsplit("/", 1)[1].split("-")[0]
        for r in pq.read_table(path).to_pylist():
            yield split, r


def high_pass(series):
    """Per run of >= 3 consecutive present frames: (sum |h|^2, count) of h_t = x_t - (x_{t-1}+x_{t+1})/2."""
    out, run = [], []
    for p in list(series) + [None]:
        if p is not None:
            run.append(np.asarray(p, dtype=np.float64))
            continue
        if len(run) >= 3:
            x = np.stack(run)
            h = x[1:-1] - (x[:-2] + x[2:]) / 2
            out.append((float((h ** 2).sum()), len(h)))
        run = []
    return out


def side(dataset):
    counts, d, videos = {}, {k: [] for k in ["hands_per_frame", "depth_m", "box_size_px", "reprojection_error_px",
                                            "caption_words", "implied_size_m", "jitter_box_px", "jitter_camera_mm"]}, {}
    depth_split = {}
    for split, r in rows(dataset):
        c = counts.setdefault(split, dict(clips=0, frames=0, frames_with_hands=0, hands=0, right=0, left=0, hands_3d=0,
                                          rejections={k: 0 for k in REASONS}))
        depth_split.setdefault(split, [])
        c["clips"] += 1
        d["caption_words"].append(len(r["caption"].split()))
        v = videos.setdefault(r["video_id"], dict(splits=set(), clips=0, box=[0.0, 0], cam=[0.0, 0]))
        v["splits"].add(split)
        v["clips"] += 1
        fx = r["fx"]
        for f in r["annotation"]:
            hands = f["hands"]
            c["frames"] += 1
            c["frames_with_hands"] += len(hands) > 0
            d["hands_per_frame"].append(len(hands))
            for h in hands:
                c["hands"] += 1
                c["right" if h["is_right"] else "left"] += 1
                d["box_size_px"].append(h["box_size"])
                if h["rejection"] is not None:
                    c["rejections"][h["rejection"]] += 1
                if h["camera_t"] is None:
                    continue
                c["hands_3d"] += 1
                z = np.float64(np.float32(h["camera_t"][2]))
                d["depth_m"].append(z)
                depth_split[split].append(z)
                if h["reprojection_error"] is not None:
                    d["reprojection_error_px"].append(h["reprojection_error"])
                if fx is not None and fx > 0 and z > 0:
                    d["implied_size_m"].append(np.float64(h["box_size"]) * z / np.float64(fx))
        for right in (True, False):
            def one(f):
                of = [h for h in f["hands"] if h["is_right"] == right]
                return of[0] if len(of) == 1 else None
            boxes = [None if one(f) is None else one(f)["box_center"] for f in r["annotation"]]
            cams = [None if one(f) is None or one(f)["camera_t"] is None else np.asarray(one(f)["camera_t"], np.float64) * 1e3
                    for f in r["annotation"]]
            for (key, series, acc) in (("jitter_box_px", boxes, "box"), ("jitter_camera_mm", cams, "cam")):
                for sq, n in high_pass(series):
                    d[key].append(math.sqrt(sq / n))
                    v[acc][0] += sq
                    v[acc][1] += n
    for split, c in counts.items():
        c["videos"] = sum(split in v["splits"] for v in videos.values())
    total = {k: sum(c[k] for c in counts.values()) for k in ["clips", "frames", "frames_with_hands", "hands", "right", "left", "hands_3d"]}
    total["videos"] = len(videos)
    total["rejections"] = {k: sum(c["rejections"][k] for c in counts.values()) for k in REASONS}
    counts["total"] = total
    d["clips_per_video"] = [v["clips"] for v in videos.values()]
    d["video_jitter_box_px"] = [math.sqrt(v["box"][0] / v["box"][1]) for v in videos.values() if v["box"][1]]
    d["video_jitter_camera_mm"] = [math.sqrt(v["cam"][0] / v["cam"][1]) for v in videos.values() if v["cam"][1]]
    for split, z in depth_split.items():
        d[f"depth_m.{split}"] = z
    return counts, d


def stats(values):
    x = np.asarray(values, dtype=np.float64)
    if len(x) == 0:
        return {"count": 0}
    return {"count": len(x), "mean": x.mean(), "rms": math.sqrt((x ** 2).mean()), "min": x.min(), "max": x.max(),
            "p05": np.quantile(x, 0.05), "median": np.median(x), "p95": np.quantile(x, 0.95)}


def main():
    dataset, dom_path = sys.argv[1], sys.argv[2]
    other = sys.argv[3] if len(sys.argv) > 3 else None
    dom = Dom()
    dom.feed(open(dom_path, encoding="utf-8").read())
    checked = 0

    def expect(name, want, exact):
        nonlocal checked
        if name not in dom.stats:
            sys.exit(f"{name}: not on the page")
        got = dom.stats[name]
        ok = got == want if exact else math.isclose(got, want, rel_tol=1e-6, abs_tol=1e-12)
        if not ok:
            sys.exit(f"{name}: page {got!r}, numpy {want!r}")
        checked += 1

    for prefix, path in [("", dataset)] + ([("against.", other)] if other else []):
        counts, d = side(path)
        for split, c in counts.items():
            for k, v in c.items():
                if k == "rejections":
                    for r, n in v.items():
                        expect(f"{prefix}counts.{split}.rejections.{r}", n, True)
                else:
                    expect(f"{prefix}counts.{split}.{k}", v, True)
        for name, values in d.items():
            s = stats(values)
            expect(f"{prefix}dist.{name}.count", s["count"], True)
            for k, v in s.items():
                if k != "count":
                    expect(f"{prefix}dist.{name}.{k}", float(v), False)
        if prefix == "":
            z = d["implied_size_m"]
            expect("box_depth.hands", len(z), True)
            if z:
                expect("box_depth.median_size_m", float(np.median(z)), False)
    # The figures' bins (summary.json beside the page): each value in bin floor((x - lo) / width).
    summary = json.load(open(os.path.join(os.path.dirname(os.path.abspath(dom_path)), "summary.json")))
    for prefix, path, sides in [("", dataset, summary)] + ([("against.", other, summary)] if other else []):
        _, d = side(path)
        for name, values in d.items():
            dist = sides["distributions"][name]
            b = dist["other"]["bins"] if prefix else dist["bins"]
            x = np.asarray(values, dtype=np.float64)
            i = np.floor((x - b["lo"]) / b["width"])
            n = len(b["counts"])
            want = [int((i == k).sum()) for k in range(n)] + [int((i < 0).sum()), int((i >= n).sum())]
            got = b["counts"] + [b["below"], b["above"]]
            if want != got:
                sys.exit(f"{prefix}{name} bins: summary {got}, numpy {want}")
            checked += 1
    print(json.dumps({"checked": checked, "figures": dom.figures}))


main()
