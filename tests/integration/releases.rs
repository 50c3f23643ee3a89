//! The official releases as they land (synthetic values, real layouts): the Ego4D CLI's download folder
//! with its own `manifest.csv`, EgoHOD's caption CSV as pandas writes it (read back the way EgoHOD's
//! loader reads it: pandas + `ast.literal_eval`), SFHand's released clip lists (CSV and Parquet) as the
//! plan, SFHand's test CSV as a test list, `compare`, and `export --videos` for a 25-fps video read at
//! SFHand's fixed 30 fps.

use crate::common::{egohafl, ffmpeg, python, root, text, video};
use std::path::{Path, PathBuf};

fn write(p: &Path, s: &str) {
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(p, s).unwrap();
}

/// A fast config: the sampled frames only, no 3D unless `extra` asks. Each call writes a new file.
fn config(dir: &Path, inputs: &str, extra: &str) -> PathBuf {
    static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let p = dir.join(format!("build-{}.toml", N.fetch_add(1, std::sync::atomic::Ordering::Relaxed)));
    write(&p, &format!("[inputs]\n{inputs}\n[detect]\nscope = \"sampled\"\n{extra}\n"));
    p
}

fn plan(config: &Path) -> (Option<i32>, String) {
    let o = egohafl(&["plan", config.to_str().unwrap()]);
    (o.status.code(), text(&o))
}

/// The Ego4D CLI saves `{video_uid}.mp4` beside a `manifest.csv` whose `path` is an `s3://` address.
#[test]
fn the_ego4d_cli_folder_plans_every_row_and_an_empty_plan_says_why() {
    let dir = tempfile::tempdir().unwrap();
    let fs = dir.path().join("ego4d_data/v1/full_scale");
    std::fs::create_dir_all(&fs).unwrap();
    let uids = ["0a02a1ed-a327-4753-b270-e95298984b96", "1b13b2fe-b438-5864-c381-f06309095c07"];
    std::fs::copy(video("WolfgangLanger_Pexels.mp4"), fs.join(format!("{}.mp4", uids[0]))).unwrap();
    std::fs::copy(video("carphone_pristine.mp4"), fs.join(format!("{}.mp4", uids[1]))).unwrap();
    let mut m = String::from("video_uid,duration_sec,canonical_fps,path\n");
    for u in uids {
        m += &format!("{u},10.0,30,s3://ego4d-consortium-sharing/public/v1/full_scale/{u}.mp4\n");
    }
    write(&fs.join("manifest.csv"), &m);
    write(
        &dir.path().join("captions.csv"),
        &format!(
            "video_id,start_second,end_second,text\n{0},3.0,6.0,C waves.\n{0},6.0,9.0,C waves again.\n{1},0.5,3.5,C talks.\n",
            uids[0], uids[1]
        ),
    );
    let cfg = config(dir.path(), "manifest = \"ego4d_data/v1/full_scale/manifest.csv\"\ncaptions = \"captions.csv\"", "");
    let (code, t) = plan(&cfg);
    assert_eq!(code, Some(0), "{t}");
    assert!(t.contains("clips planned: 3"), "{t}");
    // The same folder as `videos_dir` works too.
    let cfg2 = config(dir.path(), "videos_dir = \"ego4d_data/v1/full_scale\"\ncaptions = \"captions.csv\"", "");
    assert!(plan(&cfg2).1.contains("clips planned: 3"));
    // Nothing downloaded yet: non-zero, one line saying how many, where, and the first missing file.
    for u in uids {
        std::fs::remove_file(fs.join(format!("{u}.mp4"))).unwrap();
    }
    let (code, t) = plan(&cfg);
    assert_eq!(code, Some(2), "{t}");
    let line = t.lines().find(|l| l.starts_with("error: no clip planned")).unwrap_or_else(|| panic!("{t}"));
    assert!(
        line.contains("2 of the 2 videos") && line.contains(&fs.display().to_string()) && line.contains(&format!("{}.mp4", uids[0])),
        "{line}"
    );
}

