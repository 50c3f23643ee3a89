//! Untrusted data stays in its folder (issue 28): ids that would be paths are bad rows where they enter
//! (manifest, captions, clip lists) and are refused where they are used (an edited shard, an edited
//! record of an export's videos); outputs never land on the inputs, the root or the home folder; a
//! build writes nothing under `$HOME`; small files (a marker, a token file, a shard) are opened only if
//! they are regular files and read with a cap (issue 40). The token's redaction is
//! `publish::no_token_prints_wherever_it_came_from`.

use crate::common::{egohafl, python, text};
use crate::fixture::Fixture;
use std::path::Path;

/// A file outside the fixture's folders that a traversal id would reach, and its bytes.
fn victim(f: &Fixture) -> (std::path::PathBuf, Vec<u8>) {
    let p = f.path("outside/victim.mp4");
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(&p, b"the user's file").unwrap();
    (p, b"the user's file".to_vec())
}

fn failures(out: &Path) -> String {
    std::fs::read_to_string(out.join("failures.jsonl")).unwrap_or_default()
}

#[test]
fn traversal_ids_in_the_manifest_captions_and_clip_lists_are_bad_rows() {
    let f = Fixture::new("");
    let (victim, bytes) = victim(&f);
    f.write("manifest.csv", "video_uid,path\npexels,pexels.mp4\ncarphone,carphone.mp4\n../outside/victim,s3://ego4d/x.mp4\n");
    f.write("captions.csv", &format!("{}../outside/victim,0.0,3.0,C waves.\n\"a/b\",0.0,3.0,C waves.\n", crate::fixture::CAPTIONS));
    let t = f.build();
    let fl = failures(&f.out());
    assert!(fl.contains("bad_manifest_row") && fl.contains("video_uid `../outside/victim` holds a path separator"), "{fl}");
    assert!(fl.contains("bad_caption_row") && fl.contains("video_id `a/b` holds a path separator"), "{fl}");
    assert_eq!(crate::common::read_rows(&f.out()).len(), 2, "{t}");
    assert_eq!(std::fs::read(&victim).unwrap(), bytes);
    // SFHand's clip lists: the same id is a bad row there too.
    let g = Fixture::new("");
    g.write(
        "train.csv",
        "uid,video_id,start_second,end_second,caption,fx,fy,cx,cy,vid_w,vid_h\n\
         pexels_3.0,pexels,3.0,6.0,C raises the hand.,,,,,,\n\
         x_0.0,../outside/victim,0.0,3.0,C waves.,,,,,,\n\
         ../y,pexels,6.0,9.0,C waves.,,,,,,\n",
    );
    let cfg = std::fs::read_to_string(g.config())
        .unwrap()
        .replace("captions = \"captions.csv\"", "clips = { train = \"train.csv\" }")
        .replace("[plan]\ntest_fraction = 0.0\n", "");
    g.write("build.toml", &cfg);
    g.build();
    let fl = failures(&g.out());
    assert!(fl.contains("video_id `../outside/victim` holds a path separator"), "{fl}");
    assert!(fl.contains("uid `../y` holds a path separator"), "{fl}");
    assert_eq!(crate::common::read_rows(&g.out()).len(), 1);
}

