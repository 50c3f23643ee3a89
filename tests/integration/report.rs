//! `egohafl report`: the page in a real browser (headless Chromium) against pyarrow/NumPy, numbers from
//! known rows, `--against` a build with a moved caption row, and the card's figure published by `upload`.

use crate::common::{egohafl, python, root, sample, text};
use egohafl::dataset::schema::{ClipRow, FrameRow, HandRow, Rejection};
use std::path::{Path, PathBuf};
use std::process::Command;

fn chromium(args: &[&str]) -> std::process::Output {
    let o = Command::new("chromium")
        .args(["--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--no-first-run", "--disable-dev-shm-usage"])
        .args(args)
        .output()
        .expect("chromium runs: `bash .ci/setup.sh --test` installs Debian's chromium");
    assert!(o.status.success(), "chromium {args:?}: {}", text(&o));
    o
}

fn report(dataset: &Path, dir: &Path, more: &[&str]) -> serde_json::Value {
    let mut args = vec!["report", dataset.to_str().unwrap(), "-o", dir.to_str().unwrap()];
    args.extend_from_slice(more);
    let o = egohafl(&args);
    assert!(o.status.success(), "{}", text(&o));
    serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap()
}

/// The page as the browser holds it (`--dump-dom`), written beside it.
fn dump_dom(page: &Path) -> PathBuf {
    let o = chromium(&["--dump-dom", &format!("file://{}", page.display())]);
    let dom = page.with_extension("dom.html");
    std::fs::write(&dom, &o.stdout).unwrap();
    dom
}

#[test]
fn the_page_in_a_browser_holds_what_numpy_computes_and_every_figure_draws() {
    let s = sample();
    let dir = tempfile::tempdir().unwrap();
    let rep = dir.path().join("report");
    let summary = report(&s.out, &rep, &[]);
    let page = rep.join("index.html");
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(!html.contains("<script") && !html.contains("http://") && !html.contains("https://"), "self-contained, no script");
    let dom = dump_dom(&page);
    let got: serde_json::Value = serde_json::from_str(
        python(&[root().join("tests/report_check.py").to_str().unwrap(), s.out.to_str().unwrap(), dom.to_str().unwrap()]).trim(),
    )
    .unwrap();
    assert!(got["checked"].as_u64().unwrap() > 120, "{got}");
    let figures: Vec<String> = got["figures"].as_array().unwrap().iter().map(|f| f.as_str().unwrap().to_owned()).collect();
    for want in ["hands_per_frame", "depth_m", "depth_m.train", "depth_m.test", "box_size_px", "reprojection_error_px", "clips_per_video"] {
        assert!(figures.iter().any(|f| f == want), "{want} not among {figures:?}");
    }
    for want in ["caption_words", "jitter_box_px", "jitter_camera_mm", "box_vs_depth"] {
        assert!(figures.iter().any(|f| f == want), "{want} not among {figures:?}");
    }
    assert_eq!(summary["total"]["clips"], 10);
    // A screenshot: where each figure lies comes from the same page with a script appended (the page
    // itself has none); each figure's box must hold drawn pixels, not one colour.
    let probe = rep.join("layout.html");
    let script = "<script>const r=[...document.querySelectorAll('svg[data-figure]')].map(e=>{const b=e.getBoundingClientRect();return [e.dataset.figure,b.x,b.y+scrollY,b.width,b.height]});const p=document.createElement('pre');p.id='layout';p.textContent=JSON.stringify({h:document.documentElement.scrollHeight,r});document.body.appendChild(p);</script>";
    std::fs::write(&probe, html.replace("</body>", &format!("{script}</body>"))).unwrap();
    let laid =
        String::from_utf8(chromium(&["--window-size=1280,900", "--dump-dom", &format!("file://{}", probe.display())]).stdout).unwrap();
    let json = laid.split("<pre id=\"layout\">").nth(1).and_then(|t| t.split("</pre>").next()).expect("the layout probe ran");
    let layout: serde_json::Value = serde_json::from_str(&json.replace("&quot;", "\"")).unwrap();
    let height = layout["h"].as_f64().unwrap().ceil() as u32;
    let shot = rep.join("shot.png");
    chromium(&[
        &format!("--window-size=1280,{height}"),
        &format!("--screenshot={}", shot.display()),
        &format!("file://{}", page.display()),
    ]);
    let img = image::open(&shot).unwrap().to_rgb8();
    let rects = layout["r"].as_array().unwrap();
    assert_eq!(rects.len(), figures.len());
    for r in rects {
        let (name, x, y, w, h) =
            (r[0].as_str().unwrap(), r[1].as_f64().unwrap(), r[2].as_f64().unwrap(), r[3].as_f64().unwrap(), r[4].as_f64().unwrap());
        assert!(w > 100.0 && h > 100.0, "{name} is {w} x {h}");
        let mut colours = std::collections::BTreeSet::new();
        let mut inked = 0;
        for py in (y as u32 + 2)..((y + h) as u32 - 2).min(img.height()) {
            for px in (x as u32 + 2)..((x + w) as u32 - 2).min(img.width()) {
                let p = img.get_pixel(px, py).0;
                colours.insert(p);
                inked += usize::from(p != [255, 255, 255]);
            }
        }
        assert!(colours.len() >= 8 && inked > 1500, "{name}: {} colours, {inked} drawn pixels", colours.len());
    }
}

