//! A small editable build for the incremental and fault tests: copies of sample videos, a manifest,
//! captions, intrinsics and a config in a temp folder, with helpers to build, read the stage counters
//! and compare the output with a clean build of the same inputs.

use crate::common::{egohafl, root, text, video};
use std::path::{Path, PathBuf};
use std::process::Output;

pub struct Fixture {
    pub dir: tempfile::TempDir,
}

/// The default inputs: the Pexels hand clip (3-6 s) and carphone (no hands).
pub const CAPTIONS: &str =
    "video_id,start_second,end_second,text\npexels,3.0,6.0,C raises the hand.\ncarphone,0.5,3.5,C talks on the phone.\n";
/// The default inputs' tracking units: with the default `auto` scope a 3-s clip covers over half of
/// pexels' (19.7 s) and carphone's (4 s) blocks, so each video is one `video` unit.
pub const BLOCKS: u64 = 2;
pub const INTRINSICS: &str = "video_uid,start_frame,end_frame,fx,fy,cx,cy\npexels,0,471,770,770,480,270\n";

impl Fixture {
    /// `extra` is appended to the config (sections of its own).
    pub fn new(extra: &str) -> Self {
        let f = Fixture { dir: tempfile::tempdir().unwrap() };
        let v = f.path("videos");
        std::fs::create_dir_all(&v).unwrap();
        std::fs::copy(video("WolfgangLanger_Pexels.mp4"), v.join("pexels.mp4")).unwrap();
        std::fs::copy(video("carphone_pristine.mp4"), v.join("carphone.mp4")).unwrap();
        f.write("manifest.csv", "video_uid,path\npexels,pexels.mp4\ncarphone,carphone.mp4\n");
        f.write("captions.csv", CAPTIONS);
        f.write("k.csv", INTRINSICS);
        std::fs::copy(root().join("tests/models/hamer_mano.onnx"), f.path("hamer.onnx")).unwrap();
        f.write(
            "build.toml",
            &format!(
                "[inputs]\nmanifest = \"manifest.csv\"\ndata_root = \"videos\"\ncaptions = \"captions.csv\"\nintrinsics = \"k.csv\"\n[plan]\ntest_fraction = 0.0\n[reconstruct]\nmodel = \"hamer.onnx\"\n[place]\nrefine = false\n{extra}\n"
            ),
        );
        f
    }

    pub fn path(&self, rel: &str) -> PathBuf {
        self.dir.path().join(rel)
    }

    pub fn write(&self, rel: &str, text: &str) {
        std::fs::write(self.path(rel), text).unwrap();
    }

    pub fn out(&self) -> PathBuf {
        self.path("out")
    }

    pub fn config(&self) -> PathBuf {
        self.path("build.toml")
    }

    /// Runs `egohafl build` into `out` (extra environment for failpoints).
    pub fn build_into(&self, out: &Path, env: &[(&str, &str)]) -> Output {
        let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_egohafl"));
        c.args(["build", self.config().to_str().unwrap(), "--output", out.to_str().unwrap(), "--quiet", "--threads", "2"]);
        for (k, v) in env {
            c.env(k, v);
        }
        c.output().unwrap()
    }

    /// Builds into `out`, asserting success; returns the summary.
    pub fn build(&self) -> String {
        let o = self.build_into(&self.out(), &[]);
        let t = text(&o);
        assert!(o.status.success(), "build failed:\n{t}");
        t
    }

    /// The last build's counters for a stage: `(kept, cached)`.
    pub fn counters(&self, stage: &str) -> (u64, u64) {
        let j: serde_json::Value = serde_json::from_slice(&std::fs::read(self.out().join(".egohafl/last_build.json")).unwrap()).unwrap();
        let s = j.as_array().unwrap().iter().find(|e| e[0] == stage).unwrap_or_else(|| panic!("no stage {stage} in {j}"));
        (s[1]["kept"].as_u64().unwrap(), s[1]["cached"].as_u64().unwrap())
    }

    /// Every shard's bytes, by file name.
    pub fn shards(out: &Path) -> Vec<(String, Vec<u8>)> {
        let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(out.join("data"))
            .unwrap()
            .map(|e| e.unwrap())
            .map(|e| (e.file_name().into_string().unwrap(), std::fs::read(e.path()).unwrap()))
            .collect();
        v.sort();
        v
    }

    /// Asserts the output equals, byte for byte, a clean build of the same inputs into a fresh folder.
    pub fn assert_equals_clean_build(&self) {
        let clean = self.path(&format!("clean-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&clean);
        let o = self.build_into(&clean, &[]);
        assert!(o.status.success(), "clean build failed:\n{}", text(&o));
        let (a, b) = (Self::shards(&self.out()), Self::shards(&clean));
        assert_eq!(a.iter().map(|s| &s.0).collect::<Vec<_>>(), b.iter().map(|s| &s.0).collect::<Vec<_>>(), "shard names differ");
        for (x, y) in a.iter().zip(&b) {
            assert!(x.1 == y.1, "{} differs from a clean build", x.0);
        }
        // (compared whole above; messages stay short)
        assert_eq!(std::fs::read(self.out().join("README.md")).unwrap(), std::fs::read(clean.join("README.md")).unwrap(), "card differs");
        std::fs::remove_dir_all(&clean).unwrap();
    }

    pub fn status(&self) -> String {
        let o = egohafl(&["status", self.config().to_str().unwrap(), "--output", self.out().to_str().unwrap()]);
        assert!(o.status.success(), "{}", text(&o));
        text(&o)
    }
}
