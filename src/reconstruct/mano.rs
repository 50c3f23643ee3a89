//! MANO forward kinematics in Rust (nalgebra), for HaMeR exports that do not fold MANO in: from shape
//! `betas` and the 16 joint rotations (global orient + 15 hand joints, as rotation matrices) to the 778
//! vertices and 21 joints in OpenPose order (16 MANO joints + fingertip vertices 744, 320, 443, 554, 671).
//! Same maths as `smplx`'s MANO layer with `pose2rot=False`: shape blend, joint regression, pose blend
//! (`R - I` features), rigid chain along `kintree_table`, linear blend skinning.
//!
//! The model is an `.npz` the user converts once from `MANO_RIGHT.pkl` (docs/models.md): `v_template
//! (778,3)`, `shapedirs (778,3,10)`, `posedirs (778,3,135)`, `J_regressor (16,778)` (dense),
//! `weights (778,16)`, `kintree_table (2,16)`.

use crate::inputs::npy::read_npz;
use nalgebra::{Matrix3, Matrix4, Vector3};
use std::path::Path;

pub const NUM_VERTS: usize = 778;
pub const NUM_JOINTS: usize = 16;
pub const NUM_BETAS: usize = 10;
/// Fingertip vertices (thumb, index, middle, ring, little), as in smplx's `vertex_ids['mano']`.
pub const TIP_VERTICES: [usize; 5] = [744, 320, 443, 554, 671];
/// MANO joints + tips (0..21) to OpenPose order.
pub const MANO_TO_OPENPOSE: [usize; 21] = [0, 13, 14, 15, 16, 1, 2, 3, 17, 4, 5, 6, 18, 10, 11, 12, 19, 7, 8, 9, 20];