#[test]
fn previews_of_the_worst_clips_are_embedded_pngs_of_those_clips() {
    let s = sample();
    let dir = tempfile::tempdir().unwrap();
    let summary = report(&s.out, dir.path(), &["--previews", "2"]);
    let html = std::fs::read_to_string(dir.path().join("index.html")).unwrap();
    let worst: Vec<String> = ["rejection_rate", "reprojection_error_px", "jitter_box_px", "jitter_camera_mm"]
        .iter()
        .flat_map(|m| summary["worst"][m].as_array().cloned().unwrap_or_default())
        .map(|r| r["worst_clip"].as_str().unwrap().to_owned())
        .fold(Vec::new(), |mut v, u| {
            if !v.contains(&u) {
                v.push(u);
            }
            v
        });
    assert!(worst.len() >= 2, "{summary}");
    for uid in &worst[..2] {
        let at = html.find(&format!("data-preview=\"{uid}\"")).unwrap_or_else(|| panic!("no preview of {uid}"));
        let b64 = html[at..].split("base64,").nth(1).unwrap().split('"').next().unwrap();
        let file = dir.path().join("p.png");
        std::fs::write(&file, from_base64(b64)).unwrap();
        // The preview PNG says which clip it shows (its `egohafl:clip` text chunk).
        assert_eq!(crate::cli::png_text(&file)["uid"], uid.as_str());
    }
    assert_eq!(html.matches("data-preview=").count(), 2);
}

fn from_base64(t: &str) -> Vec<u8> {
    let val = |c: u8| b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/".iter().position(|&x| x == c).unwrap() as u32;
    let mut out = Vec::new();
    for q in t.as_bytes().chunks(4) {
        let digits: Vec<u32> = q.iter().filter(|&&c| c != b'=').map(|&c| val(c)).collect();
        let n = digits.iter().enumerate().fold(0u32, |n, (i, d)| n | d << (18 - 6 * i));
        out.extend(n.to_be_bytes()[1..digits.len()].iter());
    }
    out
}

fn hand(is_right: bool, center: [f32; 2], size: f32, cam: Option<[f32; 3]>, err: f32, rejection: Option<Rejection>) -> HandRow {
    HandRow {
        is_right,
        score: 0.9,
        handedness: 0.9,
        box_center: center,
        box_size: size,
        keypoints_2d: [[center[0], center[1]]; 21],
        camera_t: cam,
        mano: None,
        keypoints_3d: cam.map(|_| vec![0.0; 63]),
        reprojection_error: cam.map(|_| err),
        rejection,
    }
}

fn clip(uid: &str, video: &str, start: f64, frames: Vec<Vec<HandRow>>) -> ClipRow {
    ClipRow {
        uid: uid.into(),
        video_id: video.into(),
        start_second: start,
        end_second: start + 3.0,
        clip_start: start,
        clip_end: start + 3.0,
        caption: "#C C picks up the cup .".into(),
        sentences: vec!["#C C picks up the cup .".into()],
        k: Some([500.0, 500.0, 320.0, 240.0]),
        vid_w: 640,
        vid_h: 480,
        intrinsics_source: "egovid".into(),
        intrinsics_cost: None,
        frames: frames
            .into_iter()
            .enumerate()
            .map(|(i, hands)| FrameRow { frame_index: i as i64 * 5, timestamp: start + i as f64 * 0.1875, hands })
            .collect(),
    }
}

