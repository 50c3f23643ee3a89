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

fn count(img: &image::RgbImage, x: std::ops::Range<u32>, y: std::ops::Range<u32>, f: impl Fn(&image::Rgb<u8>) -> bool) -> usize {
    x.flat_map(|x| y.clone().map(move |y| (x, y))).filter(|&(x, y)| f(img.get_pixel(x, y))).count()
}

fn orange(p: &image::Rgb<u8>) -> bool {
    p[0] > 200 && (90..150).contains(&p[1]) && p[2] < 60
}

#[test]
fn preview_draws_a_contact_sheet_with_hands() {
    let s = sample();
    let png = s.out.parent().unwrap().join("clip.png");
    let o = egohafl(&["preview", s.out.to_str().unwrap(), "WolfgangLanger_Pexels_3.0", "-o", png.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let img = image::open(&png).unwrap().to_rgb8();
    // A 64-px header, 4 x 4 tiles of 320 x 180 (the clip is 640 x 360), the 360-px trajectory panel.
    assert_eq!((img.width(), img.height()), (1280 + 360, 64 + 720));
    // The header holds text (uid, caption) and the legend's four colours.
    let lit = count(&img, 0..1640, 0..40, |p| p[0] > 200 && p[1] > 200 && p[2] > 200);
    assert!(lit > 500, "header text: {lit} light pixels");
    // Right hands are drawn in orange: the 3-6 s clip has a hand in most frames.
    assert!(count(&img, 0..1280, 64..784, orange) > 200);
    // The 3D joints, reprojected with the row's K, in the right side's lighter colour (yellow).
    let yellow = count(&img, 0..1280, 64..784, |p| p[0] > 200 && p[1] > 200 && p[2] < 60);
    assert!(yellow > 100, "only {yellow} reprojected-joint pixels");
    // Each tile is labelled (time, hands): light pixels on the dark label strip of the first tile.
    assert!(count(&img, 0..320, 64..80, |p| p[0] > 200 && p[1] > 200 && p[2] > 200) > 40);
    // The trajectory panel has the right hand's path and its axes' labels.
    assert!(count(&img, 1280..1640, 64..784, orange) > 20);
    assert!(count(&img, 1280..1640, 64..784, |p| p[0] > 180 && p[1] > 180 && p[2] > 180) > 200, "axis labels");
    let o = egohafl(&["preview", s.out.to_str().unwrap(), "no_such_clip", "-o", png.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(text(&o).contains("no_such_clip"));
}

/// A mirrored copy of the Pexels clip has a left hand: drawn in blue, its reprojection in cyan, its path
/// in blue in the trajectory panel.
#[test]
fn preview_shows_left_hands_in_their_own_colours() {
    let f = crate::fixture::Fixture::new("");
    let src = f.path("videos/pexels.mp4");
    crate::common::ffmpeg(&[
        "-i",
        src.to_str().unwrap(),
        "-vf",
        "hflip",
        "-c:v",
        "libx264",
        "-preset",
        "ultrafast",
        "-an",
        f.path("videos/mirror.mp4").to_str().unwrap(),
    ]);
    f.write("manifest.csv", "video_uid,path\nmirror,mirror.mp4\n");
    f.write("captions.csv", "video_id,start_second,end_second,text\nmirror,3.0,6.0,C raises the left hand.\n");
    let cfg = std::fs::read_to_string(f.config()).unwrap().replace("[reconstruct]\nmodel = \"hamer.onnx\"\n", "");
    f.write("build.toml", &cfg);
    f.build();
    let png = f.path("mirror.png");
    let o = egohafl(&["preview", f.out().to_str().unwrap(), "mirror_3.0", "-o", png.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let img = image::open(&png).unwrap().to_rgb8();
    let blue = |p: &image::Rgb<u8>| p[0] < 40 && (110..170).contains(&p[1]) && p[2] > 220;
    let cyan = |p: &image::Rgb<u8>| p[0] < 40 && p[1] > 210 && p[2] > 210;
    assert!(count(&img, 0..1280, 64..784, blue) > 200, "left hands in blue");
    assert!(count(&img, 0..1280, 64..784, cyan) > 100, "left reprojections in cyan");
    assert_eq!(count(&img, 0..1280, 64..784, orange), 0, "no right hand on the mirrored clip");
    assert!(count(&img, 1280..1640, 64..784, blue) > 20, "the left hand's path");
}

/// The subcommands a `--help` lists under "Commands:" (the `help` entry left out).
fn subcommands(help: &str) -> Vec<String> {
    help.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .map(str::to_owned)
        .collect()
}

/// Every argument and option of every subcommand (bench's included) says what it is in `--help`.
#[test]
fn every_help_argument_has_a_description() {
    let top = text(&egohafl(&["--help"]));
    let mut commands: Vec<Vec<String>> = subcommands(&top).into_iter().map(|c| vec![c]).collect();
    let bench = text(&egohafl(&["bench", "--help"]));
    commands.extend(subcommands(&bench).into_iter().map(|c| vec!["bench".to_owned(), c]));
    assert!(commands.len() >= 15, "{commands:?}");
    let mut bare = Vec::new();
    for c in &commands {
        let mut args: Vec<&str> = c.iter().map(String::as_str).collect();
        args.push("--help");
        let help = text(&egohafl(&args));
        let lines: Vec<&str> = help.lines().collect();
        for (i, l) in lines.iter().enumerate() {
            let entry = l.starts_with("  <") || l.starts_with("  -");
            if !entry || l.contains("--help") || l.contains("--version") {
                continue;
            }
            // `  <SPEC>  Description` on one line, or the description on the next, indented deeper.
            let spec_end = l.trim_start().find("  ").map(|p| p + 2);
            let same_line = spec_end.is_some_and(|p| !l.trim_start()[p..].trim().is_empty());
            let next = lines.get(i + 1).copied().unwrap_or("");
            let next_line = next.starts_with("          ") && !next.trim().is_empty();
            if !same_line && !next_line {
                bare.push(format!("{}: {}", c.join(" "), l.trim()));
            }
        }
    }
    assert!(bare.is_empty(), "arguments without a description:\n{}", bare.join("\n"));
}
