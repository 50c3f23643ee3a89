//! The command line: config errors, plan, preview.

use crate::common::{egohafl, root, sample, text};

#[test]
fn unknown_config_keys_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let c = dir.path().join("c.toml");
    std::fs::write(&c, "[inputs]\nvideos_dir = 'v'\ncaptions = 'c.csv'\n[detect]\nscop = 'video'\n").unwrap();
    let o = egohafl(&["build", c.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).contains("scop"), "{}", text(&o));
}

#[test]
fn plan_lists_clips_per_split() {
    let o = egohafl(&["plan", root().join("manifests/sample.toml").to_str().unwrap()]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("clips planned: 10"), "{t}");
    assert!(t.contains("train: 7 clips") && t.contains("test: 3 clips"), "{t}");
}

#[test]
fn preview_draws_a_contact_sheet_with_hands() {
    let s = sample();
    let png = s.out.parent().unwrap().join("clip.png");
    let o = egohafl(&["preview", s.out.to_str().unwrap(), "WolfgangLanger_Pexels_3.0", "-o", png.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let img = image::open(&png).unwrap().to_rgb8();
    // 4 x 4 tiles of 320 x 180 (the clip is 640 x 360), then the 360-px trajectory panel.
    assert_eq!((img.width(), img.height()), (1280 + 360, 720));
    // Right hands are drawn in orange: the 3-6 s clip has a hand in most frames.
    let orange = img.pixels().filter(|p| p[0] > 200 && (90..150).contains(&p[1]) && p[2] < 60).count();
    assert!(orange > 200, "only {orange} orange pixels");
    // The 3D joints, reprojected with K, in green over the frames.
    let green = img.pixels().filter(|p| p[1] > 200 && p[0] < 80 && p[2] < 80).count();
    assert!(green > 100, "only {green} reprojected-joint pixels");
    // The trajectory panel has the right hand's path (orange) in it.
    let panel_orange = (1280..1640)
        .flat_map(|x| (0..720).map(move |y| (x, y)))
        .filter(|&(x, y)| {
            let p = img.get_pixel(x, y);
            p[0] > 200 && (90..150).contains(&p[1]) && p[2] < 60
        })
        .count();
    assert!(panel_orange > 20, "trajectory panel: {panel_orange} orange pixels");
    let o = egohafl(&["preview", s.out.to_str().unwrap(), "no_such_clip", "-o", png.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(text(&o).contains("no_such_clip"));
}
