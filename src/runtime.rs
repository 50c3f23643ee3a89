//! ONNX Runtime, through `ort` with the library loaded at run time: one environment per process,
//! sessions made from files or bytes, and a check of a model's tensors against the contract a stage
//! expects (names, element types, shapes), refusing a mismatch with a message naming the tensor.
//!
//! The library is `libonnxruntime.so` 1.31 from `ORT_DYLIB_PATH` (set by `.cargo/config.toml` to the
//! copy `.ci/setup.sh` takes out of the PyPI wheel), else `libonnxruntime.so*` beside the executable.

use crate::config::ExecutionProvider;
use crate::util::fileid::Stamp;
use ort::session::Session;
use ort::value::TensorElementType;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

pub const ORT_LIBRARY_VERSION: &str = "1.31.1";

/// How a tensor's external data file is named in an ONNX file: a `StringStringEntryProto` whose key
/// (field 1, 8 bytes) is `location`, followed by its value (field 2).
const LOCATION_ENTRY: &[u8] = b"\x0a\x08location\x12";
/// The longest external data file name looked for (a name must fit in the scan's carry-over).
const MAX_LOCATION_BYTES: usize = 4096;

/// A model's identity: the sha256 of its file and, when its graph keeps weights in external data files
/// (`hamer.onnx.data`, as `torch.onnx.export` writes a model over 2 GB), of each of those too, so that new
/// weights beside an unchanged graph are a new model. Every file is hashed streamed, once. A model
/// without external data keeps the plain sha256 of its file.
pub fn model_identity(path: &Path) -> Result<String, ModelError> {
    model_identity_with(path, &ModelMemo::none())
}

/// [`model_identity`], each file's hash taken from `memo` where its stat data are the ones it was
/// hashed with.
pub fn model_identity_with(path: &Path, memo: &ModelMemo) -> Result<String, ModelError> {
    use sha2::{Digest, Sha256};
    let (sha, names) = memo.file_hash(path).map_err(|e| ModelError::load(path.display(), e))?;
    if names.is_empty() {
        return Ok(sha);
    }
    let dir = crate::util::atomic::parent_dir(path);
    let mut id = Sha256::new();
    id.update(format!("onnx:{sha}\n"));
    for name in names {
        let p = dir.join(&name);
        let (s, _) = memo.file_hash(&p).map_err(|e| ModelError::ExternalData {
            model: path.display().to_string(),
            file: p.clone(),
            source: Arc::new(e),
        })?;
        id.update(format!("{name}:{s}\n"));
    }
    Ok(hex::encode(id.finalize()))
}

/// Bytes of model files hashed by this process (what a remembered identity saves; `status --json`
/// reports it).
static MODEL_BYTES_HASHED: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

pub fn model_bytes_hashed() -> u64 {
    MODEL_BYTES_HASHED.load(std::sync::atomic::Ordering::Relaxed)
}

/// One file's remembered hash.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct Remembered {
    stamp: Stamp,
    sha256: String,
    /// The external data files a graph names.
    names: std::collections::BTreeSet<String>,
}

/// Model files' hashes remembered by their stat data (`models.json` in the work directory), so that
/// `status`, `gc`, `write` and the annotate tasks of a cluster do not read a 2.7-GB export each: a file
/// is hashed again only when its size, mtime, ctime, inode or device changed, or with `verify`. Reading
/// commands use it as it is; the commands that hold the work directory's lock [`ModelMemo::save`] it.
pub struct ModelMemo {
    path: Option<PathBuf>,
    verify: bool,
    files: std::sync::Mutex<std::collections::BTreeMap<PathBuf, Remembered>>,
}

/// The largest `models.json` read (a few hundred bytes a file).
const MEMO_MAX_BYTES: u64 = 1 << 20;

impl ModelMemo {
    /// No memo: every file is hashed.
    pub fn none() -> Self {
        Self { path: None, verify: true, files: Default::default() }
    }