/// EgoHOD's CSV written by pandas (`str(list)` cells), plus rows pandas never writes but users do; the
/// clips egohafl builds carry exactly the uids and sentences EgoHOD's loader gets from the same file.
#[test]
fn egohods_csv_reads_as_its_loader_reads_it() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::create_dir_all(d.join("videos")).unwrap();
    std::fs::copy(video("WolfgangLanger_Pexels.mp4"), d.join("videos/pexels.mp4")).unwrap();
    let csv = d.join("egohod.csv");
    python(&["-c", &format!(
        "import pandas as pd\n\
         rows = [('pexels', 3.0, 6.0, str(['C lifts the hand\\xa0slowly', 'a zero\\u200bwidth', 'sep\\u2028here', 'bell\\x07', \"it's \\\"quoted\\\"\"])),\n\
                 ('pexels', 6.5, 5.0, str(['end before start is kept'])),\n\
                 ('pexels', 1.25, 4.25, 'plain text, with a comma')]\n\
         pd.DataFrame(rows, columns=['video_id', 'start_second', 'end_second', 'text']).to_csv('{}', index=False)\n",
        csv.display()
    )]);
    // Hand-written rows: uid formats pandas parses to floats, and a stray quote.
    let mut body = std::fs::read_to_string(&csv).unwrap();
    body += "pexels,0.50,3.5,C starts.\npexels,1,4,C goes on.\npexels,1e-1,3.1,C again.\n";
    let clean = body.clone();
    body += "pexels,2.0,5.0,\"C never closes the quote\npexels,7.0,10.0,the row after the stray quote\n";
    std::fs::write(&csv, &body).unwrap();
    std::fs::write(d.join("clean.csv"), clean + "pexels,7.0,10.0,the row after the stray quote\n").unwrap();
    let cfg = config(d, "videos_dir = \"videos\"\ncaptions = \"egohod.csv\"", "[reconstruct]\nmode = \"off\"\n[plan]\ntest_fraction = 0.0");
    let out = d.join("out");
    let o = egohafl(&["build", cfg.to_str().unwrap(), "--output", out.to_str().unwrap(), "--quiet", "--threads", "2"]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("egohod.csv:8") && t.contains("line 8"), "the stray quote is one bad row naming its line:\n{t}");
    // EgoHOD's loader on the file without the stray quote (pandas refuses the file with it).
    let got = python(&[
        "-c",
        &format!(
            "import ast, glob, json, pandas as pd, pyarrow.parquet as pq\n\
         df = pd.read_csv('{clean}')\n\
         want = {{}}\n\
         for r in df.itertuples():\n\
         \x20   t = r.text\n\
         \x20   s = ast.literal_eval(t) if t[0] == '[' and t[-1] == ']' else [t]\n\
         \x20   want[f'{{r.video_id}}_{{r.start_second}}'] = [x.strip() for x in s]\n\
         got = {{r['uid']: r['sentences'] for p in glob.glob('{out}/data/*.parquet') for r in pq.read_table(p).to_pylist()}}\n\
         print(json.dumps({{'same': want == got, 'want': sorted(want), 'got': sorted(got)}}))\n",
            clean = d.join("clean.csv").display(),
            out = out.display()
        ),
    ]);
    let j: serde_json::Value = serde_json::from_str(got.trim()).unwrap();
    assert_eq!(j["same"], true, "{j}");
    let uids: Vec<&str> = j["got"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    for u in ["pexels_0.5", "pexels_1.0", "pexels_0.1", "pexels_6.5", "pexels_7.0"] {
        assert!(uids.contains(&u), "{u} missing from {uids:?}");
    }
}

