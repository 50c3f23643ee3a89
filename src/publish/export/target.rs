//! target: where an export goes, and how it gets there whole. A target is refused when it is, holds
//! or lies in a dataset or a folder of its inputs (the source videos, the MANO file), when it is a file
//! or holds the current folder, and (without `--force`) when egohafl did not write it. The finished
//! export, written in a temporary sibling folder, is swapped into place by one atomic exchange where
//! the file system has it, else set aside, renamed in and the old one removed; a killed run's
//! siblings are put back or removed by the next one.

use super::{werr, ExportError, EXPORT_MARKER};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// Refuses a target that is, holds or lies in a folder of the dataset's source videos (as its
/// `sources.json` records them), or is or holds the MANO file (the dataset itself is
/// [`refuse_datasets`]'s).
pub(super) fn refuse_inputs(dataset: &Path, out: &Path, mano: &Path) -> Result<(), ExportError> {
    use crate::util::places::Input;
    let folders: BTreeSet<PathBuf> = crate::publish::preview::recorded_videos(dataset)
        .unwrap_or_default()
        .into_values()
        .filter_map(|p| p.parent().map(Path::to_path_buf))
        .collect();
    let mut inputs: Vec<Input> = folders.into_iter().map(|f| Input::dir("a folder of the source videos", f)).collect();
    inputs.push(Input::file("the MANO file", mano));
    Ok(crate::util::places::check_target(out, &inputs)?)
}

/// `.{name}.{tag}-{pid}`: a sibling of `out` used while exporting.
pub(super) fn sibling(out: &Path, tag: &str, pid: u32) -> PathBuf {
    let name = out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    out.with_file_name(format!(".{name}.{tag}-{pid}"))
}

/// Siblings of `out` left by killed exports: `(path, tag)` for `.{name}.tmp-PID` and `.{name}.old-PID`
/// whose process is gone.
fn abandoned(out: &Path) -> Vec<(PathBuf, &'static str)> {
    let name = out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let mut found = Vec::new();
    for e in std::fs::read_dir(crate::util::atomic::parent_dir(out)).into_iter().flatten().flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        for tag in ["tmp", "old"] {
            if crate::util::atomic::left_by(&n, &format!(".{name}.{tag}-"))
                .is_some_and(|pid| pid == std::process::id() || crate::util::atomic::process_gone(pid))
            {
                found.push((e.path(), tag));
            }
        }
    }
    found.sort();
    found
}

/// Before an export: puts back an export a killed run had set aside, removes abandoned temporary
/// folders, and refuses to replace a folder egohafl did not write.
/// Refuses an export target that is a dataset, holds one, or lies inside one: `--force` replaces an old
/// export or a user's folder, never a dataset and its cache.
pub(super) fn refuse_datasets(dataset: &Path, out: &Path) -> Result<(), ExportError> {
    use crate::dataset::DATASET_MARKER;
    let refuse = || Err(ExportError::IsDataset { out: out.to_path_buf(), marker: DATASET_MARKER });
    let real = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let (ds, target) = (real(dataset), real(out));
    if ds.starts_with(&target) || target.starts_with(&ds) {
        return refuse();
    }
    if out.join(DATASET_MARKER).exists() || out.join(".egohafl").exists() {
        return refuse();
    }
    // A target below some dataset folder (its `data/`, say).
    if target.ancestors().skip(1).any(|a| a.join(DATASET_MARKER).is_file()) {
        return refuse();
    }
    Ok(())
}

/// Refuses a target that cannot be replaced whole: a file (even with `--force`: it is the user's), or the
/// current folder or one that holds it (a rename cannot move it; the process works there).
fn refuse_target(out: &Path) -> Result<(), ExportError> {
    let bad = |why| Err(ExportError::BadTarget { out: out.to_path_buf(), why });
    if out.exists() && !out.is_dir() {
        return bad("is a file, not a folder");
    }
    let real = std::fs::canonicalize(out).unwrap_or_else(|_| out.to_path_buf());
    if real.parent().is_none() || std::env::current_dir().is_ok_and(|cwd| cwd.starts_with(&real)) {
        return bad("is the current folder, or holds it");
    }
    Ok(())
}

pub(super) fn prepare_target(out: &Path, force: bool) -> Result<(), ExportError> {
    refuse_target(out)?;
    for (p, tag) in abandoned(out) {
        if tag == "old" && !out.exists() {
            std::fs::rename(&p, out).map_err(|e| werr(&p, e))?;
        } else if p.join(EXPORT_MARKER).is_file() || tag == "tmp" {
            std::fs::remove_dir_all(&p).map_err(|e| werr(&p, e))?;
        }
    }
    if out.exists() && !force && !out.join(EXPORT_MARKER).is_file() {
        return Err(ExportError::Foreign { path: out.to_path_buf() });
    }
    Ok(())
}

/// Exchanges two paths atomically (Linux `renameat2(RENAME_EXCHANGE)`).
fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
    use std::os::unix::ffi::OsStrExt;
    let ca = std::ffi::CString::new(a.as_os_str().as_bytes())?;
    let cb = std::ffi::CString::new(b.as_os_str().as_bytes())?;
    // SAFETY: two valid NUL-terminated paths; the call reads them and touches no memory of ours.
    let r = unsafe { libc::renameat2(libc::AT_FDCWD, ca.as_ptr(), libc::AT_FDCWD, cb.as_ptr(), libc::RENAME_EXCHANGE) };
    if r == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Swaps the finished `tmp` into `out`: one atomic exchange where the file system has it (at every
/// moment `out` is one whole export), else rename aside, rename in, remove (see the module doc).
pub(super) fn swap_into_place(tmp: &Path, out: &Path) -> Result<(), ExportError> {
    if !out.exists() {
        return crate::util::atomic::rename(tmp, out).map_err(|e| werr(out, e));
    }
    if exchange(tmp, out).is_ok() {
        crate::util::failpoint::hit(crate::util::failpoint::Point::ExportSwap);
        return std::fs::remove_dir_all(tmp).map_err(|e| werr(tmp, e));
    }
    let old = sibling(out, "old", std::process::id());
    crate::util::atomic::rename(out, &old).map_err(|e| werr(out, e))?;
    crate::util::failpoint::hit(crate::util::failpoint::Point::ExportSwap);
    crate::util::atomic::rename(tmp, out).map_err(|e| werr(out, e))?;
    std::fs::remove_dir_all(&old).map_err(|e| werr(&old, e))
}