    /// The memo at `path` (absent or unreadable: empty); with `verify`, every file is hashed again.
    pub fn open(path: &Path, verify: bool) -> Self {
        let files =
            crate::util::fs::read_bounded(path, MEMO_MAX_BYTES).ok().and_then(|b| serde_json::from_slice(&b).ok()).unwrap_or_default();
        Self { path: Some(path.to_path_buf()), verify, files: std::sync::Mutex::new(files) }
    }

    /// The memo's file (`None`: no memo).
    pub fn path(&self) -> Option<&Path> {
        self.path.as_deref()
    }

    /// A file's sha256 and the external data names it holds: remembered, or hashed (and remembered).
    fn file_hash(&self, path: &Path) -> std::io::Result<(String, std::collections::BTreeSet<String>)> {
        let key = std::fs::canonicalize(path)?;
        let stamp = Stamp::of(&key)?;
        if !self.verify {
            if let Some(r) = self.files.lock().expect("memo lock").get(&key).filter(|r| r.stamp == stamp) {
                return Ok((r.sha256.clone(), r.names.clone()));
            }
        }
        let (sha256, names) = hash_and_scan(&key)?;
        MODEL_BYTES_HASHED.fetch_add(stamp.size, std::sync::atomic::Ordering::Relaxed);
        // Remembered only if the file did not change while it was read.
        if Stamp::of(&key)? == stamp {
            self.files.lock().expect("memo lock").insert(key, Remembered { stamp, sha256: sha256.clone(), names: names.clone() });
        }
        Ok((sha256, names))
    }

    /// Writes the memo back (atomically), keeping only files that still exist.
    pub fn save(&self) -> std::io::Result<()> {
        let Some(path) = &self.path else { return Ok(()) };
        let mut files = self.files.lock().expect("memo lock").clone();
        files.retain(|p, _| p.is_file());
        let bytes = serde_json::to_vec_pretty(&files).expect("a memo serialises");
        if crate::util::fs::read_bounded(path, MEMO_MAX_BYTES).ok().as_deref() == Some(&bytes[..]) {
            return Ok(());
        }
        crate::util::atomic::write_file(path, &bytes)
    }
}

/// The memo's file in a work directory.
pub const MODEL_MEMO: &str = "models.json";

/// The sha256 of a file and the external data file names it holds, in one streamed read.
fn hash_and_scan(path: &Path) -> std::io::Result<(String, std::collections::BTreeSet<String>)> {
    use sha2::{Digest, Sha256};
    use std::io::Read;
    let mut f = std::fs::File::open(path)?;
    let (mut h, mut names) = (Sha256::new(), std::collections::BTreeSet::new());
    let mut buf = vec![0u8; 1 << 20];
    let mut window: Vec<u8> = Vec::new();
    loop {
        let n = f.read(&mut buf)?;
        h.update(&buf[..n]);
        window.extend_from_slice(&buf[..n]);
        let mut at = 0;
        while let Some(i) = window[at..].windows(LOCATION_ENTRY.len()).position(|w| w == LOCATION_ENTRY) {
            let start = at + i + LOCATION_ENTRY.len();
            // A one- or two-byte varint length (names up to 16383 bytes).
            let (len, skip) = match window.get(start..start + 2) {
                Some([a, _]) if a & 0x80 == 0 => (*a as usize, 1),
                Some([a, b]) => ((a & 0x7f) as usize | ((*b as usize) << 7), 2),
                _ => break,
            };
            if window.len() < start + skip + len && n > 0 {
                break; // the name continues in the next chunk
            }
            if let Some(name) = window.get(start + skip..start + skip + len).and_then(|b| std::str::from_utf8(b).ok()) {
                names.insert(name.to_owned());
            }
            at = start;
        }
        if n == 0 {
            break;
        }
        let keep = window.len().min(MAX_LOCATION_BYTES + LOCATION_ENTRY.len() + 2);
        window.drain(..window.len() - keep);
    }
    Ok((hex::encode(h.finalize()), names))
}