#[derive(Debug, thiserror::Error)]
pub enum ManoError {
    #[error("cannot read MANO model {path}")]
    Read { path: String, source: std::io::Error },
    #[error("cannot read MANO model {path}")]
    Npz { path: String, source: crate::inputs::npy::NpzError },
    #[error("MANO model {path}: array `{array}` {message} (see docs/models.md for the conversion)")]
    Array { path: String, array: &'static str, message: String },
}

#[derive(Debug, Clone)]
pub struct Mano {
    v_template: Vec<f64>,
    shapedirs: Vec<f64>,
    posedirs: Vec<f64>,
    j_regressor: Vec<f64>,
    weights: Vec<f64>,
    parents: [Option<usize>; NUM_JOINTS],
    pub sha256: String,
}

/// What forward kinematics gives.
#[derive(Debug, Clone)]
pub struct ManoOutput {
    pub vertices: Vec<[f64; 3]>,
    /// The 16 MANO joints.
    pub joints16: Vec<[f64; 3]>,
    /// 21 joints in OpenPose order.
    pub joints21: [[f64; 3]; 21],
}

impl Mano {
    pub fn load(path: &Path) -> Result<Self, ManoError> {
        let p = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| ManoError::Read { path: p.clone(), source })?;
        let sha256 = crate::util::hash::sha256_hex(&bytes);
        let arrays = read_npz(&bytes).map_err(|source| ManoError::Npz { path: p.clone(), source })?;
        let get = |name: &'static str, shape: &[usize]| -> Result<Vec<f64>, ManoError> {
            let a = arrays.get(name).ok_or_else(|| ManoError::Array { path: p.clone(), array: name, message: "is missing".into() })?;
            if a.shape != shape {
                return Err(ManoError::Array {
                    path: p.clone(),
                    array: name,
                    message: format!("has shape {:?}, expected {shape:?}", a.shape),
                });
            }
            Ok(a.data.clone())
        };
        let v_template = get("v_template", &[NUM_VERTS, 3])?;
        let shapedirs = get("shapedirs", &[NUM_VERTS, 3, NUM_BETAS])?;
        let posedirs = get("posedirs", &[NUM_VERTS, 3, (NUM_JOINTS - 1) * 9])?;
        let j_regressor = get("J_regressor", &[NUM_JOINTS, NUM_VERTS])?;
        let weights = get("weights", &[NUM_VERTS, NUM_JOINTS])?;
        let kin = get("kintree_table", &[2, NUM_JOINTS])?;
        let mut parents = [None; NUM_JOINTS];
        for (j, par) in parents.iter_mut().enumerate().skip(1) {
            let v = kin[j];
            if !(0.0..j as f64).contains(&v) {
                return Err(ManoError::Array {
                    path: p,
                    array: "kintree_table",
                    message: format!("gives joint {j} the parent {v}; parents must precede their children"),
                });
            }
            *par = Some(v as usize);
        }
        Ok(Self { v_template, shapedirs, posedirs, j_regressor, weights, parents, sha256 })
    }

    /// Forward kinematics. `rots[0]` is the global orientation, `rots[1..16]` the hand joints; each a
    /// row-major 3x3 rotation matrix.
    pub fn forward(&self, betas: &[f32], rots: &[[f32; 9]; NUM_JOINTS]) -> ManoOutput {
        let b: Vec<f64> = betas.iter().map(|&x| x as f64).collect();
        let r: Vec<Vec<f64>> = rots.iter().map(|m| m.iter().map(|&x| x as f64).collect()).collect();
        self.forward_f64(&b, &r)
    }

    /// [`Mano::forward`] in double precision: `rots` holds 16 row-major 3x3 matrices of 9 values.
    pub fn forward_f64(&self, betas: &[f64], rots: &[Vec<f64>]) -> ManoOutput {
        let r: Vec<Matrix3<f64>> = (0..NUM_JOINTS)
            .map(|j| rots.get(j).filter(|m| m.len() == 9).map_or_else(Matrix3::identity, |m| Matrix3::from_row_slice(m)))
            .collect();
        let v_shaped = self.shaped(betas);
        let joints = self.rest_joints(&v_shaped);
        let v_posed = self.posed(v_shaped, &r);
        let (posed, rel) = self.chain(&joints, &r);
        let vertices = self.skin(&v_posed, &rel);
        let mut all: Vec<[f64; 3]> = posed.iter().map(|p| [p.x, p.y, p.z]).collect();
        all.extend(TIP_VERTICES.iter().map(|&i| vertices[i]));
        let mut joints21 = [[0.0; 3]; 21];
        for (o, &i) in joints21.iter_mut().zip(MANO_TO_OPENPOSE.iter()) {
            *o = all[i];
        }
        ManoOutput { vertices, joints16: all[..NUM_JOINTS].to_vec(), joints21 }
    }

    /// The template with the shape blend shapes of `betas` added (flat x, y, z per vertex).
    fn shaped(&self, betas: &[f64]) -> Vec<f64> {
        let nb = betas.len().min(NUM_BETAS);
        let mut v_shaped = self.v_template.clone();
        for v in 0..NUM_VERTS {
            for c in 0..3 {
                let base = (v * 3 + c) * NUM_BETAS;
                v_shaped[v * 3 + c] += (0..nb).map(|k| self.shapedirs[base + k] * betas[k]).sum::<f64>();
            }
        }
        v_shaped
    }

    /// The 16 joints of the shaped hand at rest, from the joint regressor.
    fn rest_joints(&self, v_shaped: &[f64]) -> Vec<Vector3<f64>> {
        let mut joints = vec![Vector3::zeros(); NUM_JOINTS];
        for (j, jt) in joints.iter_mut().enumerate() {
            for v in 0..NUM_VERTS {
                let w = self.j_regressor[j * NUM_VERTS + v];
                if w != 0.0 {
                    *jt += Vector3::new(v_shaped[v * 3], v_shaped[v * 3 + 1], v_shaped[v * 3 + 2]) * w;
                }
            }
        }
        joints
    }

    /// The shaped vertices with the pose blend shapes of the 15 hand rotations added.
    fn posed(&self, mut v: Vec<f64>, r: &[Matrix3<f64>]) -> Vec<f64> {
        let mut feat = [0.0; (NUM_JOINTS - 1) * 9];
        for j in 1..NUM_JOINTS {
            let d = r[j] - Matrix3::identity();
            for a in 0..3 {
                for b in 0..3 {
                    feat[(j - 1) * 9 + a * 3 + b] = d[(a, b)];
                }
            }
        }
        let np = feat.len();
        for (i, vp) in v.iter_mut().enumerate() {
            let row = &self.posedirs[i * np..(i + 1) * np];
            *vp += row.iter().zip(feat.iter()).map(|(a, b)| a * b).sum::<f64>();
        }
        v
    }

    /// The rigid kinematic chain: each joint's posed position, and the transform that takes a rest-pose
    /// point near that joint to its posed place.
    fn chain(&self, joints: &[Vector3<f64>], r: &[Matrix3<f64>]) -> (Vec<Vector3<f64>>, Vec<Matrix4<f64>>) {
        let mut chain: Vec<Matrix4<f64>> = Vec::with_capacity(NUM_JOINTS);
        for j in 0..NUM_JOINTS {
            let rel = match self.parents[j] {
                Some(p) => joints[j] - joints[p],
                None => joints[j],
            };
            let mut t = Matrix4::identity();
            t.fixed_view_mut::<3, 3>(0, 0).copy_from(&r[j]);
            t.fixed_view_mut::<3, 1>(0, 3).copy_from(&rel);
            chain.push(match self.parents[j] {
                Some(p) => chain[p] * t,
                None => t,
            });
        }
        let posed = chain.iter().map(|t| t.fixed_view::<3, 1>(0, 3).into_owned()).collect();
        let rel = chain
            .iter()
            .zip(joints)
            .map(|(t, j)| {
                let mut a = *t;
                let shift = t.fixed_view::<3, 3>(0, 0) * j;
                let col = t.fixed_view::<3, 1>(0, 3) - shift;
                a.fixed_view_mut::<3, 1>(0, 3).copy_from(&col);
                a
            })
            .collect();
        (posed, rel)
    }

    /// Linear blend skinning of the posed vertices by the chain's transforms.
    fn skin(&self, v_posed: &[f64], rel: &[Matrix4<f64>]) -> Vec<[f64; 3]> {
        let mut vertices = Vec::with_capacity(NUM_VERTS);
        for v in 0..NUM_VERTS {
            let mut t = Matrix4::zeros();
            for (j, a) in rel.iter().enumerate() {
                let w = self.weights[v * NUM_JOINTS + j];
                if w != 0.0 {
                    t += a * w;
                }
            }
            let p = Vector3::new(v_posed[v * 3], v_posed[v * 3 + 1], v_posed[v * 3 + 2]);
            let q = t.fixed_view::<3, 3>(0, 0) * p + t.fixed_view::<3, 1>(0, 3);
            vertices.push([q.x, q.y, q.z]);
        }
        vertices
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn openpose_map_is_a_permutation() {
        let mut s = MANO_TO_OPENPOSE.to_vec();
        s.sort();
        assert_eq!(s, (0..21).collect::<Vec<_>>());
    }
}
