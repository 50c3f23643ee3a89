//! reconstruct: HaMeR on 256x256 hand crops, through a user-supplied ONNX export, batched across
//! frames and videos. Validates the export against the contract at start (names, float32, shapes;
//! `pred_keypoints_3d` optional), runs batches of `batch_size` crops, un-flips left hands (the network
//! saw them mirrored), and gives each hand MANO parameters, the weak-perspective `pred_cam` and, from
//! the export or from MANO forward kinematics, 21 3D joints (metres, OpenPose order, not translated).
//!
//! Contract: crops in, one [`Reconstruction`] per crop out, in order. Non-finite outputs are kept and
//! flagged here; the place stage drops and counts them, so they are never written.

pub mod batch;
pub mod cached;
pub mod crop;
pub mod lazy;
pub mod mano;
pub use cached::ReconCache;
pub use lazy::LazyReconstructor;

use crate::config::ReconstructConfig;
use crate::runtime::{check_contract, fixed_batch, output_f32, output_names, session_from_file, ModelError, TensorSpec};
use ort::session::Session;
use ort::value::TensorRef;
use std::path::Path;

pub const INPUT: &str = "img";
pub const KEYPOINTS_3D: &str = "pred_keypoints_3d";

/// One hand's HaMeR output, in the frame of the real (un-mirrored) hand.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Reconstruction {
    /// Row-major 3x3.
    pub global_orient: [f32; 9],
    /// 15 row-major 3x3 rotations.
    pub hand_pose: Vec<f32>,
    pub betas: [f32; 10],
    /// `[s, tx, ty]`, weak perspective in the crop, tx already un-flipped.
    pub pred_cam: [f32; 3],
    /// 21 joints (m, OpenPose order) relative to the MANO origin, when known.
    pub joints: Option<[[f32; 3]; 21]>,
}

impl Reconstruction {
    pub fn is_finite(&self) -> bool {
        self.global_orient.iter().chain(&self.hand_pose).chain(&self.betas).chain(&self.pred_cam).all(|v| v.is_finite())
            && self.joints.is_none_or(|j| j.iter().flatten().all(|v| v.is_finite()))
    }
}

/// `M R M` with `M = diag(-1, 1, 1)` on a row-major 3x3 (the mirror of a rotation).
pub fn mirror_rotation(r: &mut [f32]) {
    // (M R M)_ij = m_i m_j R_ij: negate entries where exactly one of i, j is 0.
    r[1] = -r[1];
    r[2] = -r[2];
    r[3] = -r[3];
    r[6] = -r[6];
}

/// Undoes the mirroring of a left hand's crop: `tx *= -1`, joints `x *= -1`, rotations `M R M`.
pub fn unflip(r: &mut Reconstruction) {
    r.pred_cam[1] = -r.pred_cam[1];
    mirror_rotation(&mut r.global_orient);
    for k in 0..15 {
        mirror_rotation(&mut r.hand_pose[k * 9..k * 9 + 9]);
    }
    if let Some(j) = r.joints.as_mut() {
        for p in j.iter_mut() {
            p[0] = -p[0];
        }
    }
}

/// The contract a HaMeR export must meet (B any size).
pub fn contract() -> (Vec<TensorSpec>, Vec<TensorSpec>) {
    (
        vec![TensorSpec { name: INPUT, shape: &[-1, 3, 256, 256] }],
        vec![
            TensorSpec { name: "global_orient", shape: &[-1, 1, 3, 3] },
            TensorSpec { name: "hand_pose", shape: &[-1, 15, 3, 3] },
            TensorSpec { name: "betas", shape: &[-1, 10] },
            TensorSpec { name: "pred_cam", shape: &[-1, 3] },
        ],
    )
}

/// A HaMeR export loaded and checked, plus the optional MANO model.
pub struct Reconstructor {
    session: Session,
    name: String,
    batch: usize,
    fixed: Option<usize>,
    has_joints: bool,
    mano: Option<mano::Mano>,
    /// The model's identity ([`crate::runtime::model_identity`]): its file's sha256, or, with external
    /// data files, the sha256 over its own and theirs.
    pub model_sha256: String,
    pub infer_seconds: f64,
}

