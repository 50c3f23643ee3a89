//! Nothing silently wrong (issue 17, in part): an input that changes a result changes its key. A HaMeR
//! export whose weights live in an external data file (`hamer.onnx.data`, as `torch.onnx.export` writes
//! a model over 2 GB) is a new model when only that file changes.

use crate::common::{python, text};

use crate::fixture::Fixture;

/// Rewrites the fixture's `hamer.onnx` with its weight tensors (over about 64 bytes) in `hamer.onnx.data`, the betas matrix scaled
/// by `scale` (the graph file itself stays byte-identical across scales).
fn external_model(f: &Fixture, scale: f64) {
    python(&["-c", &format!(
        "import onnx, numpy as np\n\
         from onnx import numpy_helper\n\
         from onnx.external_data_helper import convert_model_to_external_data\n\
         m = onnx.load('{src}')\n\
         for n in m.graph.node:\n\
         \x20   for a in n.attribute:\n\
         \x20       if a.t is not None and list(a.t.dims) == [3, 10]:\n\
         \x20           a.t.CopyFrom(numpy_helper.from_array((numpy_helper.to_array(a.t) * {scale}).astype(np.float32), a.t.name))\n\
         import os\n\
         if os.path.exists('{dst}.data'): os.remove('{dst}.data')\n\
         convert_model_to_external_data(m, all_tensors_to_one_file=True, location='hamer.onnx.data', size_threshold=100, convert_attribute=True)\n\
         onnx.save_model(m, '{dst}')\n",
        src = crate::common::root().join("tests/models/hamer_mano.onnx").display(),
        dst = f.path("hamer.onnx").display(),
    )]);
}

#[test]
fn new_weights_in_an_external_data_file_are_a_new_model() {
    // From the fixture's build with the test model in one file: the same weights moved to a data file
    // beside the graph are a new model file (every hand reconstructed again, the tracks cached).
    let f = Fixture::built("");
    external_model(&f, 1.0);
    assert!(f.path("hamer.onnx.data").is_file());
    f.build();
    let card = std::fs::read_to_string(f.out().join("README.md")).unwrap();
    let graph = std::fs::read(f.path("hamer.onnx")).unwrap();
    external_model(&f, 1.5);
    assert_eq!(std::fs::read(f.path("hamer.onnx")).unwrap(), graph, "only the data file changed");
    let s = f.status();
    assert!(s.counts("reconstruct") == (0, 2) && s.has("reconstruct", "changed", "changed: hamer model"), "{s}");
    let t = f.build();
    assert_eq!(f.counters("reconstruct"), (16, 0), "every hand reconstructed again:\n{t}");
    assert_eq!(f.counters("detect").0, 0, "the detector did not run");
    let card2 = std::fs::read_to_string(f.out().join("README.md")).unwrap();
    let sha = |c: &str| c.lines().find(|l| l.contains("hamer: hamer.onnx")).map(str::to_owned).unwrap_or_else(|| panic!("{c}"));
    assert_ne!(sha(&card), sha(&card2), "the card's model identity changed");
    f.assert_equals_clean_build();
    // The data file gone: a clear refusal naming it, not a silent build.
    std::fs::remove_file(f.path("hamer.onnx.data")).unwrap();
    let o = f.build_into(&f.out(), &[]);
    assert!(!o.status.success() && text(&o).contains("hamer.onnx.data"), "{}", text(&o));
}

