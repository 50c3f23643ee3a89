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
    assert!(t.contains("clips planned: 10") && t.contains("caption rows read: 10"), "{t}");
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
    // An 82-px header, 4 x 4 tiles of 320 x 180 (the clip is 640 x 360), the 360-px trajectory panel.
    assert_eq!((img.width(), img.height()), (1280 + 360, 82 + 720));
    // The header holds text (uid, caption) and the legend's four colours.
    let lit = count(&img, 0..1640, 0..40, |p| p[0] > 200 && p[1] > 200 && p[2] > 200);
    assert!(lit > 500, "header text: {lit} light pixels");
    // Right hands are drawn in orange: the 3-6 s clip has a hand in most frames.
    assert!(count(&img, 0..1280, 82..802, orange) > 200);
    // The 3D joints, reprojected with the row's K, in the right side's lighter colour (yellow).
    let yellow = count(&img, 0..1280, 82..802, |p| p[0] > 200 && p[1] > 200 && p[2] < 60);
    assert!(yellow > 100, "only {yellow} reprojected-joint pixels");
    // Each tile is labelled (time, hands): light pixels on the dark label strip of the first tile.
    assert!(count(&img, 0..320, 82..98, |p| p[0] > 200 && p[1] > 200 && p[2] > 200) > 40);
    // The trajectory panel has the right hand's path and its axes' labels.
    assert!(count(&img, 1280..1640, 82..802, orange) > 20);
    assert!(count(&img, 1280..1640, 82..802, |p| p[0] > 180 && p[1] > 180 && p[2] > 180) > 200, "axis labels");
    // The PNG says what it shows, as text: the hand's box and HaMeR's crop apart, per hand.
    let facts = png_text(&png);
    let hand = &facts["frames"][0]["hands"][0];
    let (b, crop) = (hand["hand_box_xyxy"].as_array().unwrap(), &hand["hamer_crop"]);
    let width = b[2].as_f64().unwrap() - b[0].as_f64().unwrap();
    assert!(crop["box_size"].as_f64().unwrap() > 1.5 * width, "the crop is the box rescaled (2x), not the box: {hand}");
    assert!(facts["legend"]["dashed box"].as_str().unwrap().contains("HaMeR"), "{facts}");
    // A typo'd uid names the nearest ones and the command that lists them.
    let o = egohafl(&["preview", s.out.to_str().unwrap(), "WolfgangLanger_Pexels_3.5", "-o", png.to_str().unwrap()]);
    let t = text(&o);
    assert!(!o.status.success() && t.contains("WolfgangLanger_Pexels_3.5"), "{t}");
    assert!(t.contains("nearest: `WolfgangLanger_Pexels_3.0`") && t.contains("egohafl ls"), "{t}");
}

/// The JSON a preview PNG carries in its `egohafl:clip` text chunk.
pub fn png_text(png: &std::path::Path) -> serde_json::Value {
    let r = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(png).unwrap())).read_info().unwrap();
    let chunk = r.info().utf8_text.iter().find(|c| c.keyword == egohafl::publish::preview::TEXT_KEY).expect("the egohafl:clip text chunk");
    serde_json::from_str(&chunk.get_text().unwrap()).unwrap()
}

#[test]
fn ls_lists_every_clip_of_the_sample() {
    let s = sample();
    let o = egohafl(&["ls", s.out.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&o.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let mut uids: Vec<&str> = lines.iter().map(|l| l["uid"].as_str().unwrap()).collect();
    uids.sort();
    let mut want: Vec<String> = crate::common::read_dataset_uids(&s.out);
    want.sort();
    assert_eq!(uids, want, "every uid, once");
    assert_eq!(uids.len(), 10);
    let pexels = lines.iter().find(|l| l["uid"] == "WolfgangLanger_Pexels_3.0").unwrap();
    assert_eq!((pexels["split"].as_str(), pexels["frames"].as_u64()), (Some("train"), Some(16)), "{pexels}");
    assert!(pexels["hands"].as_u64().unwrap() >= 10, "{pexels}");
    // One video's clips, as a table with a header.
    let o = egohafl(&["ls", s.out.to_str().unwrap(), "--video", "bikes"]);
    let t = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success() && t.lines().count() == 4 && t.lines().skip(1).all(|l| l.split('\t').nth(2) == Some("bikes")), "{t}");
    let o = egohafl(&["ls", s.out.to_str().unwrap(), "--video", "no_such_video"]);
    assert!(!o.status.success() && text(&o).contains("no clip of video `no_such_video`"), "{}", text(&o));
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
    assert!(count(&img, 0..1280, 82..802, blue) > 200, "left hands in blue");
    assert!(count(&img, 0..1280, 82..802, cyan) > 100, "left reprojections in cyan");
    assert_eq!(count(&img, 0..1280, 82..802, orange), 0, "no right hand on the mirrored clip");
    assert!(count(&img, 1280..1640, 82..802, blue) > 20, "the left hand's path");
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

/// Ctrl-C during a build: exit 130 and a line saying how to resume; the next build resumes to a clean
/// build's bytes.
#[test]
fn ctrl_c_says_how_to_resume_and_exits_130() {
    let f = crate::fixture::Fixture::new("");
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_egohafl"));
    c.args(["build", f.config().to_str().unwrap(), "--output", f.out().to_str().unwrap(), "--quiet", "--threads", "1"]);
    let child = c.stderr(std::process::Stdio::piped()).stdout(std::process::Stdio::null()).spawn().unwrap();
    // Once the build is under way (its work directory made).
    let t = std::time::Instant::now();
    while !f.out().join(".egohafl/lock").exists() && t.elapsed().as_secs() < 30 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) };
    let o = child.wait_with_output().unwrap();
    let t = text(&o);
    assert_eq!(o.status.code(), Some(130), "{t}");
    assert!(t.contains("interrupted: run the same command to resume"), "{t}");
    f.build();
    f.assert_equals_clean_build();
}

/// Every command that prints, its stdout a pipe whose reader has gone (`egohafl status --all | head -1`
/// once `head` is done): the command ends quietly (SIGPIPE, as any Unix filter), never a panic (101).
#[test]
fn a_closed_stdout_ends_a_command_quietly() {
    use std::os::unix::io::FromRawFd;
    use std::os::unix::process::ExitStatusExt;
    let f = crate::fixture::Fixture::built("");
    let (cfg, out) = (f.config().display().to_string(), f.out().display().to_string());
    let commands: [&[&str]; 5] =
        [&["--help"], &["status", &cfg, "--output", &out, "--all"], &["ls", &out], &["plan", &cfg], &["compare", &out, &out]];
    for args in commands {
        let mut fds = [0; 2];
        assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0);
        unsafe { libc::close(fds[0]) };
        let closed = unsafe { std::process::Stdio::from_raw_fd(fds[1]) };
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_egohafl")).args(args).stdout(closed).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.code() != Some(101) && !err.contains("panicked"), "{args:?}: {:?} {err}", o.status);
        assert!(o.status.signal() == Some(libc::SIGPIPE) || o.status.success(), "{args:?}: {:?} {err}", o.status);
    }
}

/// `ls` of a folder that is not there says so, and prints no header first.
#[test]
fn ls_of_nowhere_says_it_does_not_exist_and_prints_nothing() {
    let o = egohafl(&["ls", "/nonexistent/egohafl-dataset"]);
    assert!(!o.status.success() && text(&o).contains("/nonexistent/egohafl-dataset does not exist"), "{}", text(&o));
    assert!(o.stdout.is_empty(), "no header before the error: {:?}", String::from_utf8_lossy(&o.stdout));
}