impl Reconstructor {
    /// The reconstructor a config asks for (hamer mode only), refusing a broken export at start; its
    /// identity's hashes from `memo` where they are remembered.
    pub fn from_config(cfg: &crate::config::LoadedConfig, memo: &crate::runtime::ModelMemo) -> Result<Option<Self>, ModelError> {
        let r = &cfg.config.reconstruct;
        if r.effective_mode() != crate::config::ReconstructMode::Hamer {
            return Ok(None);
        }
        let model = cfg.resolve(r.model.as_ref().expect("validated: hamer mode has a model"));
        let mano = r.mano_model.as_ref().map(|m| cfg.resolve(m));
        Self::new_with(r, &model, mano.as_deref(), memo).map(Some)
    }

    pub fn new(cfg: &ReconstructConfig, model: &Path, mano_model: Option<&Path>) -> Result<Self, ModelError> {
        Self::new_with(cfg, model, mano_model, &crate::runtime::ModelMemo::none())
    }

    fn new_with(
        cfg: &ReconstructConfig,
        model: &Path,
        mano_model: Option<&Path>,
        memo: &crate::runtime::ModelMemo,
    ) -> Result<Self, ModelError> {
        // The graph and every external data file it names: new weights are a new model.
        let identity = crate::runtime::model_identity_with(model, memo)?;
        Self::open(cfg, model, mano_model, identity)
    }

    /// Loads and checks the export whose identity (its [`crate::runtime::model_identity`]) is known.
    pub fn open(cfg: &ReconstructConfig, model: &Path, mano_model: Option<&Path>, identity: String) -> Result<Self, ModelError> {
        crate::util::failpoint::hit(crate::util::failpoint::Point::ModelLoad);
        let name = model.display().to_string();
        let session = session_from_file(model, cfg.intra_threads(), cfg.execution_provider)?;
        let (ins, outs) = contract();
        check_contract(&name, &session, &ins, &outs)?;
        let has_joints = output_names(&session).iter().any(|n| n == KEYPOINTS_3D);
        if has_joints {
            check_contract(&name, &session, &[], &[TensorSpec { name: KEYPOINTS_3D, shape: &[-1, 21, 3] }])?;
        }
        let mano = match mano_model {
            Some(p) => Some(mano::Mano::load(p).map_err(|e| ModelError::load(p.display(), e))?),
            None => None,
        };
        let fixed = fixed_batch(&session, INPUT);
        Ok(Self {
            session,
            name,
            batch: fixed.unwrap_or(cfg.batch_size).max(1),
            fixed,
            has_joints,
            mano,
            model_sha256: identity,
            infer_seconds: 0.0,
        })
    }

    pub fn batch_size(&self) -> usize {
        self.batch
    }

    pub fn mano_sha256(&self) -> Option<&str> {
        self.mano.as_ref().map(|m| m.sha256.as_str())
    }

    /// ONNX Runtime alone: one `Session::run` on an already packed `rows x 3 x 256 x 256` input (for
    /// `egohafl bench infer`).
    pub fn run_packed(&mut self, input: &[f32], rows: usize) -> Result<(), ModelError> {
        let t = TensorRef::from_array_view(([rows, 3, crop::PATCH, crop::PATCH], input)).map_err(|e| ModelError::run(&self.name, e))?;
        let out = self.session.run(ort::inputs![INPUT => t]).map_err(|e| ModelError::run(&self.name, e))?;
        drop(out);
        Ok(())
    }

    /// The number of rows a batch of `n` crops is padded to (a model with a fixed batch). Other batches run
    /// at their own size: a unit's batches are the same in every build (see `pipeline::unit`), so padding
    /// would only cost.
    pub fn rows_for(&self, n: usize) -> usize {
        self.fixed.unwrap_or(n).max(n)
    }

    /// Runs one batch of at most `batch_size` crops (each 3x256x256, CHW) straight through ONNX Runtime.
    pub fn infer(&mut self, crops: &[&[f32]]) -> Result<RawBatch, ModelError> {
        let n = crops.len();
        let rows = self.rows_for(n);
        let plane = 3 * crop::PATCH * crop::PATCH;
        let mut input = vec![0f32; rows * plane];
        for (i, c) in crops.iter().enumerate() {
            input[i * plane..(i + 1) * plane].copy_from_slice(c);
        }
        let t0 = std::time::Instant::now();
        let name = self.name.clone();
        let t =
            TensorRef::from_array_view(([rows, 3, crop::PATCH, crop::PATCH], input.as_slice())).map_err(|e| ModelError::run(&name, e))?;
        let out = self.session.run(ort::inputs![INPUT => t]).map_err(|e| ModelError::run(&name, e))?;
        let take = |k: &str, per: usize| -> Result<Vec<f32>, ModelError> {
            let v = output_f32(&name, &out, k)?;
            if v.len() < n * per {
                return Err(ModelError::Output {
                    model: name.clone(),
                    message: format!("output `{k}` has {} values for {n} crops", v.len()),
                });
            }
            Ok(v[..n * per].to_vec())
        };
        let raw = RawBatch {
            n,
            global_orient: take("global_orient", 9)?,
            hand_pose: take("hand_pose", 135)?,
            betas: take("betas", 10)?,
            pred_cam: take("pred_cam", 3)?,
            joints: if self.has_joints { Some(take(KEYPOINTS_3D, 63)?) } else { None },
        };
        self.infer_seconds += t0.elapsed().as_secs_f64();
        Ok(raw)
    }