/// The error a lower layer (ONNX Runtime, the file system, the MANO reader) gave, kept whole. Shared
/// because a `ModelError` is cloned out of the process's one environment.
pub type Cause = Arc<dyn std::error::Error + Send + Sync>;

#[derive(Debug, Clone, thiserror::Error)]
pub enum ModelError {
    #[error("ONNX Runtime library not found: {message}. Run `bash .ci/setup.sh` (it places libonnxruntime.so.{ORT_LIBRARY_VERSION} in .cache/onnxruntime/) or set ORT_DYLIB_PATH to that file")]
    Library { message: String },
    #[error("cannot start the ONNX Runtime library {path} (run `bash .ci/setup.sh`, which places libonnxruntime.so.{ORT_LIBRARY_VERSION} in .cache/onnxruntime/, or set ORT_DYLIB_PATH to that file)")]
    Init { path: PathBuf, source: Cause },
    #[error("cannot load model {model}")]
    Load { model: String, source: Cause },
    /// A model egohafl refuses before ONNX Runtime sees it (no such file, say).
    #[error("cannot load model {model}: {message}")]
    Refused { model: String, message: String },
    #[error("cannot load model {model}: its external data file {file} cannot be read (keep it beside the model, as the export wrote it)")]
    ExternalData { model: String, file: PathBuf, source: Cause },
    #[error("cannot load model {model}: the CUDA execution provider is not available (use an ONNX Runtime GPU build, ORT_DYLIB_PATH, or execution_provider = \"cpu\")")]
    Cuda { model: String, source: Cause },
    #[error("model {model} does not match the contract: tensor `{tensor}` {message}")]
    Contract { model: String, tensor: String, message: String },
    #[error("model {model} failed to run")]
    Run { model: String, source: Cause },
    /// A run whose outputs are not what the contract promised (too few values, a missing output).
    #[error("model {model} failed to run: {message}")]
    Output { model: String, message: String },
}

impl ModelError {
    /// Loading `model` failed in a lower layer.
    pub fn load(model: impl std::fmt::Display, source: impl std::error::Error + Send + Sync + 'static) -> Self {
        ModelError::Load { model: model.to_string(), source: Arc::new(source) }
    }

    /// Running `model` failed in ONNX Runtime.
    pub fn run(model: impl std::fmt::Display, source: impl std::error::Error + Send + Sync + 'static) -> Self {
        ModelError::Run { model: model.to_string(), source: Arc::new(source) }
    }
}

static ENV: OnceLock<Result<ort::environment::Environment, ModelError>> = OnceLock::new();

fn library_path() -> Result<PathBuf, ModelError> {
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH") {
        let p = PathBuf::from(p);
        return if p.is_file() {
            Ok(p)
        } else {
            Err(ModelError::Library { message: format!("ORT_DYLIB_PATH={} is not a file", p.display()) })
        };
    }
    let exe_dir = std::env::current_exe().ok().and_then(|e| e.parent().map(Path::to_path_buf));
    if let Some(dir) = exe_dir {
        for name in [format!("libonnxruntime.so.{ORT_LIBRARY_VERSION}"), "libonnxruntime.so".into()] {
            if dir.join(&name).is_file() {
                return Ok(dir.join(name));
            }
        }
    }
    Err(ModelError::Library { message: "ORT_DYLIB_PATH is not set and no libonnxruntime.so is beside the executable".into() })
}

/// The process's one ONNX Runtime environment, created on first use, with telemetry off (with it on,
/// ONNX Runtime keeps a device id and an event store under `$HOME/.cache/Microsoft/`, outside the output
/// and the inputs).
pub fn environment() -> Result<&'static ort::environment::Environment, ModelError> {
    ENV.get_or_init(|| {
        let path = library_path()?;
        let init = |source: Cause| ModelError::Init { path: path.clone(), source };
        ort::init_from(&path)
            .map_err(|e| init(Arc::new(e)))?
            .with_name("egohafl")
            .with_telemetry(false)
            .build()
            .map_err(|e| init(Arc::new(e)))
    })
    .as_ref()
    .map_err(Clone::clone)
}