/// Hands over `max_hands_per_frame` are removed before they are placed: the summary, `last_build.json`,
/// the card and the Parquet agree on the hands with 3D, and on the hands removed.
#[test]
fn removed_hands_are_not_counted_as_placed() {
    // (the fixture config ends in its [place] section)
    let f = Fixture::new("max_hands_per_frame = 1\n[detect]\nmax_hands = 4");
    // A 2x2 grid of the Pexels clip and its mirror (bench long's two-handed input): four hands a frame.
    let src = crate::common::video("WolfgangLanger_Pexels.mp4");
    crate::common::ffmpeg(&[
        "-i", src.to_str().unwrap(), "-t", "7", "-filter_complex", "[0:v]scale=480:270,split=2[a][b];[b]hflip[m];[a]split=2[a1][a2];[m]split=2[m1][m2];[a1][m1]hstack[t];[m2][a2]hstack[u];[t][u]vstack,format=yuv420p",
        "-c:v", "libx264", "-preset", "ultrafast", "-crf", "18", "-an", f.path("videos/pexels.mp4").to_str().unwrap(),
    ]);
    let t = f.build();
    let parquet: u64 = python(&["-c", &format!(
        "import glob, pyarrow.parquet as pq\n\
         rows = [r for p in glob.glob('{}/data/*.parquet') for r in pq.read_table(p).to_pylist()]\n\
         print(sum(1 for r in rows for fr in r['annotation'] for h in fr['hands'] if h['camera_t'] is not None), max(len(fr['hands']) for r in rows for fr in r['annotation']))",
        f.out().display()
    )])
    .split_whitespace()
    .next()
    .unwrap()
    .parse()
    .unwrap();
    let (placed, _) = f.counters("place");
    let card = std::fs::read_to_string(f.out().join("README.md")).unwrap();
    let summary: u64 =
        t.split("hands with 3D: ").nth(1).and_then(|s| s.split(';').next()).unwrap_or_else(|| panic!("{t}")).trim().parse().unwrap();
    assert!(card.contains("| `max_hands` | "), "this input must remove hands for the test to mean anything:\n{card}");
    assert_eq!((placed, summary), (parquet, parquet), "last_build.json and the summary against the Parquet:\n{t}");
    assert!(card.contains(&format!("| hands with 3D | {parquet} |")), "{card}");
}

