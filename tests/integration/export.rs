//! `egohafl export --format sfhand`: loaded exactly the way SFHand's loader does (pandas, lmdb, pickle)
//! and compared value by value with the Parquet rows, with numpy 2.x and with numpy 1.23.

use crate::common::{egohafl, python, root, text};

#[test]
fn the_sfhand_export_loads_like_sfhand_and_matches_the_parquet() {
    let dir = tempfile::tempdir().unwrap();
    let ds = &crate::common::sample_hamer().out;
    let out = dir.path().join("sfhand");
    let o = egohafl(&[
        "export",
        "--format",
        "sfhand",
        ds.to_str().unwrap(),
        out.to_str().unwrap(),
        "--mano",
        crate::common::mano_npz().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        out.join("EgoHaFL_train.csv").is_file() && out.join("EgoHaFL_test.csv").is_file() && out.join("EgoHaFL_lmdb/data.mdb").is_file()
    );
    let j: serde_json::Value = serde_json::from_str(
        python(&[root().join("tests/sfhand_loader.py").to_str().unwrap(), out.to_str().unwrap(), ds.to_str().unwrap()]).trim(),
    )
    .unwrap();
    assert_eq!(j["clips"], 10, "{j}");
    assert!(j["hands"].as_u64().unwrap() >= 30, "{j}");
    assert!(j["values"].as_u64().unwrap() > 1000, "{j}");
    assert!(j["frames_kept"].as_u64().unwrap() > 0, "{j}");
    assert!(j["max_projection_gap_px"].as_f64().unwrap() < 1e-2, "the CSV's K is the pixel frame of vid_w x vid_h: {j}");
    // vertices from the MANO file
    let v = python(&["-c", &format!(
        "import lmdb, pickle\nenv = lmdb.open('{}/EgoHaFL_lmdb', readonly=True, lock=False)\n\
         with env.begin() as t:\n    fr = [f for f in pickle.loads(t.get(b'WolfgangLanger_Pexels_3.0')) if f]\nprint(fr[0]['vertices'].shape, fr[0]['vertices'].dtype)",
        out.display()
    )]);
    assert!(v.contains("(1, 778, 3) float32"), "{v}");
    // numpy 1.23 (set up by .ci/setup.sh --test) loads the same pickles.
    let old = root().join(".cache/py-numpy123/bin/python");
    assert!(old.is_file(), "{} missing: run `bash .ci/setup.sh --test`", old.display());
    let o = std::process::Command::new(&old)
        .args([root().join("tests/sfhand_loader.py").to_str().unwrap(), out.to_str().unwrap(), ds.to_str().unwrap(), "--no-parquet"])
        .output()
        .unwrap();
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("\"numpy\": \"1.23.5\"") && t.contains("\"clips\": 10"), "{t}");
}

/// An export SFHand's loader could not read is refused before anything is written, saying what to add.
#[test]
fn exports_sfhand_cannot_read_are_refused_with_what_to_add() {
    let s = crate::common::sample(); // world-landmarks: no MANO parameters
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sfhand");
    let o = egohafl(&["export", s.out.to_str().unwrap(), out.to_str().unwrap()]);
    let t = text(&o);
    assert!(!o.status.success() && t.contains("reads `mano_params` and `vertices`") && t.contains("hamer mode"), "{t}");
    assert!(!out.exists(), "nothing written");
    // HaMeR mode without a MANO file: no vertices, so the export asks for --mano.
    let f = crate::fixture::Fixture::built("");
    let o = egohafl(&["export", f.out().to_str().unwrap(), out.to_str().unwrap()]);
    let t = text(&o);
    assert!(!o.status.success() && t.contains("--mano"), "{t}");
    assert!(!out.exists(), "nothing written");
}

/// Rebuilds alternating two configs (the pexels K at 770 px and at 600 px) during 25 exports: every
/// export is one build's rows (its lists' pexels K all one of the two) or is refused, naming the
/// change; none mixes shards of two builds.
#[test]
fn an_export_during_rebuilds_is_one_builds_rows_or_refused() {
    use crate::fixture::{Fixture, INTRINSICS};
    let f = Fixture::built("");
    f.write("k2.csv", &INTRINSICS.replace("770,770", "600,600"));
    let base = std::fs::read_to_string(f.config()).unwrap();
    f.write("other.toml", &base.replace("k.csv", "k2.csv"));
    let (out, mano) = (f.out(), crate::common::mano_npz());
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let rebuilds = {
        let (stop, out) = (stop.clone(), out.clone());
        let configs = [f.path("other.toml"), f.config()];
        std::thread::spawn(move || {
            let mut n = 0;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let c = &configs[n % 2];
                let o = egohafl(&["build", c.to_str().unwrap(), "--output", out.to_str().unwrap(), "--quiet", "--force", "--threads", "1"]);
                assert!(o.status.success(), "{}", text(&o));
                n += 1;
            }
            n
        })
    };
    let (mut whole, mut refused, mut seen) = (0, 0, std::collections::BTreeSet::new());
    for i in 0..25 {
        let dest = f.path(&format!("export-{i}"));
        let o = egohafl(&["export", out.to_str().unwrap(), dest.to_str().unwrap(), "--mano", mano.to_str().unwrap()]);
        let t = text(&o);
        if !o.status.success() {
            assert!(t.contains("changed while it was read") || t.contains("has no card"), "export {i}: {t}");
            refused += 1;
            continue;
        }
        let mut ks = std::collections::BTreeSet::new();
        for split in ["train", "test"] {
            let csv = std::fs::read_to_string(dest.join(format!("EgoHaFL_{split}.csv"))).unwrap();
            ks.extend(csv.lines().skip(1).filter(|l| l.contains(",pexels,")).map(|l| l.split(',').rev().nth(5).unwrap().to_owned()));
        }
        assert!(ks.len() <= 1, "export {i} mixes two builds: pexels fx {ks:?}");
        seen.extend(ks);
        whole += 1;
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let builds = rebuilds.join().unwrap();
    assert!(builds >= 2 && whole > 0, "{builds} rebuilds, {whole} exports whole, {refused} refused");
    eprintln!("{builds} rebuilds, {whole} exports whole ({seen:?}), {refused} refused");
}