/// Turns an ONNX Runtime error of any recover type (a builder's errors carry the builder) into a
/// [`ModelError::Load`] of `model`.
fn load_err<E: Into<ort::Error>>(model: &str) -> impl Fn(E) -> ModelError + '_ {
    move |e| ModelError::load(model, e.into())
}

/// Session options shared by every model: one intra-op thread (parallelism comes from running
/// videos side by side, and keeps results independent of the thread count), full graph optimisation.
fn builder(model: &str, intra_threads: usize, ep: ExecutionProvider) -> Result<ort::session::builder::SessionBuilder, ModelError> {
    let env = environment()?;
    let b = Session::builder(env)
        .map_err(load_err(model))?
        .with_intra_threads(intra_threads.max(1))
        .map_err(load_err(model))?
        .with_inter_threads(1)
        .map_err(load_err(model))?
        // Idle pool threads sleep instead of spinning: the reconstructor's pool shares the cores with
        // the annotate workers, whose time a spinning pool would take.
        .with_intra_op_spinning(false)
        .map_err(load_err(model))?;
    match ep {
        ExecutionProvider::Cpu => Ok(b),
        ExecutionProvider::Cuda => b
            .with_execution_providers([ort::ep::CUDA::default().build().error_on_failure()])
            .map_err(|e| ModelError::Cuda { model: model.to_owned(), source: Arc::new(ort::Error::<()>::from(e)) }),
    }
}

pub fn session_from_bytes(model: &str, bytes: &[u8], intra_threads: usize) -> Result<Session, ModelError> {
    builder(model, intra_threads, ExecutionProvider::Cpu)?.commit_from_memory(bytes).map_err(|e| ModelError::load(model, e))
}

pub fn session_from_file(path: &Path, intra_threads: usize, ep: ExecutionProvider) -> Result<Session, ModelError> {
    let model = path.display().to_string();
    if !path.is_file() {
        return Err(ModelError::Refused { model, message: "no such file".into() });
    }
    builder(&model, intra_threads, ep)?.commit_from_file(path).map_err(|e| ModelError::load(model, e))
}

/// One tensor of a model contract. `shape` uses -1 for "any size" (dynamic batch, say).
#[derive(Debug, Clone)]
pub struct TensorSpec {
    pub name: &'static str,
    pub shape: &'static [i64],
}

/// The names of a session's outputs.
pub fn output_names(session: &Session) -> Vec<String> {
    session.outputs().iter().map(|o| o.name().to_owned()).collect()
}

/// The fixed size of a tensor's first dimension, if the model fixes it.
pub fn fixed_batch(session: &Session, input: &str) -> Option<usize> {
    let o = session.inputs().iter().find(|o| o.name() == input)?;
    let d = *o.dtype().tensor_shape()?.first()?;
    (d > 0).then_some(d as usize)
}

/// Checks a session's float32 inputs and outputs against the contract.
pub fn check_contract(model: &str, session: &Session, inputs: &[TensorSpec], outputs: &[TensorSpec]) -> Result<(), ModelError> {
    let side = |kind: &str, have: &[ort::value::Outlet], want: &[TensorSpec]| -> Result<(), ModelError> {
        for spec in want {
            let bad = |message: String| ModelError::Contract { model: model.to_owned(), tensor: spec.name.to_owned(), message };
            let Some(o) = have.iter().find(|o| o.name() == spec.name) else {
                let names: Vec<_> = have.iter().map(|o| o.name().to_owned()).collect();
                return Err(bad(format!("is missing from the {kind}s (the model has: {})", names.join(", "))));
            };
            let ty = o.dtype().tensor_type();
            if ty != Some(TensorElementType::Float32) {
                return Err(bad(format!("is {ty:?}, expected float32")));
            }
            let shape: Vec<i64> = o.dtype().tensor_shape().map(|s| s.to_vec()).unwrap_or_default();
            let fits = shape.len() == spec.shape.len() && shape.iter().zip(spec.shape).all(|(h, w)| *w == -1 || *h == -1 || h == w);
            if !fits {
                return Err(bad(format!("has shape {shape:?}, expected {:?} (-1: any)", spec.shape)));
            }
        }
        Ok(())
    };
    side("input", session.inputs(), inputs)?;
    side("output", session.outputs(), outputs)
}