/// SFHand's released lists, written by pandas, for the Pexels clip and carphone.
fn clip_lists(d: &Path) {
    python(&["-c", &format!(
        "import pandas as pd, numpy as np\n\
         cols = ['uid', 'video_id', 'start_second', 'end_second', 'caption', 'fx', 'fy', 'cx', 'cy', 'vid_w', 'vid_h']\n\
         train = [('hafl-0001', 'pexels', 3.0, 6.0, str(['C raises the hand', 'C waves']), 1540.0, 1540.0, 960.0, 540.0, 1920, 1080),\n\
                  ('hafl-0002', 'pexels', 6.0, 9.0, 'C lowers the hand', 1540.0, 1540.0, 960.0, 540.0, 1920, 1080)]\n\
         test = [('hafl-0003', 'carphone', 0.5, 3.5, 'C talks', np.nan, np.nan, np.nan, np.nan, 176, 144)]\n\
         pd.DataFrame(train, columns=cols).to_csv('{0}/EgoHaFL_train.csv', index=False)\n\
         pd.DataFrame(test, columns=cols).to_csv('{0}/EgoHaFL_test.csv', index=False)\n\
         import pyarrow as pa, pyarrow.parquet as pq\n\
         t = pa.Table.from_pandas(pd.DataFrame(train, columns=cols), preserve_index=False)\n\
         t = t.cast(pa.schema([(c, pa.float32() if c in ('start_second','end_second','fx','fy','cx','cy') else (pa.int32() if c in ('vid_w','vid_h') else pa.string())) for c in cols]))\n\
         import os; os.makedirs('{0}/release/train', exist_ok=True)\n\
         pq.write_table(t, '{0}/release/train/train-00000-of-00001.parquet')\n",
        d.display()
    )]);
}

fn videos(d: &Path) {
    std::fs::create_dir_all(d.join("videos")).unwrap();
    std::fs::copy(video("WolfgangLanger_Pexels.mp4"), d.join("videos/pexels.mp4")).unwrap();
    std::fs::copy(video("carphone_pristine.mp4"), d.join("videos/carphone.mp4")).unwrap();
}

