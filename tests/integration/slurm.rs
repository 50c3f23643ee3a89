//! Slurm arrays across one real single-node Slurm (Debian's slurm-wlm + munge, daemons started by the
//! test without systemd, state in a temp dir, loopback only): a 4-task annotate array with the dependent
//! write job from manifests/slurm/, one task killed, that index resubmitted, and the result equal to a
//! local build byte for byte.

use crate::common::{root, text};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

struct Cluster {
    dir: tempfile::TempDir,
}

impl Cluster {
    fn conf(&self) -> PathBuf {
        self.dir.path().join("slurm.conf")
    }
    fn cmd(&self, prog: &str) -> Command {
        let mut c = Command::new(prog);
        c.env("SLURM_CONF", self.conf());
        c
    }
    fn run(&self, prog: &str, args: &[&str]) -> String {
        let o = self.cmd(prog).args(args).output().unwrap();
        assert!(o.status.success(), "{prog} {args:?}: {}", text(&o));
        String::from_utf8_lossy(&o.stdout).trim().to_owned()
    }
    fn state(&self, job: &str) -> String {
        self.run("squeue", &["-h", "-j", job, "-o", "%T"])
    }
    fn wait_gone(&self, job: &str, limit: Duration) {
        let t = Instant::now();
        while !self.state(job).is_empty() {
            assert!(t.elapsed() < limit, "job {job} still {}", self.state(job));
            std::thread::sleep(Duration::from_millis(200));
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new("bash").arg(root().join("tests/slurm/cluster.sh")).arg("stop").arg(self.dir.path()).status();
    }
}

fn sbatch(c: &Cluster, script: &str, args: &[&str], out: &Path) -> String {
    let mut cmd = c.cmd("sbatch");
    cmd.arg("--parsable").args(args).arg(root().join("manifests/slurm").join(script));
    cmd.env("N", "4")
        .env("CONFIG", root().join("manifests/sample.toml"))
        .env("OUT", out)
        .env("EGOHAFL", env!("CARGO_BIN_EXE_egohafl"))
        .current_dir(c.dir.path());
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "sbatch {script}: {}", text(&o));
    String::from_utf8_lossy(&o.stdout).trim().split(';').next().unwrap().to_owned()
}

#[test]
fn a_slurm_array_with_a_killed_task_resubmitted_equals_a_local_build() {
    let tools = ["sbatch", "squeue", "scancel", "slurmctld", "slurmd", "munged"];
    let missing: Vec<&str> = tools
        .iter()
        .copied()
        .filter(|t| Command::new("sh").args(["-c", &format!("command -v {t}")]).output().map(|o| !o.status.success()).unwrap_or(true))
        .collect();
    if !missing.is_empty() {
        // Not run is never `ok` by default: `.ci/setup.sh --test` installs Slurm, as it installs the
        // videos and models every other test needs. Only an explicit EGOHAFL_SKIP_SLURM=1 (outside CI)
        // skips it, and says so past the harness's capture.
        let allowed = std::env::var("EGOHAFL_SKIP_SLURM").as_deref() == Ok("1") && std::env::var("CI").as_deref() != Ok("true");
        assert!(
            allowed,
            "{missing:?} not installed: run `bash .ci/setup.sh --test` (it installs slurm-wlm and munge), or set EGOHAFL_SKIP_SLURM=1 to skip this test outside CI"
        );
        use std::io::Write;
        let _ = writeln!(
            std::io::stderr(),
            "\n*** SKIPPED slurm::a_slurm_array_with_a_killed_task_resubmitted_equals_a_local_build: {missing:?} not installed, EGOHAFL_SKIP_SLURM=1 ***\n"
        );
        return;
    }
    let c = Cluster { dir: tempfile::tempdir().unwrap() };
    let o = Command::new("bash").arg(root().join("tests/slurm/cluster.sh")).arg("start").arg(c.dir.path()).output().unwrap();
    assert!(o.status.success(), "cluster start: {}", text(&o));
    let out = c.dir.path().join("dataset");
    let jid = sbatch(&c, "annotate.sbatch", &["--array=0-3"], &out);
    let wid = sbatch(&c, "write.sbatch", &[&format!("--dependency=afterok:{jid}")], &out);
    // Kill task 0 (the Pexels video, the longest) while it runs.
    let t = Instant::now();
    while c.state(&format!("{jid}_0")) != "RUNNING" {
        assert!(t.elapsed() < Duration::from_secs(60), "task 0 never ran: {}", c.state(&jid));
        std::thread::sleep(Duration::from_millis(100));
    }
    // Killed once it is annotating: its lock in the work directory is taken (no fixed sleep).
    let lock = out.join(".egohafl/locks/annotate-0-of-4");
    while !lock.exists() {
        assert!(t.elapsed() < Duration::from_secs(60), "task 0 never took its lock {}", lock.display());
        std::thread::sleep(Duration::from_millis(20));
    }
    c.run("scancel", &["--signal=KILL", &format!("{jid}_0")]);
    c.wait_gone(&jid, Duration::from_secs(120));
    let marker = |i: usize| out.join(format!(".egohafl/annotate/{i}-of-4.json")).is_file();
    assert!(!marker(0) && marker(1) && marker(2) && marker(3), "markers: {:?}", (0..4).map(marker).collect::<Vec<_>>());
    assert!(!out.join("README.md").exists(), "write must not run after a failed annotate task");
    assert!(c.state(&wid).contains("PENDING"), "write waits on its dependency: {}", c.state(&wid));
    c.run("scancel", &[&wid]);
    // Resubmit the killed index with the same N, then write.
    let jid2 = sbatch(&c, "annotate.sbatch", &["--array=0"], &out);
    let wid2 = sbatch(&c, "write.sbatch", &[&format!("--dependency=afterok:{jid2}")], &out);
    c.wait_gone(&wid2, Duration::from_secs(180));
    assert!(out.join("README.md").is_file(), "write did not complete; logs in {}", c.dir.path().display());
    // Equal to a local build (the suite's one 2-thread build of the sample), byte for byte.
    let local = &crate::common::sample().out;
    let (a, b) = (crate::fixture::Fixture::shards(&out), crate::fixture::Fixture::shards(local));
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert!(x == y, "{} differs from the local build", x.0);
    }
    assert_eq!(std::fs::read(out.join("README.md")).unwrap(), std::fs::read(local.join("README.md")).unwrap());
}