    /// Reconstructs every crop (`is_right` says whether it was mirrored), in batches.
    pub fn run(&mut self, crops: &[(&[f32], bool)]) -> Result<Vec<Reconstruction>, ModelError> {
        let mut out = Vec::with_capacity(crops.len());
        for chunk in crops.chunks(self.batch) {
            let views: Vec<&[f32]> = chunk.iter().map(|c| c.0).collect();
            let raw = self.infer(&views)?;
            for (i, (_, is_right)) in chunk.iter().enumerate() {
                let mut r = raw.get(i);
                if r.joints.is_none() {
                    if let Some(m) = &self.mano {
                        r.joints = Some(mano_joints(m, &r));
                    }
                }
                if !is_right {
                    unflip(&mut r);
                }
                out.push(r);
            }
        }
        Ok(out)
    }
}

/// 21 joints from MANO forward kinematics of a (still mirrored-frame) reconstruction.
fn mano_joints(m: &mano::Mano, r: &Reconstruction) -> [[f32; 3]; 21] {
    let mut rots = [[0f32; 9]; mano::NUM_JOINTS];
    rots[0] = r.global_orient;
    for k in 0..15 {
        rots[k + 1].copy_from_slice(&r.hand_pose[k * 9..k * 9 + 9]);
    }
    let o = m.forward(&r.betas, &rots);
    o.joints21.map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
}

/// One batch of raw outputs (flat, per crop).
pub struct RawBatch {
    pub n: usize,
    pub global_orient: Vec<f32>,
    pub hand_pose: Vec<f32>,
    pub betas: Vec<f32>,
    pub pred_cam: Vec<f32>,
    pub joints: Option<Vec<f32>>,
}

impl RawBatch {
    pub fn get(&self, i: usize) -> Reconstruction {
        let mut go = [0f32; 9];
        go.copy_from_slice(&self.global_orient[i * 9..i * 9 + 9]);
        let mut b = [0f32; 10];
        b.copy_from_slice(&self.betas[i * 10..i * 10 + 10]);
        let mut c = [0f32; 3];
        c.copy_from_slice(&self.pred_cam[i * 3..i * 3 + 3]);
        let joints = self.joints.as_ref().map(|j| {
            let mut o = [[0f32; 3]; 21];
            for (k, p) in o.iter_mut().enumerate() {
                *p = [j[i * 63 + k * 3], j[i * 63 + k * 3 + 1], j[i * 63 + k * 3 + 2]];
            }
            o
        });
        Reconstruction { global_orient: go, hand_pose: self.hand_pose[i * 135..i * 135 + 135].to_vec(), betas: b, pred_cam: c, joints }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rz(a: f32) -> [f32; 9] {
        [a.cos(), -a.sin(), 0.0, a.sin(), a.cos(), 0.0, 0.0, 0.0, 1.0]
    }

    #[test]
    fn mirroring_a_z_rotation_reverses_it() {
        let mut r = rz(0.3);
        mirror_rotation(&mut r);
        let want = rz(-0.3);
        for (a, b) in r.iter().zip(want.iter()) {
            assert!((a - b).abs() < 1e-7);
        }
    }

    #[test]
    fn unflip_round_trips() {
        let mut r = Reconstruction {
            global_orient: rz(0.7),
            hand_pose: (0..135).map(|i| i as f32 * 0.01).collect(),
            betas: [0.1; 10],
            pred_cam: [9.0, 0.2, -0.1],
            joints: Some([[0.01, 0.02, 0.03]; 21]),
        };
        let orig = r.clone();
        unflip(&mut r);
        assert_eq!(r.pred_cam[1], -0.2);
        assert_eq!(r.joints.unwrap()[0][0], -0.01);
        assert_ne!(r.global_orient, orig.global_orient);
        unflip(&mut r);
        assert_eq!(r, orig);
    }
}