/// `[inputs] clips`: exactly the listed clips, uids, windows, captions and splits; the list's K scaled
/// to the annotation frame, so the 3D projects onto the 2D with the stored K. `compare` of the build
/// with itself finds nothing, and of a build with another K the right counts.
#[test]
fn released_clip_lists_are_the_plan_and_compare_sees_a_reannotation() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    videos(d);
    clip_lists(d);
    let cfg = config(d, "videos_dir = \"videos\"\nclips = { train = \"EgoHaFL_train.csv\", test = \"EgoHaFL_test.csv\" }", "");
    let (code, t) = plan(&cfg);
    assert_eq!(code, Some(0), "{t}");
    assert!(t.contains("train: 2 clips") && t.contains("test: 1 clip\n"), "{t}");
    let a = d.join("a");
    crate::common::build(&cfg, &a, 2);
    let j: serde_json::Value = serde_json::from_str(python(&["-c", &format!(
        "import glob, json, numpy as np, pyarrow.parquet as pq\n\
         rows = {{}}\n\
         for p in glob.glob('{}/data/*.parquet'):\n\
         \x20   for r in pq.read_table(p).to_pylist(): rows[r['uid']] = (p.split('/')[-1].split('-')[0], r)\n\
         gap = 0.0; hands = 0\n\
         for split, r in rows.values():\n\
         \x20   for f in r['annotation']:\n\
         \x20       for h in f['hands']:\n\
         \x20           if h['camera_t'] is None: continue\n\
         \x20           p = np.array(h['keypoints_3d']).reshape(21, 3) + np.array(h['camera_t'])\n\
         \x20           uv = np.stack([r['fx'] * p[:, 0] / p[:, 2] + r['cx'], r['fy'] * p[:, 1] / p[:, 2] + r['cy']], 1)\n\
         \x20           e = np.linalg.norm(uv - np.array(h['keypoints_2d']).reshape(21, 2), axis=1).mean()\n\
         \x20           gap = max(gap, abs(e - h['reprojection_error'])); hands += 1\n\
         out = {{u: [s, r['start_second'], r['end_second'], r['clip_start'], r['clip_end'], r['sentences'], r['fx'], r['cx'], r['vid_w'], r['intrinsics_source']] for u, (s, r) in rows.items()}}\n\
         print(json.dumps({{'rows': out, 'gap': gap, 'hands': hands}}))\n",
        a.display()
    )]).trim()).unwrap();
    let rows = &j["rows"];
    assert_eq!(rows.as_object().unwrap().len(), 3, "{j}");
    let r1 = &rows["hafl-0001"];
    assert_eq!(r1[0], "train");
    assert_eq!((r1[3].as_f64(), r1[4].as_f64()), (Some(3.0), Some(6.0)));
    assert_eq!(r1[5], serde_json::json!(["C raises the hand", "C waves"]));
    // 1920x1080 list pixels -> the annotation frame (vid_w wide).
    let w = r1[8].as_f64().unwrap();
    assert!((r1[6].as_f64().unwrap() - 1540.0 * w / 1920.0).abs() < 1e-3 && (r1[7].as_f64().unwrap() - w / 2.0).abs() < 1e-3, "{r1}");
    assert_eq!(r1[9], "clip_list");
    assert_eq!(rows["hafl-0003"][0], "test");
    assert!(rows["hafl-0003"][9].as_str().unwrap().starts_with("fallback:"), "{j}");
    assert!(j["hands"].as_u64().unwrap() > 0 && j["gap"].as_f64().unwrap() < 1e-2, "3D projects with the stored K: {j}");
    // The Hub release's Parquet as the train list plans the same train clips.
    let cfg_pq = config(d, "videos_dir = \"videos\"\nclips = { train = \"release/train\" }", "");
    assert!(plan(&cfg_pq).1.contains("train: 2 clips"), "{}", plan(&cfg_pq).1);
    // compare: itself, then a re-annotation with another K for the train clips.
    let o = egohafl(&["compare", a.to_str().unwrap(), a.to_str().unwrap(), "--json"]);
    let c: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(o.status.success() && c["identical"] == true && c["clips_both"] == 3, "{c}");
    // Against the Hub release's Parquet (train only): clip by clip, hands not compared.
    let o = egohafl(&["compare", a.to_str().unwrap(), d.join("release/train").to_str().unwrap(), "--json"]);
    let c: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_else(|_| panic!("{}", text(&o)));
    assert_eq!((c["clips_both"].as_u64(), c["only_a"].as_u64(), c["only_b"].as_u64()), (Some(2), Some(1), Some(0)), "{c}");
    assert_eq!(c["only_a_uids"], serde_json::json!(["hafl-0003"]), "{c}");
    assert_eq!(c["hands_compared"], false, "{c}");
    let csv = std::fs::read_to_string(d.join("EgoHaFL_train.csv")).unwrap().replace("1540.0,1540.0", "1200.0,1200.0");
    std::fs::write(d.join("EgoHaFL_train.csv"), csv).unwrap();
    let b = d.join("b");
    crate::common::build(&cfg, &b, 2);
    let o = egohafl(&["compare", a.to_str().unwrap(), b.to_str().unwrap(), "--json"]);
    let c: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(o.status.code(), Some(3), "{c}");
    assert_eq!((c["clips_both"].as_u64(), c["only_a"].as_u64(), c["only_b"].as_u64()), (Some(3), Some(0), Some(0)), "{c}");
    assert_eq!(c["clips_meta_differ"], 2, "the two train clips' K changed: {c}");
    assert_eq!(c["fields"]["keypoints_2d"]["differing"], 0, "2D is untouched by K: {c}");
    assert!(c["fields"]["camera_t"]["differing"].as_u64().unwrap() > 0, "{c}");
    assert_eq!(c["hands_a"], c["hands_matched"], "{c}");
    assert!(text(&egohafl(&["compare", a.to_str().unwrap(), b.to_str().unwrap()])).contains("| camera_t |"));
}