/// A dataset of chosen rows: video `va` (train, 2 clips): a right hand on every frame whose box centre
/// zig-zags by 6 px (jitter 6 px), at 0.5 m (camera jitter 0), box 100 px with fx 500 (implied size
/// 0.1 m), reprojection error 2 px; a left hand on frames 0-7 whose 3D was rejected (`depth_window`).
/// Video `vb` (test, 1 clip): a right hand at 1.0 m, box 400 px (implied 0.8 m: 8x the median, an
/// outlier), error 5 px, not moving.
fn known_rows(dir: &Path) {
    let va = |uid: &str, start: f64| {
        let frames = (0..16)
            .map(|t| {
                let mut hs = vec![hand(true, [100.0 + 6.0 * (t % 2) as f32, 200.0], 100.0, Some([0.1, 0.0, 0.5]), 2.0, None)];
                if t < 8 {
                    hs.push(hand(false, [300.0 + 4.0 * t as f32, 200.0], 80.0, None, 0.0, Some(Rejection::DepthWindow)));
                }
                hs
            })
            .collect();
        clip(uid, "va", start, frames)
    };
    let vb = clip("vb_0", "vb", 0.0, (0..16).map(|_| vec![hand(true, [320.0, 240.0], 400.0, Some([0.0, 0.0, 1.0]), 5.0, None)]).collect());
    let data = dir.join("data");
    std::fs::create_dir_all(&data).unwrap();
    let props = egohafl::dataset::shard::writer_properties(&Default::default()).unwrap();
    egohafl::dataset::shard::write_shard(&data, "train-00000-of-00001.parquet", &[va("va_0", 0.0), va("va_3", 3.0)], &props).unwrap();
    egohafl::dataset::shard::write_shard(&data, "test-00000-of-00001.parquet", &[vb], &props).unwrap();
    std::fs::write(dir.join("README.md"), "---\nconfigs: []\n---\n# known rows\n").unwrap();
}

#[test]
fn known_rows_give_their_numbers_back() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("known");
    known_rows(&ds);
    let s = report(&ds, &dir.path().join("r"), &[]);
    let (train, test) = (&s["counts"]["train"], &s["counts"]["test"]);
    assert_eq!((train["clips"].as_u64(), train["videos"].as_u64(), train["frames"].as_u64()), (Some(2), Some(1), Some(32)));
    assert_eq!(
        (train["hands"].as_u64(), train["right"].as_u64(), train["left"].as_u64(), train["hands_3d"].as_u64()),
        (Some(48), Some(32), Some(16), Some(32))
    );
    assert_eq!(train["rejections"]["depth_window"], 16);
    assert_eq!((test["clips"].as_u64(), test["hands"].as_u64()), (Some(1), Some(16)));
    assert_eq!(s["total"]["videos"], 2);
    let d = &s["distributions"];
    let num = |v: &serde_json::Value| v.as_f64().unwrap();
    // Hands per frame: 16 frames with 2 (va, t < 8, twice), 16 with 1 (va) + 16 (vb).
    assert_eq!(d["hands_per_frame"]["bins"]["counts"], serde_json::json!([0, 32, 16]));
    assert_eq!(num(&d["depth_m"]["median"]), 0.5);
    assert_eq!((num(&d["depth_m.train"]["median"]), num(&d["depth_m.test"]["median"])), (0.5, 1.0));
    assert_eq!(num(&d["reprojection_error_px"]["max"]), 5.0);
    // Jitter per followed hand: va's right hands 6 px (two runs), its left hands 0 (straight), vb's 0.
    assert_eq!(d["jitter_box_px"]["count"], 5);
    assert_eq!((num(&d["jitter_box_px"]["max"]), num(&d["jitter_box_px"]["median"])), (6.0, 0.0));
    assert!((num(&d["jitter_box_px"]["rms"]) - (72.0f64 / 5.0).sqrt()).abs() < 1e-12);
    assert_eq!(num(&d["jitter_camera_mm"]["max"]), 0.0);
    // Per video, pooled: va's 2 x 14 residuals of 6 px and 2 x 6 of 0.
    let va_jitter = (2.0 * 14.0 * 36.0f64 / 40.0).sqrt();
    assert!((num(&s["worst"]["jitter_box_px"][0]["jitter_box_px"]) - va_jitter).abs() < 1e-12, "{}", s["worst"]);
    assert_eq!(s["worst"]["jitter_box_px"][0]["video"], "va");
    assert_eq!(s["worst"]["reprojection_error_px"][0]["video"], "vb");
    assert_eq!(s["worst"]["rejection_rate"][0]["video"], "va");
    assert!((num(&s["worst"]["rejection_rate"][0]["rejection_rate"]) - 1.0 / 3.0).abs() < 1e-12);
    // Box against depth: the median implied size is va's 0.1 m; vb (0.8 m) is the one outlier, named.
    let bd = &s["box_depth"];
    assert_eq!((num(&bd["median_size_m"]), bd["outlier_videos"].as_u64()), (0.1, Some(1)));
    assert_eq!(bd["outliers"][0]["video"], "vb");
    assert!((num(&bd["outliers"][0]["size_ratio"]) - 8.0).abs() < 1e-9);
    let page = std::fs::read_to_string(dir.path().join("r/index.html")).unwrap();
    assert!(page.contains("egohafl preview ") && page.contains(" vb_0 -o vb_0.png"), "the worst clip's preview command");
}

