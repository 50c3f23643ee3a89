//! What a video id and a clip uid may be, and the one way a name read from data becomes a path.
//!
//! Ids come from files someone else wrote (a manifest's `video_uid`, a caption's `video_id` or `uid`,
//! SFHand's clip lists, a dataset's shard rows, `sources.json`), so they are checked where they enter
//! ([`check`]: a bad id is a bad row, named and counted) and again where they are used ([`file_in`]: a
//! name that is not one plain file name, or that resolves out of its folder, is refused), so that an
//! edited dataset cannot reach past a check its build made.
//!
//! An id is 1 to [`MAX_ID_BYTES`] bytes of UTF-8 with no `/`, `\`, NUL or other control character,
//! is not `.` or `..` and does not start with `.` (a hidden file, or one of egohafl's temporary names).
//! Ego4D's video uids (36-character UUIDs), EgoHOD's `{video_id}_{start}` uids and SFHand's clip uids
//! all pass.

use std::path::{Path, PathBuf};

/// The longest id accepted: a file name is at most 255 bytes, and `{id}.mp4` gets a temporary suffix
/// while it is written.
pub const MAX_ID_BYTES: usize = 200;

/// Why a string cannot be an id.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IdError {
    #[error("{kind} is empty")]
    Empty { kind: &'static str },
    #[error("{kind} `{shown}` is {len} bytes; at most {MAX_ID_BYTES} are accepted")]
    TooLong { kind: &'static str, shown: String, len: usize },
    #[error("{kind} `{shown}` holds {what}, so it could name a file outside its folder; ids are plain names")]
    NotAName { kind: &'static str, shown: String, what: &'static str },
    #[error("{kind} `{shown}` names {path}, which resolves to {real}, outside {dir}")]
    Escapes { kind: &'static str, shown: String, path: PathBuf, real: PathBuf, dir: PathBuf },
}

/// The id as an error shows it: control characters escaped, cut at 80 characters.
fn shown(id: &str) -> String {
    let s: String = id.chars().take(80).flat_map(char::escape_debug).collect();
    if id.chars().count() > 80 {
        s + "..."
    } else {
        s
    }
}

/// Refuses what cannot be a video id or a uid (`kind` names which, for the message).
pub fn check(kind: &'static str, id: &str) -> Result<(), IdError> {
    let bad = |what| Err(IdError::NotAName { kind, shown: shown(id), what });
    if id.is_empty() {
        return Err(IdError::Empty { kind });
    }
    if id.len() > MAX_ID_BYTES {
        return Err(IdError::TooLong { kind, shown: shown(id), len: id.len() });
    }
    if id.contains(['/', '\\']) {
        return bad("a path separator");
    }
    if id.contains('\0') {
        return bad("a NUL character");
    }
    if id.chars().any(char::is_control) {
        return bad("a control character");
    }
    if id.starts_with('.') {
        return bad("a leading `.`");
    }
    Ok(())
}

/// `{dir}/{id}{ext}`, refused when `id` is not an id, or when that path exists and resolves (through a
/// symlink) out of `dir`. Writes replace the name by a rename, which never follows a link; reads are
/// what the resolution check guards.
pub fn file_in(kind: &'static str, dir: &Path, id: &str, ext: &str) -> Result<PathBuf, IdError> {
    check(kind, id)?;
    let path = dir.join(format!("{id}{ext}"));
    if let Ok(real) = std::fs::canonicalize(&path) {
        let root = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
        if !real.starts_with(&root) {
            return Err(IdError::Escapes { kind, shown: shown(id), path, real, dir: root });
        }
    }
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn real_ids_pass_and_paths_do_not() {
        for ok in ["0a1b2c3d-4e5f-6789-abcd-ef0123456789", "v1_3.0", "bikes_6", "a b", "é", "x..y"] {
            assert_eq!(check("video id", ok), Ok(()), "{ok}");
        }
        for bad in ["", ".", "..", "../x", "a/b", "a\\b", "a\0b", "a\nb", ".hidden", "/etc/passwd"] {
            assert!(check("video id", bad).is_err(), "{bad:?}");
        }
        assert!(check("uid", &"x".repeat(MAX_ID_BYTES)).is_ok());
        let e = check("uid", &"x".repeat(MAX_ID_BYTES + 1)).unwrap_err();
        assert!(e.to_string().contains("201 bytes"), "{e}");
        assert!(check("uid", "a\nb").unwrap_err().to_string().contains("a\\nb"));
    }

    #[test]
    fn a_link_out_of_the_folder_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let inside = dir.path().join("in");
        std::fs::create_dir(&inside).unwrap();
        std::fs::write(dir.path().join("victim.mp4"), b"x").unwrap();
        std::os::unix::fs::symlink(dir.path().join("victim.mp4"), inside.join("v.mp4")).unwrap();
        std::fs::write(inside.join("w.mp4"), b"x").unwrap();
        assert!(matches!(file_in("video id", &inside, "v", ".mp4"), Err(IdError::Escapes { .. })));
        assert_eq!(file_in("video id", &inside, "w", ".mp4").unwrap(), inside.join("w.mp4"));
        assert_eq!(file_in("video id", &inside, "new", ".mp4").unwrap(), inside.join("new.mp4"));
        assert!(matches!(file_in("video id", &inside, "../victim", ".mp4"), Err(IdError::NotAName { .. })));
    }
}
