//! pool: a pool of hand detectors shared by the worker threads: an ONNX session runs on one thread at a
//! time, so each worker takes a detector, uses it for one video and gives it back. Model calls are
//! summed over the pool for the closing summary.

use super::{DetectCounts, HandDetector, ModelFiles};
use crate::runtime::ModelError;
use std::sync::Mutex;

/// Detectors for the workers, created on demand, reused across videos.
pub struct DetectorPool {
    files: ModelFiles,
    cfg: crate::config::DetectConfig,
    free: Mutex<Vec<HandDetector>>,
    counts: Mutex<DetectCounts>,
}

impl DetectorPool {
    /// Loads the models once up front, so a broken model is refused before any work.
    pub fn new(files: ModelFiles, cfg: &crate::config::DetectConfig) -> Result<Self, ModelError> {
        let first = HandDetector::new(&files, cfg)?;
        Ok(Self { files, cfg: cfg.clone(), free: Mutex::new(vec![first]), counts: Mutex::new(DetectCounts::default()) })
    }

    /// A pool that loads a detector only when one is first used: for `write`, which uses none.
    pub fn lazy(files: ModelFiles, cfg: &crate::config::DetectConfig) -> Self {
        Self { files, cfg: cfg.clone(), free: Mutex::new(Vec::new()), counts: Mutex::new(DetectCounts::default()) }
    }

    pub fn with<T>(&self, f: impl FnOnce(&mut HandDetector) -> T) -> Result<T, ModelError> {
        let taken = self.free.lock().expect("detector pool lock").pop();
        let mut det = match taken {
            Some(d) => d,
            None => HandDetector::new(&self.files, &self.cfg)?,
        };
        let before = det.counts;
        let out = f(&mut det);
        {
            self.counts.lock().expect("counts lock").add(&det.counts.since(&before));
        }
        self.free.lock().expect("detector pool lock").push(det);
        Ok(out)
    }

    pub fn counts(&self) -> DetectCounts {
        *self.counts.lock().expect("counts lock")
    }
}