#[test]
fn an_edited_shard_or_video_record_cannot_reach_outside_the_export() {
    let f = Fixture::built("");
    let (victim, bytes) = victim(&f);
    let mano = crate::common::mano_npz();
    let out = f.path("sfhand");
    let export = |extra: &[&str]| {
        let mut a = vec!["export".to_owned(), f.out().to_str().unwrap().to_owned(), out.to_str().unwrap().to_owned()];
        a.extend(["--mano".to_owned(), mano.to_str().unwrap().to_owned()]);
        a.extend(extra.iter().map(|s| s.to_string()));
        egohafl(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    // An earlier export's record naming `../../outside/victim`: never linked in, never touched.
    let o = export(&["--videos"]);
    assert!(o.status.success(), "{}", text(&o));
    let rec = out.join("v1/videos_224p/.egohafl-videos.json");
    let mut r: serde_json::Value = serde_json::from_slice(&std::fs::read(&rec).unwrap()).unwrap();
    let one = r["pexels"].clone();
    r["../../../outside/victim"] = one;
    std::fs::write(&rec, serde_json::to_vec(&r).unwrap()).unwrap();
    let o = export(&[]);
    assert!(o.status.success(), "{}", text(&o));
    let names: Vec<String> =
        std::fs::read_dir(out.join("v1/videos_224p")).unwrap().flatten().map(|e| e.file_name().into_string().unwrap()).collect();
    assert!(!names.iter().any(|n| n.contains("victim")), "{names:?}");
    assert_eq!(std::fs::read(&victim).unwrap(), bytes);
    // A shard whose video_id was edited into a path: every reader refuses the row, naming it.
    let shard = crate::common::shard_files(&f.out())[0].clone();
    python(&[
        "-c",
        &format!(
            "import pyarrow.parquet as pq, pyarrow as pa\n\
             t = pq.read_table('{s}')\n\
             ids = t.column('video_id').to_pylist(); ids[0] = '../../outside/victim'\n\
             t = t.set_column(t.schema.get_field_index('video_id'), t.schema.field('video_id'), pa.array(ids, pa.string()))\n\
             pq.write_table(t, '{s}')\n",
            s = shard.display()
        ),
    ]);
    let o = export(&["--videos"]);
    let t = text(&o);
    assert!(!o.status.success(), "{t}");
    assert!(t.contains("video_id `../../outside/victim` holds a path separator") && t.contains("row 0"), "{t}");
    assert_eq!(std::fs::read(&victim).unwrap(), bytes);
    let o = egohafl(&["compare", f.out().to_str().unwrap(), f.out().to_str().unwrap()]);
    assert!(!o.status.success() && text(&o).contains("holds a path separator"), "{}", text(&o));
}

#[test]
fn outputs_never_land_on_the_inputs_the_root_or_home() {
    // A build of its own: its sources.json names this fixture's videos folder.
    let f = Fixture::new("");
    f.build();
    let cfg = f.config();
    let cfg = cfg.to_str().unwrap();
    let refused = |args: &[&str], needle: &str| {
        let o = egohafl(args);
        let t = text(&o);
        assert!(!o.status.success(), "{args:?}: {t}");
        assert!(t.contains(needle), "{args:?}: {t}");
    };
    let videos = f.path("videos");
    let before: Vec<_> = std::fs::read_dir(&videos).unwrap().flatten().map(|e| e.file_name()).collect();
    refused(&["build", cfg, "-o", "/", "--quiet"], "is the filesystem root");
    refused(&["build", cfg, "-o", videos.join("out").to_str().unwrap(), "--quiet"], "lies inside the videos' data root");
    refused(&["build", cfg, "-o", f.dir.path().to_str().unwrap(), "--quiet"], "holds the videos' data root");
    let home = tempfile::tempdir().unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_egohafl"))
        .args(["build", cfg, "-o", home.path().to_str().unwrap(), "--quiet"])
        .env("HOME", home.path())
        .output()
        .unwrap();
    assert!(!o.status.success() && text(&o).contains("the home folder"), "{}", text(&o));
    let mano = crate::common::mano_npz();
    let ds = f.out();
    refused(
        &["export", ds.to_str().unwrap(), videos.to_str().unwrap(), "--mano", mano.to_str().unwrap(), "--force"],
        "is a folder of the source videos",
    );
    let after: Vec<_> = std::fs::read_dir(&videos).unwrap().flatten().map(|e| e.file_name()).collect();
    assert_eq!(before, after, "the videos folder is untouched");
    // A work_dir outside the output holding someone else's files.
    std::fs::create_dir_all(f.path("theirs")).unwrap();
    std::fs::write(f.path("theirs/notes.txt"), "mine").unwrap();
    let c = std::fs::read_to_string(f.config()).unwrap() + "[output]\nwork_dir = \"theirs\"\n";
    f.write("build.toml", &c);
    refused(&["build", cfg, "-o", f.path("out2").to_str().unwrap(), "--quiet"], "holds files egohafl did not write");
    assert_eq!(std::fs::read_to_string(f.path("theirs/notes.txt")).unwrap(), "mine");
}

/// Another video copied over a source (same name, another size and content): `export --videos` refuses
/// it, naming the video, instead of encoding it for labels made on the first; the copy of the same file
/// (another mtime) is the same video.
#[test]
fn a_swapped_source_is_refused_by_export_videos() {
    let f = Fixture::new("");
    f.build();
    let mano = crate::common::mano_npz();
    let export = || {
        egohafl(&[
            "export",
            f.out().to_str().unwrap(),
            f.path("sfhand").to_str().unwrap(),
            "--mano",
            mano.to_str().unwrap(),
            "--videos",
            "--force",
        ])
    };
    let pexels = f.path("videos/pexels.mp4");
    let bytes = std::fs::read(&pexels).unwrap();
    std::fs::remove_file(&pexels).unwrap();
    std::fs::write(&pexels, &bytes).unwrap();
    let o = export();
    assert!(o.status.success(), "a copy of the same file is the same video: {}", text(&o));
    std::fs::copy(f.path("videos/carphone.mp4"), &pexels).unwrap();
    let o = export();
    let t = text(&o);
    assert!(!o.status.success(), "{t}");
    assert!(t.contains("video `pexels`") && t.contains("is not the video the dataset's labels were made on"), "{t}");
    // One byte changed between the sampled ranges (64 of 4 KiB): the identity holds, so only the
    // whole-file hash the build took when it tracked the video (`--verify`) can tell.
    let mut edited = bytes.clone();
    let step = (edited.len() - 4096) / 63;
    assert!(step > 8192, "the fixture video is large enough to have unsampled bytes");
    edited[4096 + (step - 4096) / 2] ^= 0x55;
    std::fs::write(&pexels, &edited).unwrap();
    let o = export();
    assert!(o.status.success(), "the sampled identity cannot see it: {}", text(&o));
    let (ds, target) = (f.out(), f.path("sfhand"));
    let verified = |extra: &str| {
        egohafl(&["export", ds.to_str().unwrap(), target.to_str().unwrap(), "--mano", mano.to_str().unwrap(), "--videos", "--force", extra])
    };
    let o = verified("--verify");
    let t = text(&o);
    assert!(!o.status.success() && t.contains("video `pexels`") && t.contains("sha256"), "{t}");
    std::fs::write(&pexels, &bytes).unwrap();
    let o = verified("--verify");
    assert!(o.status.success(), "{}", text(&o));
}

/// Two `--videos` exports of the same dataset are byte-identical, every file of them: bikes.mp4 (an
/// odd 527-px side at 224 px, cropped to 526, not resampled) differed in every frame before, its
/// conversion reading uninitialised row padding.
#[test]
fn two_video_exports_are_byte_identical() {
    let s = crate::common::sample_hamer();
    let mano = crate::common::mano_npz();
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    for out in [&a, &b] {
        let o = egohafl(&["export", s.out.to_str().unwrap(), out.to_str().unwrap(), "--mano", mano.to_str().unwrap(), "--videos"]);
        assert!(o.status.success() && text(&o).contains("3 encoded"), "{}", text(&o));
    }
    let (fa, fb) = (walk(&a), walk(&b));
    let rel = |v: &[std::path::PathBuf], root: &Path| v.iter().map(|p| p.strip_prefix(root).unwrap().to_path_buf()).collect::<Vec<_>>();
    assert_eq!(rel(&fa, &a), rel(&fb, &b));
    assert!(fa.iter().any(|p| p.ends_with("v1/videos_224p/bikes.mp4")), "{fa:?}");
    // Every file that differs, with its sizes.
    let differ: Vec<String> = fa
        .iter()
        .filter(|p| p.is_file())
        .filter_map(|p| {
            let (x, y) = (std::fs::read(p).unwrap(), std::fs::read(b.join(p.strip_prefix(&a).unwrap())).unwrap());
            (x != y).then(|| format!("{} ({} vs {} bytes)", p.strip_prefix(&a).unwrap().display(), x.len(), y.len()))
        })
        .collect();
    assert!(differ.is_empty(), "files that differ between two exports: {differ:?}");
    let o = std::process::Command::new("ffprobe")
        .args(["-v", "error", "-show_entries", "stream=width,height", "-of", "csv=p=0"])
        .arg(a.join("v1/videos_224p/bikes.mp4"))
        .output()
        .unwrap();
    assert_eq!(String::from_utf8_lossy(&o.stdout).trim(), "526,224");
}

#[test]
fn a_build_writes_nothing_under_home() {
    let f = Fixture::new("");
    let home = tempfile::tempdir().unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_egohafl"))
        .args(["build", f.config().to_str().unwrap(), "-o", f.out().to_str().unwrap(), "--quiet"])
        .env("HOME", home.path())
        .env_remove("ORT_DISABLE_TELEMETRY")
        .env_remove("XDG_CACHE_HOME")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let left: Vec<_> = walk(home.path());
    assert!(left.is_empty(), "written under HOME: {left:?}");
}

fn walk(d: &Path) -> Vec<std::path::PathBuf> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(d).into_iter().flatten().flatten() {
        v.push(e.path());
        if e.path().is_dir() {
            v.extend(walk(&e.path()));
        }
    }
    v
}

/// A video identical to another under a second id (a hard link: the same bytes and mtime, so the same
/// cache keys) is tracked once, and its `sources.json` entry still records its identity, so
/// `export --videos` can check it (found by the release-size bench, whose videos are such links).
#[test]
fn a_video_identical_to_another_keeps_its_identity_for_export() {
    let f = Fixture::built("");
    // Added after pexels was tracked: the twin's track is pexels' cache entry, never stored for it.
    std::fs::hard_link(f.path("videos/pexels.mp4"), f.path("videos/twin.mp4")).unwrap();
    f.write("manifest.csv", "video_uid,path\npexels,pexels.mp4\ncarphone,carphone.mp4\ntwin,twin.mp4\n");
    f.write("captions.csv", &format!("{}twin,3.0,6.0,C raises the hand.\n", crate::fixture::CAPTIONS));
    f.build();
    assert_eq!(f.counters("detect").0, 0, "the twin is served from pexels' entry");
    let sources: serde_json::Value = serde_json::from_slice(&std::fs::read(f.out().join("sources.json")).unwrap()).unwrap();
    let identity = |v: &str| sources[v]["identity"].as_str().map(str::to_owned);
    assert!(identity("twin").is_some() && identity("twin") == identity("pexels"), "{sources}");
    let mano = crate::common::mano_npz();
    let (ds, out) = (f.out(), f.path("sfhand"));
    let o = egohafl(&["export", ds.to_str().unwrap(), out.to_str().unwrap(), "--mano", mano.to_str().unwrap(), "--videos"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(out.join("v1/videos_224p/twin.mp4").is_file());
}

/// Runs `egohafl args` with `env`, killed after 60 s; gives its status (`None`: it had to be killed),
/// its peak RSS in MiB (the child's rusage) and its output.
fn bounded_run(args: &[&str], env: &[(&str, &str)]) -> (Option<i32>, f64, String) {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_egohafl"));
    c.args(args);
    for (k, v) in env {
        c.env(k, v);
    }
    bounded(c)
}

/// [`bounded_run`] of any command.
fn bounded(mut c: std::process::Command) -> (Option<i32>, f64, String) {
    c.stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped());
    // A hook before exec makes the standard library fork rather than vfork: the child's ru_maxrss then
    // starts from this process's current RSS, not from its high-water mark (vfork's child execs from
    // this process's own memory map and keeps its peak).
    unsafe {
        use std::os::unix::process::CommandExt;
        c.pre_exec(|| Ok(()));
    }
    let mut child = c.spawn().unwrap();
    let pid = child.id() as libc::pid_t;
    let (mut out, mut err) = (child.stdout.take().unwrap(), child.stderr.take().unwrap());
    let readers = std::thread::spawn(move || {
        use std::io::Read;
        let (mut a, mut b) = (String::new(), String::new());
        let _ = out.read_to_string(&mut a);
        let _ = err.read_to_string(&mut b);
        a + &b
    });
    let t0 = std::time::Instant::now();
    let (mut status, mut ru) = (0, unsafe { std::mem::zeroed::<libc::rusage>() });
    loop {
        let r = unsafe { libc::wait4(pid, &mut status, libc::WNOHANG, &mut ru) };
        if r == pid {
            break;
        }
        if t0.elapsed().as_secs() > 60 {
            unsafe { libc::kill(pid, libc::SIGKILL) };
            unsafe { libc::wait4(pid, &mut status, 0, &mut ru) };
            return (None, ru.ru_maxrss as f64 / 1024.0, readers.join().unwrap());
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let code = libc::WIFEXITED(status).then(|| libc::WEXITSTATUS(status));
    (code, ru.ru_maxrss as f64 / 1024.0, readers.join().unwrap())
}

/// Small files egohafl reads are opened only if they are regular files and read with a cap: a 3-GiB
/// (sparse) dataset marker, a token path that is `/dev/zero` or a FIFO, and a FIFO in place of a shard
/// neither fill memory nor hang a command; each ends within a minute under 512 MiB.
#[test]
fn hostile_small_files_are_refused_not_read() {
    let f = Fixture::built("");
    let out = f.out();
    let marker = out.join(".egohafl-dataset");
    let keep = std::fs::read(&marker).unwrap();
    std::fs::OpenOptions::new().write(true).open(&marker).unwrap().set_len(3 << 30).unwrap();
    let (code, rss, t) = bounded_run(&["build", f.config().to_str().unwrap(), "--output", out.to_str().unwrap(), "--quiet"], &[]);
    assert!(code.is_some_and(|c| c != 0 && c != 101) && rss < 512.0, "a 3-GiB marker: {code:?}, {rss:.0} MiB\n{t}");
    assert!(t.contains("cannot read the dataset marker") && t.contains(".egohafl-dataset"), "the marker named\n{t}");
    std::fs::write(&marker, keep).unwrap();

    let fifo = f.path("token-fifo");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let hf_home = f.path("hf-home");
    std::fs::create_dir_all(&hf_home).unwrap();
    for token in ["/dev/zero", fifo.to_str().unwrap()] {
        let env = [("HF_TOKEN_PATH", token), ("HF_HOME", hf_home.to_str().unwrap())];
        let (code, rss, t) = bounded_run(&["upload", out.to_str().unwrap(), "--repo", "me/data", "--endpoint", "http://127.0.0.1:9"], &env);
        assert!(code.is_some_and(|c| c != 0 && c != 101) && rss < 512.0, "HF_TOKEN_PATH={token}: {code:?}, {rss:.0} MiB\n{t}");
        assert!(t.contains(token), "HF_TOKEN_PATH={token}: the file named\n{t}");
    }

    let shard = std::fs::read_dir(out.join("data"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|x| x == "parquet"))
        .unwrap();
    std::fs::remove_file(&shard).unwrap();
    let c = std::ffi::CString::new(shard.to_str().unwrap()).unwrap();
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let (code, _, t) = bounded_run(&["ls", out.to_str().unwrap()], &[]);
    let name = shard.file_name().unwrap().to_string_lossy().into_owned();
    assert!(code.is_some_and(|c| c != 0) && t.contains(&name) && t.contains("not a regular file"), "a FIFO shard: {code:?}\n{t}");
}

/// `[reconstruct] threads = 1024` (in range) under an address-space limit (`ulimit -v`, as SGE's
/// `h_vmem` sets): ONNX Runtime's pool is capped at the machine's cores, so the build finishes instead
/// of waiting forever for threads that cannot start.
#[test]
fn a_thread_count_past_the_cores_finishes_under_an_address_space_limit() {
    let f = Fixture::new("");
    let cfg = std::fs::read_to_string(f.config()).unwrap().replace("model = \"hamer.onnx\"\n", "model = \"hamer.onnx\"\nthreads = 1024\n");
    f.write("build.toml", &cfg);
    let mut c = std::process::Command::new("bash");
    let script = "ulimit -v 6000000; exec \"$0\" build \"$1\" --output \"$2\" --quiet --threads 2";
    c.args(["-c", script, env!("CARGO_BIN_EXE_egohafl"), f.config().to_str().unwrap(), f.out().to_str().unwrap()]);
    let (code, _, t) = bounded(c);
    assert_eq!(code, Some(0), "{t}");
    assert!(f.counters("reconstruct").0 > 0, "HaMeR ran");
}

/// A received shard whose one row lies about its size (the three: 4,000,000 frames in a 22-KB
/// shard, 1,000,000 hands on one frame, a 256-MiB caption) is refused from its footer by every reader
/// (`ls`, `compare`, `preview`, `export`, `upload`'s check), naming the shard, the row and the field,
/// within 512 MiB and a minute.
#[test]
fn parquet_bombs_are_refused_by_every_reader_in_bounded_memory() {
    use egohafl::dataset::shard::{write_shard, writer_properties};
    let f = Fixture::built("");
    let out = f.out();
    let row = crate::common::read_rows(&out).into_iter().find(|r| r.frames.iter().any(|fr| !fr.hands.is_empty())).unwrap();
    let uid = row.uid.clone();
    let hand = row.frames.iter().flat_map(|fr| fr.hands.iter()).next().unwrap().clone();
    // Each bomb is made, written and dropped before the commands run: a child's peak RSS (wait4's
    // ru_maxrss) counts what this process held when it spawned the child.
    let make = |name: &str| -> egohafl::dataset::ClipRow {
        let mut r = row.clone();
        match name {
            "frames" => r.frames = vec![egohafl::dataset::schema::FrameRow { hands: Vec::new(), ..r.frames[0].clone() }; 4_000_000],
            "hands" => {
                r.frames.truncate(1);
                r.frames[0].hands = vec![hand.clone(); 1_000_000];
            }
            _ => r.caption = "x".repeat(256 << 20),
        }
        r
    };
    let data = out.join("data");
    let props = writer_properties(&Default::default()).unwrap();
    let export = f.path("export");
    let bombs = [
        ("frames", "annotation.list.item.frame_index"),
        ("hands", "annotation.list.item.hands.list.item.is_right"),
        ("caption", "column `caption`"),
    ];
    for (name, field) in bombs {
        for s in std::fs::read_dir(&data).unwrap().flatten() {
            std::fs::remove_file(s.path()).unwrap();
        }
        let shard = "train-00000-of-00001.parquet";
        write_shard(&data, shard, &[make(name)], &props).unwrap();
        unsafe { libc::malloc_trim(0) };
        let size = std::fs::metadata(data.join(shard)).unwrap().len();
        let o = out.to_str().unwrap();
        let runs: [(&str, Vec<&str>); 5] = [
            ("ls", vec!["ls", o]),
            ("compare", vec!["compare", o, o]),
            ("preview", vec!["preview", o, &uid, "-o", "/dev/null"]),
            ("export", vec!["export", o, export.to_str().unwrap()]),
            ("upload", vec!["upload", o, "--repo", "me/data", "--endpoint", "http://127.0.0.1:9"]),
        ];
        for (cmd, args) in runs {
            let (code, rss, t) = bounded_run(&args, &[("HF_TOKEN", "hf_bombtoken0123456789")]);
            assert!(code.is_some_and(|c| c != 0 && c != 101), "{name} bomb ({size} bytes), {cmd}: {code:?}\n{t}");
            eprintln!("{name} bomb ({size} bytes), {cmd}: exit {code:?}, {rss:.0} MiB peak");
            assert!(rss < 512.0, "{name} bomb, {cmd}: {rss:.0} MiB peak\n{t}");
            assert!(
                t.contains(shard) && t.contains("row 0") && t.contains(field),
                "{name} bomb, {cmd}: the shard, row and field named\n{t}"
            );
        }
    }
}
