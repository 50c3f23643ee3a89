//! Every shard reads back in pyarrow, polars, duckdb and `datasets.load_dataset` (offline, through the
//! card's configs), and every reader's row and hand counts equal the build summary's.

use crate::common::{last_counts, python, root, sample};

#[test]
fn four_readers_agree_with_the_summary() {
    let s = sample();
    let j: serde_json::Value =
        serde_json::from_str(&python(&[root().join("tests/readers.py").to_str().unwrap(), s.out.to_str().unwrap()])).unwrap();
    let c = last_counts(&s.out);
    let n = |v: &serde_json::Value| v.as_u64().unwrap_or_else(|| panic!("not a count: {c}"));
    let (train, test, hands) = (n(&c["clips"]["train"]), n(&c["clips"]["test"]), n(&c["hands"]));
    let rows = train + test;
    assert!(rows > 0 && hands > 0 && test > 0, "{c}");
    assert_eq!(j["shards"], 2);
    for reader in ["pyarrow", "polars", "duckdb", "datasets"] {
        let r = &j[reader];
        let got_rows = r["train"]["rows"].as_u64().unwrap() + r["test"]["rows"].as_u64().unwrap();
        let got_hands = r["train"]["hands"].as_u64().unwrap() + r["test"]["hands"].as_u64().unwrap();
        assert_eq!(got_rows, rows, "{reader} rows");
        assert_eq!(got_hands, hands, "{reader} hands");
        assert_eq!(r["train"]["rows"].as_u64().unwrap(), train, "{reader} train rows");
        assert_eq!(r["test"]["rows"].as_u64().unwrap(), test, "{reader} test rows");
    }
    assert_eq!(j["pyarrow"]["train"]["compression"], "ZSTD");
    assert_eq!(j["pyarrow"]["train"]["has_offset_index"], true);
    assert_eq!(j["pyarrow"]["train"]["has_column_index"], true);
    let feats: Vec<&str> = j["datasets_features"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    for col in [
        "uid",
        "video_id",
        "start_second",
        "end_second",
        "caption",
        "fx",
        "fy",
        "cx",
        "cy",
        "vid_w",
        "vid_h",
        "annotation",
        "intrinsics_source",
    ] {
        assert!(feats.contains(&col), "datasets lacks {col}: {feats:?}");
    }
}

#[test]
fn card_has_configs_counts_and_provenance() {
    let s = sample();
    let card = std::fs::read_to_string(s.out.join("README.md")).unwrap();
    assert!(card.starts_with("---\n"));
    assert!(card.contains("configs:\n- config_name: default\n  data_files:\n  - split: train\n    path: data/train-*\n  - split: test\n    path: data/test-*\n"), "{card}");
    assert!(card.contains(&format!("| hands | {} |", last_counts(&s.out)["hands"])));
    // The sha256 of the vendored models, as in their NOTICE.
    assert!(card.contains("b67019ebef4b66ed9680e67c64cd5dfca9ed00e7a5207563252452dc3d0a1fda"));
    assert!(card.contains("ca655a424addff4a6dbd152d3e0b009237502af7d818ba61797e8661dd678725"));
    // No HaMeR export configured: the no-MANO mode, stated in the card.
    assert!(card.contains("Mode: `world-landmarks`"), "{card}");
    assert!(card.contains(&format!("egohafl {}", env!("CARGO_PKG_VERSION"))));
}

#[test]
fn the_card_parses_as_hub_metadata() {
    let s = sample();
    let out = python(&["-c", &format!(
        "from huggingface_hub import DatasetCard\nimport json\nc = DatasetCard.load({:?})\nd = c.data.to_dict()\n\
         print(json.dumps({{k: d.get(k) for k in ('license', 'license_name', 'task_categories', 'size_categories', 'pretty_name', 'configs')}}))\n\
         print('bibtex' in c.text and 'SFHand' in c.text)",
        s.out.join("README.md").display().to_string()
    )]);
    let mut lines = out.lines();
    let j: serde_json::Value = serde_json::from_str(lines.next().unwrap()).unwrap();
    // The sample's videos are not Ego4D's, and its config names no licence.
    assert_eq!(j["license"], "unknown");
    assert_eq!(j["license_name"], serde_json::Value::Null);
    assert_eq!(j["size_categories"], serde_json::json!(["n<1K"]));
    assert!(j["task_categories"].as_array().unwrap().iter().any(|t| t == "robotics"));
    assert_eq!(j["configs"][0]["data_files"][0]["path"], "data/train-*");
    assert_eq!(lines.next(), Some("True"), "the card cites the paper");
}