/// Every file of a folder (relative path, bytes), for "byte-identical after".
fn tree(dir: &std::path::Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().map(|e| e.unwrap()) {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if !p.to_string_lossy().contains("/.egohafl/lock") {
                out.push((p.strip_prefix(dir).unwrap().display().to_string(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

/// `export` never replaces a dataset, even with `--force`: not the dataset itself, not its parent,
/// not its `data/`. A shard rewritten by pyarrow with snappy (pyarrow's default) is read by preview and
/// export alike.
#[test]
fn exports_never_replace_a_dataset_and_read_every_codec() {
    let f = Fixture::built("");
    let mano = crate::common::mano_npz();
    let before = tree(&f.out());
    for target in [f.out(), f.dir.path().to_path_buf(), f.out().join("data")] {
        let o = crate::common::egohafl(&[
            "export",
            f.out().to_str().unwrap(),
            target.to_str().unwrap(),
            "--mano",
            mano.to_str().unwrap(),
            "--force",
        ]);
        let t = text(&o);
        assert!(!o.status.success() && t.contains("never replaces a dataset"), "{}: {t}", target.display());
        assert!(tree(&f.out()) == before, "the dataset changed after exporting into {}", target.display());
    }
    // Rewrite the shard as pyarrow writes by default (snappy), keeping its metadata.
    python(&[
        "-c",
        &format!(
            "import glob, pyarrow.parquet as pq\n\
         for p in glob.glob('{}/data/*.parquet'):\n\
         \x20   t = pq.read_table(p)\n\
         \x20   pq.write_table(t, p, compression='snappy')\n\
         \x20   assert pq.ParquetFile(p).metadata.row_group(0).column(0).compression == 'SNAPPY'\n",
            f.out().display()
        ),
    ]);
    let out = f.path("sfhand");
    let o = crate::common::egohafl(&["export", f.out().to_str().unwrap(), out.to_str().unwrap(), "--mano", mano.to_str().unwrap()]);
    assert!(o.status.success() && out.join("EgoHaFL_train.csv").is_file(), "{}", text(&o));
    let png = f.path("clip.png");
    let o = crate::common::egohafl(&["preview", f.out().to_str().unwrap(), "pexels_3.0", "-o", png.to_str().unwrap()]);
    assert!(o.status.success() && png.is_file(), "{}", text(&o));
}

/// Usage errors exit 64, apart from "nothing built" (2) and failures (1); a bad repo id is refused
/// before the dataset is read or the Hub is asked.
#[test]
fn usage_errors_and_bad_repo_ids_are_told_apart() {
    let o = crate::common::egohafl(&["build"]);
    assert_eq!(o.status.code(), Some(64), "{}", text(&o));
    let o = crate::common::egohafl(&["--help"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let o = crate::common::egohafl(&["upload", "/nonexistent/dataset", "--repo", "me/bad name", "--endpoint", "http://127.0.0.1:9"]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(t.contains("`me/bad name` is not a Hub repo id") && !t.contains("/nonexistent/dataset"), "{t}");
}

/// The release's columns have the release's types: a build loaded by `datasets` concatenates with a
/// table in the EgoHaFL release's schema (float32 times and K, int32 sizes) without a cast, and the
/// exact window stays in `clip_start`/`clip_end` (float64).
#[test]
fn a_build_concatenates_with_the_release() {
    let f = Fixture::built("");
    let o = python(&["-c", &format!(
        "import datasets, pyarrow as pa\n\
         datasets.disable_progress_bars()\n\
         ours = datasets.load_dataset('{}')['train']\n\
         cols = ['uid', 'video_id', 'start_second', 'end_second', 'caption', 'fx', 'fy', 'cx', 'cy', 'vid_w', 'vid_h']\n\
         f32, i32, s = pa.float32(), pa.int32(), pa.string()\n\
         types = dict(uid=s, video_id=s, start_second=f32, end_second=f32, caption=s, fx=f32, fy=f32, cx=f32, cy=f32, vid_w=i32, vid_h=i32)\n\
         release = datasets.Dataset(pa.table({{c: pa.array([ours[0][c]], types[c]) for c in cols}}))\n\
         both = datasets.concatenate_datasets([ours.select_columns(cols), release])\n\
         assert len(both) == len(ours) + 1, len(both)\n\
         assert ours.features['clip_start'].dtype == 'float64', ours.features['clip_start']\n\
         print(both.features['start_second'].dtype, ours[0]['clip_start'], ours[0]['start_second'])\n",
        f.out().display()
    )]);
    assert!(o.starts_with("float32 "), "{o}");
}

/// The card is the user's: a build of one's own videos is not said to be Ego4D's, its configured
/// licence, description, citation and tags are what the Hub reads, SFHand's paper is cited with its
/// authors, and Ego4D's licence appears when the video ids are Ego4D's (or the config says so).
#[test]
fn the_card_names_the_configured_licence_and_ego4d_only_for_ego4d() {
    let f = Fixture::built("");
    let card = |f: &Fixture| -> serde_json::Value {
        let out = python(&["-c", &format!(
            "from huggingface_hub import DatasetCard\nimport json\nc = DatasetCard.load({:?})\nd = c.data.to_dict()\n\
             print(json.dumps(dict(license=d.get('license'), name=d.get('license_name'), link=d.get('license_link'), tags=d.get('tags'), text=c.text)))",
            f.out().join("README.md").display().to_string()
        )]);
        serde_json::from_str(&out).unwrap()
    };
    f.build();
    let c = card(&f);
    let text = c["text"].as_str().unwrap();
    assert_eq!((c["license"].as_str(), c["name"].as_str()), (Some("unknown"), None), "{c}");
    assert!(!text.contains("from Ego4D") && !text.contains("Ego4D licence") && text.contains("set `[output] license`"), "{text}");
    assert!(!c["tags"].as_array().unwrap().iter().any(|t| t == "ego4d"), "{c}");
    assert!(text.contains("author    = {Liu, Ruicong and Huang, Yifei and Ouyang, Liangyang and Kang, Caixin and Sato, Yoichi}"), "{text}");
    let base = std::fs::read_to_string(f.config()).unwrap();
    f.write(
        "build.toml",
        &format!(
            "{base}[output]\nlicense = \"cc-by-4.0\"\nlicense_link = \"https://example.org/terms\"\ndescription = \"Our kitchen videos, hands annotated.\"\n\
             citation = \"@misc{{ourkitchen2026, title = {{Our Kitchen}}}}\"\ntags = [\"kitchen\", \"hands\"]\n"
        ),
    );
    f.build();
    let c = card(&f);
    let text = c["text"].as_str().unwrap();
    assert_eq!((c["license"].as_str(), c["link"].as_str()), (Some("cc-by-4.0"), Some("https://example.org/terms")), "{c}");
    assert!(text.starts_with("\n# EgoHaFL\n\nOur kitchen videos, hands annotated.\n\nLicence: `cc-by-4.0`"), "{text}");
    assert!(text.contains("@misc{ourkitchen2026") && text.contains("@inproceedings{liu2026sfhand"), "{text}");
    let tags: Vec<&str> = c["tags"].as_array().unwrap().iter().map(|t| t.as_str().unwrap()).collect();
    assert!(tags.contains(&"kitchen") && tags.iter().filter(|t| **t == "hands").count() == 1, "{tags:?}");
    // Ego4D's ids: Ego4D's licence and text, with no licence configured.
    let uid = "0a02a1ed-a327-4753-b270-e95298984b96";
    f.write("manifest.csv", &format!("video_uid,path\n{uid},pexels.mp4\n"));
    f.write("captions.csv", &format!("video_id,start_second,end_second,text\n{uid},3.0,6.0,C raises the hand.\n"));
    f.write("build.toml", &base);
    f.build();
    let c = card(&f);
    assert_eq!((c["license"].as_str(), c["name"].as_str()), (Some("other"), Some("ego4d-license")), "{c}");
    assert!(c["text"].as_str().unwrap().contains("clips from Ego4D") && c["tags"].as_array().unwrap().iter().any(|t| t == "ego4d"), "{c}");
}

/// The crop's OpenCV is part of the reconstruct key and of the card: `crop = "opencv5"` reconstructs
/// again (no detector) and the card's config says which kernel made the crops.
#[test]
fn the_crop_kernel_is_a_new_reconstruction_and_is_recorded() {
    let f = Fixture::built("");
    let base = std::fs::read_to_string(f.config()).unwrap();
    f.write("build.toml", &base.replace("[reconstruct]\n", "[reconstruct]\ncrop = \"opencv5\"\n"));
    let s = f.status();
    assert!(s.has("reconstruct", "changed", "changed: crop"), "{s}");
    f.build();
    assert_eq!(
        (f.counters("detect").0, f.counters("reconstruct")),
        (0, (16, 0)),
        "every hand cropped and reconstructed again, no detector"
    );
    // The tracks were cached, so the frames were decoded again around the picks only (a replay): its
    // seconds are decode's, and the crops' are reconstruct's; the detector ran for none.
    let j: serde_json::Value = serde_json::from_slice(&std::fs::read(f.out().join(".egohafl/last_build.json")).unwrap()).unwrap();
    let seconds = |stage: &str| j[stage]["seconds"].as_f64().unwrap();
    assert!(seconds("decode") > 0.0 && seconds("reconstruct") > 0.0 && seconds("detect") == 0.0, "{j}");
    let card = std::fs::read_to_string(f.out().join("README.md")).unwrap();
    assert!(card.contains("crop = \"opencv5\""), "the card's config names the kernel");
    f.assert_equals_clean_build();
}

/// A large export's identity is remembered by its files' stat data (`models.json` in the work
/// directory): `status` hashes none of its bytes while the files are the ones hashed, hashes the data
/// file again once it is touched (the same model: still fresh), and notices new weights of the same
/// size; `--verify` hashes everything again.
#[test]
fn a_large_exports_identity_is_remembered_by_its_stat_data() {
    let f = Fixture::built("");
    external_model(&f, 1.0);
    // 512 MiB of external data (sparse past the real weights, which ONNX Runtime reads by offset).
    let data = f.path("hamer.onnx.data");
    let big = 512u64 << 20;
    std::fs::OpenOptions::new().write(true).open(&data).unwrap().set_len(big).unwrap();
    f.build();
    assert!(f.out().join(".egohafl/models.json").is_file());
    let hashed = |more: &[&str]| {
        let s = f.status_with(more);
        (s.0["models_hashed_bytes"].as_u64().unwrap(), s)
    };
    let (n, s) = hashed(&[]);
    assert_eq!(n, 0, "a remembered export is not read: {s}");
    assert_eq!(s.counts("reconstruct"), (2, 0), "{s}");
    // Touched (a copy with its times changed, say): hashed again, the same model.
    let o = std::process::Command::new("touch").arg(&data).output().unwrap();
    assert!(o.status.success());
    let (n, s) = hashed(&[]);
    assert!(n >= big, "the touched data file is hashed again: {n}");
    assert_eq!(s.counts("reconstruct"), (2, 0), "its content is the same model: {s}");
    let (n, _) = hashed(&["--verify"]);
    assert!(n >= big, "--verify hashes every model file: {n}");
    // New weights of the same size, the mtime set back: the ctime (and content) tell.
    let mtime = std::fs::metadata(&data).unwrap().modified().unwrap();
    {
        use std::io::{Seek, Write};
        let mut file = std::fs::File::options().write(true).open(&data).unwrap();
        file.seek(std::io::SeekFrom::Start(big - 1)).unwrap();
        file.write_all(&[1]).unwrap();
        file.set_modified(mtime).unwrap();
    }
    assert_eq!(std::fs::metadata(&data).unwrap().len(), big, "the same size");
    let s = f.status();
    assert!(s.has("reconstruct", "changed", "changed: hamer model"), "{s}");
}

/// Opens of the files watched while `run` runs (inotify's `IN_OPEN`, which an open for mmap raises too),
/// and the bytes the command's process read in all (`rchar` of `/proc/<pid>/io` of a shell that ran it
/// and reaped it: a reaped child's reads are added to its parent's).
fn opens_while(files: &[&std::path::Path], args: &[&str]) -> (u64, u64, std::process::Output) {
    use std::os::unix::ffi::OsStrExt;
    let fd = unsafe { libc::inotify_init1(libc::IN_NONBLOCK) };
    assert!(fd >= 0, "inotify_init1");
    for f in files {
        let c = std::ffi::CString::new(f.as_os_str().as_bytes()).unwrap();
        assert!(unsafe { libc::inotify_add_watch(fd, c.as_ptr(), libc::IN_OPEN) } >= 0, "watch {}", f.display());
    }
    let script = "a=$(sed -n 's/^rchar: //p' /proc/$$/io); \"$0\" \"$@\"; s=$?; b=$(sed -n 's/^rchar: //p' /proc/$$/io); echo \"rchar $((b - a))\"; exit $s";
    let o = std::process::Command::new("sh").args(["-c", script, env!("CARGO_BIN_EXE_egohafl")]).args(args).output().unwrap();
    let mut opens = 0;
    let mut buf = [0u8; 4096];
    loop {
        let n = unsafe { libc::read(fd, buf.as_mut_ptr().cast(), buf.len()) };
        if n <= 0 {
            break;
        }
        let mut at = 0;
        while at < n as usize {
            let ev = unsafe { std::ptr::read_unaligned(buf[at..].as_ptr().cast::<libc::inotify_event>()) };
            opens += u64::from(ev.mask & libc::IN_OPEN != 0);
            at += std::mem::size_of::<libc::inotify_event>() + ev.len as usize;
        }
    }
    unsafe { libc::close(fd) };
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    let rchar = out.lines().rev().find_map(|l| l.strip_prefix("rchar ")).and_then(|n| n.trim().parse().ok()).expect("the shell's rchar");
    (opens, rchar, o)
}

/// A cached `annotate` task (every hand in the cache: a re-run, or a shard a caption edit did not
/// reach) never opens the HaMeR export, graph or data file, and reads a few MB in all beside a 512-MiB
/// export; a task with hands to make opens it before any work.
#[test]
fn a_cached_annotate_task_never_opens_the_export() {
    let f = Fixture::built("");
    external_model(&f, 1.0);
    let (graph, data) = (f.path("hamer.onnx"), f.path("hamer.onnx.data"));
    std::fs::OpenOptions::new().write(true).open(&data).unwrap().set_len(512 << 20).unwrap();
    let (cfg, out) = (f.config(), f.out());
    let annotate = ["annotate", cfg.to_str().unwrap(), "--output", out.to_str().unwrap(), "--shard", "0", "--of", "1"];
    // The new export: every hand to make, the export opened.
    let (opens, _, o) = opens_while(&[&graph, &data], &annotate);
    assert!(o.status.success(), "{}", text(&o));
    assert!(opens >= 2, "the export's graph and data were opened: {opens}");
    // Again: nothing to make, nothing of the export opened, a few MB read in all.
    let (opens, rchar, o) = opens_while(&[&graph, &data], &annotate);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(opens, 0, "a cached annotate opened the export: {}", text(&o));
    assert!(rchar < 32 << 20, "a cached annotate read {rchar} bytes");
    // `write` of that shard, and `status`, neither.
    let (opens, _, o) = opens_while(&[&graph, &data], &["write", cfg.to_str().unwrap(), "--output", out.to_str().unwrap(), "--of", "1"]);
    assert!(o.status.success() && opens == 0, "write opened the export {opens} times: {}", text(&o));
    let (opens, _, o) = opens_while(&[&graph, &data], &["status", cfg.to_str().unwrap(), "--output", out.to_str().unwrap()]);
    assert!(o.status.success() && opens == 0, "status opened the export {opens} times: {}", text(&o));
}