/// The sample's inputs in a folder of their own, captions with a `uid` column (EgoHOD's), the clip
/// `pexels-b` at `start`..`start + 3`.
fn sample_with_uids(dir: &Path, start: f64) -> PathBuf {
    let src = std::fs::read_to_string(root().join("manifests/sample/captions.csv")).unwrap();
    let mut lines = vec!["uid,video_id,start_second,end_second,text".to_owned()];
    for (i, l) in src.lines().skip(1).enumerate() {
        let l = if i == 1 { l.replacen("3.0,6.0", &format!("{start:.1},{:.1}", start + 3.0), 1) } else { l.to_owned() };
        lines.push(format!("{},{l}", if i == 1 { "pexels-b".to_owned() } else { format!("row-{i}") }));
    }
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("captions.csv"), lines.join("\n") + "\n").unwrap();
    for f in ["manifest.csv", "intrinsics.csv", "test_videos.txt"] {
        std::fs::copy(root().join("manifests/sample").join(f), dir.join(f)).unwrap();
    }
    let toml = std::fs::read_to_string(root().join("manifests/sample.toml"))
        .unwrap()
        .replace("sample/", "")
        .replace("\"../.cache/videos\"", &format!("\"{}\"", root().join(".cache/videos").display()))
        .replace("dir = \"../out/sample\"", "dir = \"out\"");
    std::fs::write(dir.join("sample.toml"), toml).unwrap();
    let out = dir.join("out");
    crate::common::build(&dir.join("sample.toml"), &out, 2);
    out
}

#[test]
fn against_a_build_with_a_moved_caption_row_names_that_clip_and_overlays_what_moved() {
    let dir = tempfile::tempdir().unwrap();
    let a = sample_with_uids(&dir.path().join("a"), 3.0);
    let b = sample_with_uids(&dir.path().join("b"), 12.0);
    let rep = dir.path().join("rep");
    let s = report(&b, &rep, &["--against", a.to_str().unwrap()]);
    let c = &s["against"]["changes"];
    assert_eq!(
        (c["changed"].as_u64(), c["added"].as_u64(), c["removed"].as_u64(), c["unchanged"].as_u64()),
        (Some(1), Some(0), Some(0), Some(9)),
        "{c}"
    );
    assert_eq!(c["changed_uids"], serde_json::json!(["pexels-b"]));
    assert_eq!(c["videos"][0]["video"], "WolfgangLanger_Pexels");
    assert_eq!(c["videos"][0]["changed"], 1);
    let d = &s["distributions"];
    let bins = |name: &str| (d[name]["bins"]["counts"].clone(), d[name]["other"]["bins"]["counts"].clone());
    // The moved clip's 16 hands are gone (3-6 s has a hand on every frame, 12-15 s none): the frames
    // with hands and the depths differ; the captions and clips per video do not.
    let (now, before) = bins("hands_per_frame");
    assert_ne!(now, before, "hands per frame");
    assert_eq!(d["depth_m"]["count"].as_u64().unwrap() + 16, d["depth_m"]["other"]["count"].as_u64().unwrap());
    let (now, before) = bins("caption_words");
    assert_eq!(now, before);
    let (now, before) = bins("clips_per_video");
    assert_eq!(now, before);
    // The page overlays them (the other side's outline) and says so in its numbers, as the browser reads it.
    let dom = dump_dom(&rep.join("index.html"));
    let got =
        python(&[root().join("tests/report_check.py").to_str().unwrap(), b.to_str().unwrap(), dom.to_str().unwrap(), a.to_str().unwrap()]);
    assert!(got.contains("\"checked\""), "{got}");
    let html = std::fs::read_to_string(rep.join("index.html")).unwrap();
    assert!(html.contains("data-stat=\"changes.changed\" data-value=\"1\"") && html.contains("stroke=\"#e07b00\""), "overlay drawn");
    // Against the release's Parquet of the same build (its columns: the annotated window as float32
    // times, the caption as one string): the same clips, none changed (a two-sentence caption is the
    // same text), and the page says hands were not compared.
    let hub = dir.path().join("hub");
    crate::streaming::copy_with(
        &b,
        &hub,
        "    f32 = lambda c: pc.cast(t[c], pa.float32())\n    t = pa.table({'uid': t['uid'], 'video_id': t['video_id'], 'start_second': f32('clip_start'), 'end_second': f32('clip_end'), 'caption': t['caption'], 'fx': t['fx'], 'fy': t['fy'], 'cx': t['cx'], 'cy': t['cy'], 'vid_w': t['vid_w'], 'vid_h': t['vid_h']})",
    );
    let s = report(&b, &dir.path().join("rep-hub"), &["--against", hub.to_str().unwrap()]);
    let c = &s["against"]["changes"];
    assert_eq!(
        (c["changed"].as_u64(), c["added"].as_u64(), c["removed"].as_u64(), c["unchanged"].as_u64()),
        (Some(0), Some(0), Some(0), Some(10)),
        "{c}"
    );
    assert_eq!((&s["against"]["hands_compared"], &s["against"]["total"]["clips"]), (&serde_json::json!(false), &serde_json::json!(10)));
    let html = std::fs::read_to_string(dir.path().join("rep-hub/index.html")).unwrap();
    assert!(html.contains("The other side is a clip list"));
}

