//! Damaged shards (issue 17): a shard edited or rewritten by another tool, with a null at every position
//! of the schema, a null inside a fixed-size array, another shape or type, extreme values, no rows, or
//! cut short. `preview`, `export`, `compare` and `upload` give a clear error naming what is wrong, or
//! read the legal data; none panics (exit 101 never appears).

use crate::common::{egohafl, python, root, text};
use crate::fixture::Fixture;

#[test]
fn damaged_shards_give_clear_errors_never_a_panic() {
    let f = Fixture::built("");
    let mano = crate::common::mano_npz();
    let variants = f.path("variants");
    let listing = python(&[root().join("tests/shard_fuzz.py").to_str().unwrap(), f.out().to_str().unwrap(), variants.to_str().unwrap()]);
    let (mut refused, mut read) = (0, 0);
    for line in listing.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        let (name, dir, uid) = (v["name"].as_str().unwrap(), v["dir"].as_str().unwrap(), v["uid"].as_str().unwrap());
        let mention = v["mention"].as_str();
        let png = format!("{dir}.png");
        let runs = [
            ("export", egohafl(&["export", dir, &format!("{dir}.sfhand"), "--mano", mano.to_str().unwrap()])),
            ("preview", egohafl(&["preview", dir, uid, "-o", &png])),
            ("compare", egohafl(&["compare", f.out().to_str().unwrap(), dir])),
            ("upload", egohafl(&["upload", dir, "--repo", "me/fuzz", "--endpoint", "http://127.0.0.1:9"])),
        ];
        for (cmd, o) in &runs {
            let t = text(o);
            assert!(o.status.code() != Some(101) && !t.contains("panicked"), "{cmd} on {name} panicked: {t}");
        }
        // The readers that read every row refuse a damaged one, naming the field and the shard.
        for (cmd, o) in &runs[..2] {
            let t = text(o);
            match mention {
                Some(m) => {
                    assert!(
                        !o.status.success() && t.contains(m) && t.contains(".parquet"),
                        "{cmd} on {name}: wanted an error naming {m}: {t}"
                    );
                    refused += 1;
                }
                // Legal data: export reads it (it may still refuse what SFHand cannot load, saying why).
                None if *cmd == "export" => {
                    assert!(o.status.success() || t.contains("SFHand") || t.contains("no clip"), "{cmd} on {name}: {t}");
                    read += 1;
                }
                None => {}
            }
        }
        let upload = text(&runs[3].1);
        if mention.is_some() {
            assert!(
                upload.contains(".parquet") && !upload.contains("127.0.0.1"),
                "upload of {name} must refuse the shard before the Hub: {upload}"
            );
        }
    }
    assert!(refused >= 60 && read >= 10, "{refused} refusals, {read} reads: the fuzz did not run");
}
