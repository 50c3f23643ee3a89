//! Detection quality against MediaPipe 0.10.21's own video-mode output on the Pexels clip
//! (../shared/reference/expected): recall on the sampled frames where MediaPipe has a hand, landmark
//! error, handedness, and no hands on the two hand-free videos.

use crate::common::{read_rows, root, sample};
use std::collections::BTreeMap;

fn expected() -> BTreeMap<i64, (Vec<[f64; 2]>, String)> {
    let p = root().join("../shared/reference/expected/WolfgangLanger_Pexels.mediapipe_c1.json");
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap();
    j["frames"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, v)| {
            let pts = v["landmarks_px"].as_array().unwrap().iter().map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()]).collect();
            (k.parse().unwrap(), (pts, v["handedness"].as_str().unwrap().to_owned()))
        })
        .collect()
}

#[test]
fn pexels_recall_and_landmark_error_against_mediapipe() {
    let exp = expected();
    let rows = read_rows(&sample().out);
    let (mut with_hand, mut found, mut handed_ok) = (0, 0, 0);
    let mut errors = Vec::new();
    for r in rows.iter().filter(|r| r.video_id == "WolfgangLanger_Pexels") {
        for f in &r.frames {
            let Some((pts, label)) = exp.get(&f.frame_index) else {
                continue;
            };
            with_hand += 1;
            if f.hands.is_empty() {
                continue;
            }
            found += 1;
            // The detected hand nearest MediaPipe's.
            let (right, err) = f
                .hands
                .iter()
                .map(|(right, kp)| {
                    let e = (0..21)
                        .map(|i| ((kp[2 * i] as f64 - pts[i][0]).powi(2) + (kp[2 * i + 1] as f64 - pts[i][1]).powi(2)).sqrt())
                        .sum::<f64>()
                        / 21.0;
                    (*right, e)
                })
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            errors.push(err);
            // MediaPipe's label assumes a mirrored image: "Left" is a physical right hand.
            handed_ok += (right == (label == "Left")) as usize;
        }
    }
    assert!(with_hand >= 30, "only {with_hand} sampled frames have a MediaPipe hand");
    let recall = found as f64 / with_hand as f64;
    let mean = errors.iter().sum::<f64>() / errors.len() as f64;
    eprintln!("recall {found}/{with_hand} = {recall:.3}, landmark error {mean:.2} px");
    assert!(recall >= 0.95, "recall {recall:.3} ({found}/{with_hand})");
    assert!(mean < 3.0, "landmark mean error {mean:.2} px");
    assert!(handed_ok as f64 >= 0.95 * found as f64, "handedness agrees on {handed_ok}/{found}");
}

#[test]
fn no_hands_on_the_hand_free_videos() {
    let rows = read_rows(&sample().out);
    let negatives: Vec<_> = rows.iter().filter(|r| r.video_id == "carphone_pristine" || r.video_id == "bikes").collect();
    assert_eq!(negatives.len(), 4, "carphone 1 clip + bikes 3 clips");
    for r in negatives {
        for f in &r.frames {
            assert!(f.hands.is_empty(), "clip {} frame {} has {} hand(s)", r.uid, f.frame_index, f.hands.len());
        }
    }
}