/// SFHand's `EgoHaFL_test.csv` as `test_list` fills the test split; ids matching no video are warned about.
#[test]
fn a_csv_test_list_fills_the_test_split() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    videos(d);
    clip_lists(d);
    write(&d.join("captions.csv"), "video_id,start_second,end_second,text\npexels,3.0,6.0,a\ncarphone,0.5,3.5,b\n");
    let mut list = std::fs::read_to_string(d.join("EgoHaFL_test.csv")).unwrap();
    list += "hafl-9,not-a-video,0.0,3.0,x,,,,,176,144\n";
    write(&d.join("EgoHaFL_test.csv"), &list);
    let cfg = config(d, "videos_dir = \"videos\"\ncaptions = \"captions.csv\"\ntest_list = \"EgoHaFL_test.csv\"", "");
    let (code, t) = plan(&cfg);
    assert_eq!(code, Some(0), "{t}");
    assert!(t.contains("test: 1 clip\n") && t.contains("train: 1 clip\n"), "{t}");
    assert!(t.contains("1 of the 2 test-list ids match no listed video (first: not-a-video)"), "{t}");
    // An empty test split is said.
    write(&d.join("t.txt"), "nothing-here\n");
    let cfg = config(d, "videos_dir = \"videos\"\ncaptions = \"captions.csv\"\ntest_list = \"t.txt\"", "");
    assert!(plan(&cfg).1.contains("the test split is empty"));
}