/// Reads a float32 output by name as a flat slice.
pub fn output_f32<'a>(model: &str, outputs: &'a ort::session::SessionOutputs<'_>, name: &str) -> Result<&'a [f32], ModelError> {
    let v = outputs.get(name).ok_or_else(|| ModelError::Output { model: model.to_owned(), message: format!("no output `{name}`") })?;
    v.try_extract_tensor::<f32>().map(|(_, d)| d).map_err(|e| ModelError::run(model, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(name: &str) -> Vec<u8> {
        let mut v = LOCATION_ENTRY.to_vec();
        v.push(name.len() as u8);
        v.extend_from_slice(name.as_bytes());
        v
    }

    #[test]
    fn external_data_files_are_part_of_the_identity() {
        let dir = tempfile::tempdir().unwrap();
        let model = dir.path().join("m.onnx");
        // A graph naming `m.onnx.data` twice (two tensors), with the name split across the 1 MiB read.
        let mut bytes = vec![7u8; (1 << 20) - 12];
        bytes.extend(entry("m.onnx.data"));
        bytes.extend([1u8; 100]);
        bytes.extend(entry("m.onnx.data"));
        std::fs::write(&model, &bytes).unwrap();
        std::fs::write(dir.path().join("m.onnx.data"), b"weights one").unwrap();
        let (_, names) = hash_and_scan(&model).unwrap();
        assert_eq!(names.into_iter().collect::<Vec<_>>(), vec!["m.onnx.data"]);
        let a = model_identity(&model).unwrap();
        std::fs::write(dir.path().join("m.onnx.data"), b"weights two").unwrap();
        let b = model_identity(&model).unwrap();
        assert_ne!(a, b, "new weights beside the same graph are a new model");
        std::fs::remove_file(dir.path().join("m.onnx.data")).unwrap();
        let e = model_identity(&model).unwrap_err().to_string();
        assert!(e.contains("external data file") && e.contains("m.onnx.data"), "{e}");
        // Remembered by stat data: a second identity reads no byte; a write (ctime) hashes again.
        let memo_path = dir.path().join("models.json");
        let memo = ModelMemo::open(&memo_path, false);
        std::fs::write(dir.path().join("m.onnx.data"), b"weights one").unwrap();
        let before = model_bytes_hashed();
        assert_eq!(model_identity_with(&model, &memo).unwrap(), a);
        let once = model_bytes_hashed() - before;
        assert!(once >= bytes.len() as u64, "hashed the first time");
        memo.save().unwrap();
        let memo = ModelMemo::open(&memo_path, false);
        let before = model_bytes_hashed();
        assert_eq!(model_identity_with(&model, &memo).unwrap(), a);
        assert_eq!(model_bytes_hashed() - before, 0, "a remembered model reads nothing");
        std::fs::write(dir.path().join("m.onnx.data"), b"weights two").unwrap();
        assert_eq!(model_identity_with(&model, &memo).unwrap(), b, "new weights of the same size are noticed");
        let verify = ModelMemo::open(&memo_path, true);
        let before = model_bytes_hashed();
        model_identity_with(&model, &verify).unwrap();
        assert!(model_bytes_hashed() - before >= bytes.len() as u64, "verify hashes again");
        // Without external data: the file's plain sha256.
        let plain = dir.path().join("p.onnx");
        std::fs::write(&plain, b"graph").unwrap();
        assert_eq!(model_identity(&plain).unwrap(), crate::util::hash::sha256_hex(b"graph"));
    }
}
