//! key: what a cache key is made of ([`KeyParts`], by name, so a changed key can say what changed).
//! A video file's identity (its size, modification time and sampled ranges), the part every key of a
//! video starts from, is [`crate::util::fileid`]'s ([`video_identity`], re-exported here), read once
//! per file version by the plan.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;

pub use crate::util::fileid::{same_content, video_identity};

/// What a key is made of, by name (so a changed key can be explained).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct KeyParts(pub BTreeMap<String, String>);

impl KeyParts {
    pub fn with(mut self, name: &str, value: impl Into<String>) -> Self {
        self.0.insert(name.to_owned(), value.into());
        self
    }

    pub fn key(&self) -> String {
        hex::encode(Sha256::digest(serde_json::to_vec(&self.0).expect("strings serialise")))
    }

    /// The parts without those named (to compare keys of different units of one video).
    pub fn without(&self, names: &[&str]) -> Self {
        Self(self.0.iter().filter(|(k, _)| !names.contains(&k.as_str())).map(|(k, v)| (k.clone(), v.clone())).collect())
    }

    /// The names of the parts that differ from `old`.
    pub fn changed_from(&self, old: &KeyParts) -> Vec<String> {
        let mut names: Vec<String> = self.0.keys().chain(old.0.keys()).cloned().collect();
        names.sort();
        names.dedup();
        names.into_iter().filter(|n| self.0.get(n) != old.0.get(n)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_change_with_their_parts_and_say_which() {
        let a = KeyParts::default().with("video", "v1").with("model", "m1");
        let b = a.clone().with("model", "m2");
        assert_ne!(a.key(), b.key());
        assert_eq!(a.key(), a.clone().key());
        assert_eq!(b.changed_from(&a), vec!["model".to_string()]);
    }
}