/// A 25-fps video, exported with `--videos`, is read by SFHand's loader at its shipped `EgoHaFL_fps: 30`
/// within one frame interval of the time it asks for; without `--videos` the export warns.
#[test]
fn videos_exported_at_30_fps_give_sfhand_the_labelled_frames() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::create_dir_all(d.join("videos")).unwrap();
    // The Pexels clip at 25 fps, each frame's number drawn in three 32-px blocks (base 8) at the top left.
    let digit = |k: u32| format!("mod(floor(N/{}),8)*32+16", 8u32.pow(k));
    let geq = format!("geq=lum='if(lt(X,32),{},if(lt(X,64),{},{}))':cb=128:cr=128", digit(0), digit(1), digit(2));
    let src = video("WolfgangLanger_Pexels.mp4");
    // Its first 15 s: the last clip ends at 12 s, and the encoder's look-ahead (1.6 s) ends well before the cut.
    ffmpeg(&[
        "-i",
        src.to_str().unwrap(),
        "-t",
        "15",
        "-filter_complex",
        &format!("[0:v]scale=960:540,fps=25[b];nullsrc=s=96x32:r=25,{geq},format=yuv420p[p];[b][p]overlay=0:0:shortest=1,format=yuv420p"),
        "-c:v",
        "libx264",
        "-crf",
        "12",
        "-g",
        "25",
        "-an",
        d.join("videos/p25.mp4").to_str().unwrap(),
    ]);
    write(&d.join("captions.csv"), "video_id,start_second,end_second,text\np25,3.0,6.0,C raises the hand.\np25,9.0,12.0,C lowers it.\n");
    write(&d.join("k.csv"), "video_uid,start_frame,end_frame,fx,fy,cx,cy\np25,0,490,770,770,480,270\n");
    std::fs::copy(root().join("tests/models/hamer_mano.onnx"), d.join("hamer.onnx")).unwrap();
    let cfg = config(
        d,
        "videos_dir = \"videos\"\ncaptions = \"captions.csv\"\nintrinsics = \"k.csv\"",
        "[reconstruct]\nmodel = \"hamer.onnx\"\n[place]\nrefine = false\n[plan]\ntest_fraction = 0.0",
    );
    let ds = d.join("ds");
    crate::common::build(&cfg, &ds, 2);
    let mano = crate::common::mano_npz();
    let export = |out: &Path, with_videos: bool| {
        let mut a = vec!["export", ds.to_str().unwrap(), out.to_str().unwrap(), "--mano", mano.to_str().unwrap()];
        if with_videos {
            a.push("--videos");
        }
        let o = egohafl(&a);
        assert!(o.status.success(), "{}", text(&o));
        text(&o)
    };
    let t = export(&d.join("plain"), false);
    assert!(t.contains("not 30 fps: p25 (25.000 fps)") && t.contains("--videos"), "{t}");
    let out = d.join("sfhand");
    let t = export(&out, true);
    assert!(t.contains("1 videos at 30 fps"), "{t}");
    // SFHand's loader on the export, reading the frames from `dir`.
    let read_from = |dir: &Path| -> serde_json::Value {
        let loader = root().join("tests/sfhand_loader.py");
        let args = [
            loader.to_str().unwrap(),
            out.to_str().unwrap(),
            ds.to_str().unwrap(),
            "--frames",
            dir.to_str().unwrap(),
            "--pattern-fps",
            "25",
        ];
        serde_json::from_str(python(&args).trim()).unwrap()
    };
    let j = read_from(&out.join("v1/videos_224p"));
    let f = &j["frames"];
    assert_eq!(f["read"], 32, "{j}");
    assert!(f["max_gap_to_asked_s"].as_f64().unwrap() <= 1.0 / 30.0, "{j}");
    // SFHand's own sampling asks for a time within one of its frames of each label (export::sfhand_window;
    // the labels are the 25-fps frames nearest the plan), and the frame it reads is the labelled source
    // frame or its neighbour: within one frame interval of the video the labels were made on.
    assert!(f["max_sfhand_sampling_offset_s"].as_f64().unwrap() <= 1.0 / 30.0 + 1e-9, "{j}");
    assert!(f["max_gap_to_label_s"].as_f64().unwrap() <= 1.0 / 25.0 + 1e-9, "{j}");
    // The source itself, read the same way, is far off: the bug --videos fixes.
    let j = read_from(&d.join("videos"));
    assert!(j["frames"]["max_gap_to_asked_s"].as_f64().unwrap() > 1.0, "{j}");
    // Exported again without --videos: the 30-fps copies are kept, so no video is read at the wrong
    // rate and no "not 30 fps" warning is given about them.
    let t = export(&out, false);
    assert!(t.contains("kept 1 video(s)") && !t.contains("not 30 fps"), "{t}");
}

/// A video with clips in both released lists is refused, naming it (its clips would be in both splits);
/// `allow_split_overlap = true` keeps it.
#[test]
fn a_video_in_both_clip_lists_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    videos(d);
    clip_lists(d);
    let test = std::fs::read_to_string(d.join("EgoHaFL_test.csv")).unwrap();
    let train = std::fs::read_to_string(d.join("EgoHaFL_train.csv")).unwrap();
    let pexels_row = train.lines().nth(1).unwrap().replace("hafl-0001", "hafl-0009");
    std::fs::write(d.join("EgoHaFL_test.csv"), format!("{test}{pexels_row}\n")).unwrap();
    let inputs = "videos_dir = \"videos\"\nclips = { train = \"EgoHaFL_train.csv\", test = \"EgoHaFL_test.csv\" }";
    let (code, t) = plan(&config(d, inputs, ""));
    assert_ne!(code, Some(0), "{t}");
    assert!(
        t.contains("1 video(s) have clips in both the train and the test list (first: pexels)") && t.contains("allow_split_overlap"),
        "{t}"
    );
    let (code, t) = plan(&config(d, &format!("{inputs}\nallow_split_overlap = true"), ""));
    assert_eq!(code, Some(0), "{t}");
    assert!(t.contains("train: 2 clips") && t.contains("test: 2 clips"), "{t}");
}