#[test]
fn the_card_shows_the_report_figure_and_upload_publishes_it() {
    let s = sample();
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("sample");
    let o = Command::new("cp").args(["-a", s.out.to_str().unwrap(), ds.to_str().unwrap()]).output().unwrap();
    assert!(o.status.success());
    for _ in 0..2 {
        report(&ds, &dir.path().join("r"), &["--card"]);
    }
    let card = std::fs::read_to_string(ds.join("README.md")).unwrap();
    assert_eq!(card.matches("<!-- egohafl report: begin -->").count(), 1, "one section after two runs");
    assert!(card.contains("](egohafl-quality.png)"), "{card}");
    assert!(card.starts_with(&std::fs::read_to_string(s.out.join("README.md")).unwrap()), "the build's card is kept as it was");
    let fig = image::open(ds.join("egohafl-quality.png")).unwrap().to_rgb8();
    let colours: std::collections::BTreeSet<[u8; 3]> = fig.pixels().map(|p| p.0).collect();
    assert!(colours.len() > 20, "{} colours", colours.len());
    // The figure is a function of the shards: a copy of the dataset elsewhere draws the same bytes.
    let ds2 = dir.path().join("elsewhere");
    let o = Command::new("cp").args(["-a", s.out.to_str().unwrap(), ds2.to_str().unwrap()]).output().unwrap();
    assert!(o.status.success());
    report(&ds2, &dir.path().join("r2"), &["--card"]);
    assert_eq!(std::fs::read(ds.join("egohafl-quality.png")).unwrap(), std::fs::read(ds2.join("egohafl-quality.png")).unwrap());
    let files: Vec<String> = egohafl::publish::hub::dataset_files(&ds).unwrap().into_iter().map(|f| f.path_in_repo).collect();
    assert!(files.contains(&"egohafl-quality.png".to_owned()), "{files:?}");
    assert!(!files.iter().any(|f| f.contains("index.html") || f.contains("summary")), "{files:?}");
    // Uploaded to the stand-in Hub with the card.
    let hub = crate::publish::Hub::start("xet", "0");
    let home = tempfile::tempdir().unwrap();
    let o = crate::publish::upload_cmd(&hub, &ds, "lab/egohafl-card", home.path()).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let tree = hub.tree();
    let f = &tree["repos"]["lab/egohafl-card"]["revs"]["main"]["egohafl-quality.png"];
    assert_eq!(f["size"], std::fs::metadata(ds.join("egohafl-quality.png")).unwrap().len(), "{tree}");
    // A card without the section (a build writes its own) does not publish the figure.
    std::fs::copy(s.out.join("README.md"), ds.join("README.md")).unwrap();
    let files: Vec<String> = egohafl::publish::hub::dataset_files(&ds).unwrap().into_iter().map(|f| f.path_in_repo).collect();
    assert!(!files.contains(&"egohafl-quality.png".to_owned()), "{files:?}");
}