/// The Hub release's `data/` folder (both splits' shards) given as the train list keeps each file's
/// split from its name: the test clips stay test.
#[test]
fn the_hub_data_folder_as_a_list_keeps_its_test_split() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    videos(d);
    clip_lists(d);
    python(&["-c", &format!(
        "import pandas as pd, pyarrow as pa, pyarrow.parquet as pq, os, shutil\n\
         cols = ['uid', 'video_id', 'start_second', 'end_second', 'caption', 'fx', 'fy', 'cx', 'cy', 'vid_w', 'vid_h']\n\
         os.makedirs('{0}/hub/data', exist_ok=True)\n\
         shutil.copy('{0}/release/train/train-00000-of-00001.parquet', '{0}/hub/data/train-00000-of-00001.parquet')\n\
         t = pa.Table.from_pandas(pd.read_csv('{0}/EgoHaFL_test.csv'), preserve_index=False)\n\
         t = t.cast(pa.schema([(c, pa.float32() if c in ('start_second','end_second','fx','fy','cx','cy') else (pa.int32() if c in ('vid_w','vid_h') else pa.string())) for c in cols]))\n\
         pq.write_table(t, '{0}/hub/data/test-00000-of-00001.parquet')\n",
        d.display()
    )]);
    let (code, t) = plan(&config(d, "videos_dir = \"videos\"\nclips = { train = \"hub/data\" }", ""));
    assert_eq!(code, Some(0), "{t}");
    assert!(t.contains("train: 2 clips") && t.contains("test: 1 clip\n"), "{t}");
}

/// Two configs in one folder, neither naming an output (as the docs' two "official downloads" configs
/// once did): each gets its own dataset, `out/{config stem}`, and a build of one into the other's
/// folder is refused unless forced.
#[test]
fn two_configs_in_one_folder_build_two_datasets() {
    let f = crate::fixture::Fixture::new("");
    let cfg = std::fs::read_to_string(f.config()).unwrap();
    assert!(!cfg.contains("[output]"), "the fixture's config names no output");
    f.write("egohod.toml", &cfg);
    f.write("other.toml", &cfg.replace("[detect]\n", "[detect]\nmin_presence = 0.6\n"));
    let build = |name: &str, more: &[&str]| {
        let c = f.path(name);
        let mut a = vec!["build", c.to_str().unwrap(), "--quiet", "--threads", "2"];
        a.extend(more);
        egohafl(&a)
    };
    for name in ["egohod.toml", "other.toml"] {
        let o = build(name, &[]);
        assert!(o.status.success(), "{name}: {}", text(&o));
    }
    for stem in ["egohod", "other"] {
        let out = f.path(&format!("out/{stem}"));
        assert!(out.join("README.md").is_file(), "{stem}: a dataset of its own");
        let card = std::fs::read_to_string(out.join("README.md")).unwrap();
        assert!(card.contains(&format!("build config `{stem}.toml`")), "the card names its config");
        let marker: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join(".egohafl-dataset")).unwrap()).unwrap();
        assert!(marker["config"].as_str().unwrap().ends_with(&format!("{stem}.toml")), "{marker}");
    }
    let first = std::fs::read(f.path("out/egohod/README.md")).unwrap();
    let into = f.path("out/egohod");
    let o = build("other.toml", &["--output", into.to_str().unwrap()]);
    let t = text(&o);
    assert!(!o.status.success() && t.contains("egohod.toml") && t.contains("other.toml") && t.contains("--force"), "{t}");
    assert_eq!(std::fs::read(f.path("out/egohod/README.md")).unwrap(), first, "the refused build wrote nothing");
    let o = build("other.toml", &["--output", into.to_str().unwrap(), "--force"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(std::fs::read_to_string(f.path("out/egohod/README.md")).unwrap().contains("build config `other.toml`"));
}
