//! The reconstruct and place stages: HaMeR's crop against OpenCV and scikit-image run as HaMeR runs them, the
//! contract check refusing broken exports by tensor name, NaN outputs counted and never written, and the
//! sample built with the small HaMeR-shaped model filling every annotation column.

use crate::common::{egohafl, python, root, text};
use egohafl::inputs::npy::to_npy_f64;
use egohafl::reconstruct::crop::{hamer_crop_with, CropKernel};
use std::path::Path;

/// One RGB frame of a video at `t` seconds, decoded by the ffmpeg CLI.
fn frame_at(video: &Path, t: f64) -> image::RgbImage {
    let o = std::process::Command::new("ffmpeg")
        .args([
            "-v",
            "error",
            "-ss",
            &t.to_string(),
            "-i",
            video.to_str().unwrap(),
            "-frames:v",
            "1",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    image::RgbImage::from_raw(640, 360, o.stdout).expect("a 640x360 frame")
}

/// The crop test's inputs: three frames (two real Pexels frames, one synthetic) and ten boxes, right and
/// left hands, inside and across each border, three blurred.
type CropCase = (usize, [f32; 2], f32, bool);
const CROP_CASES: [CropCase; 10] = [
    (0, [300.37, 210.81], 233.7, true),
    (0, [300.37, 210.81], 233.7, false),
    (0, [40.13, 300.5], 180.27, true),
    (0, [610.9, 20.33], 201.55, false),
    (1, [333.3, 190.01], 311.11, true),
    (1, [511.77, 349.2], 97.3, false),
    (2, [320.3, 180.7], 300.2, true),
    (2, [100.6, 60.2], 700.9, false),
    (1, [250.1, 170.4], 620.3, true),
    (2, [-20.5, 100.3], 1200.7, true),
];

/// egohafl's crops with `kernel` against HaMeR's steps run with an OpenCV (`opencv`: a `pip --target`
/// folder, else the pinned 4.10; `ipp`: OpenCV's IPP path on or off): per case, the reference's JSON.
fn crops_against_opencv(kernel: CropKernel, opencv: Option<&Path>, ipp: bool) -> Vec<serde_json::Value> {
    let dir = tempfile::tempdir().unwrap();
    let pexels = crate::common::video("WolfgangLanger_Pexels.mp4");
    let synthetic = image::RgbImage::from_fn(640, 360, |x, y| {
        let (xf, yf) = (x as f32, y as f32);
        image::Rgb([(127.0 + 120.0 * (xf * 0.07).sin() * (yf * 0.05).cos()) as u8, ((x * 7 + y * 13) % 256) as u8, ((x ^ y) % 256) as u8])
    });
    let frames = [frame_at(&pexels, 4.2), frame_at(&pexels, 12.5), synthetic];
    for (k, f) in frames.iter().enumerate() {
        let v: Vec<f64> = f.as_raw().iter().map(|&v| v as f64).collect();
        std::fs::write(dir.path().join(format!("frame_{k}.npy")), to_npy_f64(&[360, 640, 3], &v)).unwrap();
    }
    let mut json = Vec::new();
    for (i, (k, c, s, right)) in CROP_CASES.iter().enumerate() {
        let crop = hamer_crop_with(&frames[*k], *c, *s, *right, kernel);
        let v: Vec<f64> = crop.iter().map(|&x| x as f64).collect();
        std::fs::write(dir.path().join(format!("crop_{i}.npy")), to_npy_f64(&[3, 256, 256], &v)).unwrap();
        json.push(serde_json::json!({"frame": k, "cx": c[0] as f64, "cy": c[1] as f64, "size": *s as f64, "right": right}));
    }
    std::fs::write(dir.path().join("cases.json"), serde_json::to_string(&json).unwrap()).unwrap();
    let mut c = std::process::Command::new(crate::common::python3());
    c.arg(root().join("tests/hamer_crop_reference.py")).arg(dir.path()).env("EGOHAFL_OPENCV_IPP", if ipp { "1" } else { "0" });
    if let Some(p) = opencv {
        c.env("EGOHAFL_OPENCV_PATH", p);
    }
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let res: Vec<serde_json::Value> = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(res.len(), CROP_CASES.len());
    let uint8 = res.iter().filter(|r| r["path"] == "uint8").count();
    assert!(uint8 >= 6 && res.len() - uint8 >= 3, "both paths are exercised: {res:?}");
    // The float (blurred) path is the same in every OpenCV.
    for (i, r) in res.iter().enumerate().filter(|(_, r)| r["path"] != "uint8") {
        let d = r["max_diff"].as_f64().unwrap();
        assert!(d <= 1e-4, "case {i}: the float patch differs from HaMeR's by {d} gray levels");
    }
    res
}

/// The uint8 cases' values that differ from the reference once rounded to gray levels, and the largest
/// difference.
fn uint8_off(res: &[serde_json::Value]) -> (u64, f64) {
    res.iter()
        .filter(|r| r["path"] == "uint8")
        .fold((0, 0.0), |(n, m), r| (n + r["values_off"].as_u64().unwrap(), m.max(r["max_diff"].as_f64().unwrap())))
}

/// egohafl's crop equals HaMeR's (`cv2.warpAffine` on the uint8 frame, after scikit-image's blur on the
/// float path) on real frames, right and left hands, boxes inside and across the border: with the
/// pinned OpenCV 4.10 (kernel `opencv4`) and with OpenCV 5.1, the newest the registry serves (kernel
/// `opencv5`; exact against OpenCV's own kernel, within one gray level of its default IPP path).
#[test]
fn hamer_crop_equals_opencv_to_the_gray_level() {
    let v4 = crops_against_opencv(CropKernel::OpenCv4, None, true);
    assert_eq!(uint8_off(&v4).0, 0, "opencv4 against OpenCV 4.10: {v4:?}");
    assert!(uint8_off(&v4).1 < 1e-3, "{v4:?}");
    let cv5 = root().join(".cache/py-opencv5");
    assert!(cv5.is_dir(), "{} is missing: run `bash .ci/setup.sh --test`", cv5.display());
    let own = crops_against_opencv(CropKernel::OpenCv5, Some(&cv5), false);
    assert_eq!(uint8_off(&own).0, 0, "opencv5 against OpenCV 5.1's own kernel: {own:?}");
    let ipp = crops_against_opencv(CropKernel::OpenCv5, Some(&cv5), true);
    let (n, d) = uint8_off(&ipp);
    assert!(d <= 1.0 + 1e-3 && n <= 6 * 196_608 / 1000, "opencv5 against OpenCV 5.1 with IPP: {n} values off, max {d}: {ipp:?}");
    // And the kernels differ where the OpenCVs do: 4.x's crop is not 5.x's.
    let (n4, d4) = uint8_off(&crops_against_opencv(CropKernel::OpenCv4, Some(&cv5), false));
    assert!(n4 > 10_000 && d4 >= 2.0, "opencv4 against OpenCV 5.1: {n4} values off, max {d4}");
    eprintln!("crop: opencv4 vs 4.10 exact; opencv5 vs 5.1 exact (IPP off), {n} values off by at most {d} (IPP on); opencv4 vs 5.1 {n4} off, max {d4}");
}

fn config_with_model(dir: &Path, model: &str, extra: &str) -> std::path::PathBuf {
    let r = root();
    let c = dir.join("build.toml");
    // The Pexels video's first 12 s under its sample id (the sample's K), tracked for one hand (the
    // fixture's detector: on this video, the default's dataset).
    let videos = dir.join("videos");
    std::fs::create_dir_all(&videos).unwrap();
    std::fs::copy(crate::common::pexels_12s(), videos.join("pexels.mp4")).unwrap();
    std::fs::write(dir.join("manifest.csv"), "video_uid,path\nWolfgangLanger_Pexels,pexels.mp4\n").unwrap();
    std::fs::write(
        &c,
        format!(
            "[inputs]\nmanifest = \"manifest.csv\"\ndata_root = \"videos\"\ncaptions = \"captions.csv\"\nintrinsics = \"{k}\"\n{detect}[reconstruct]\nmodel = \"{model}\"\n{extra}\n",
            k = r.join("manifests/sample/intrinsics.csv").display(),
            detect = crate::fixture::DETECT,
            model = r.join("tests/models").join(model).display(),
        ),
    )
    .unwrap();
    // Two clips of the Pexels video with the hand in view.
    std::fs::write(
        dir.join("captions.csv"),
        "video_id,start_second,end_second,text\nWolfgangLanger_Pexels,3.0,6.0,a\nWolfgangLanger_Pexels,6.0,9.0,b\n",
    )
    .unwrap();
    c
}

#[test]
fn broken_exports_are_refused_at_start_naming_the_tensor() {
    for (model, tensor) in [("broken_names.onnx", "pred_cam"), ("broken_shapes.onnx", "betas"), ("broken_input.onnx", "img")] {
        let dir = tempfile::tempdir().unwrap();
        let c = config_with_model(dir.path(), model, "");
        let o = egohafl(&["build", c.to_str().unwrap(), "--output", dir.path().join("out").to_str().unwrap(), "--quiet"]);
        let t = text(&o);
        assert_eq!(o.status.code(), Some(1), "{model}: {t}");
        assert!(t.contains(&format!("tensor `{tensor}`")), "{model}: {t}");
        assert!(t.contains(model), "{model}: the message names the model file: {t}");
        assert!(!dir.path().join("out/data").exists(), "{model}: nothing written before the check");
    }
}

#[test]
fn the_hamer_sample_fills_every_column_with_orthonormal_rotations() {
    let out = &crate::common::sample_hamer().out;
    let stages: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join(".egohafl/last_build.json")).unwrap()).unwrap();
    assert!(stages["reconstruct"]["kept"].as_u64().is_some_and(|n| n > 0), "the reconstruct stage ran crops: {stages}");
    let check = python(&["-c", &format!(
        "import pyarrow.parquet as pq, glob, numpy as np, json\n\
         rows = pq.read_table(glob.glob('{}/data/*.parquet')).to_pylist()\n\
         hands = [h for r in rows for f in r['annotation'] for h in f['hands']]\n\
         null = sum(1 for h in hands for k in ('camera_t', 'mano_params', 'keypoints_3d', 'reprojection_error') if h[k] is None)\n\
         R = [np.array(m).reshape(-1, 3, 3) for h in hands for m in (h['mano_params']['global_orient'], h['mano_params']['hand_pose'])]\n\
         err = max(float(np.abs(r @ r.transpose(0, 2, 1) - np.eye(3)).max()) for r in R)\n\
         z = [h['camera_t'][2] for h in hands]\n\
         src = sorted({{r['intrinsics_source'].split(':')[0] for r in rows}})\n\
         print(json.dumps({{'hands': len(hands), 'null': null, 'orth': err, 'zmin': min(z), 'zmax': max(z), 'betas': len(hands[0]['mano_params']['betas']), 'src': src}}))",
        out.display()
    )]);
    let j: serde_json::Value = serde_json::from_str(check.trim()).unwrap();
    assert!(j["hands"].as_u64().unwrap() >= 30, "{j}");
    assert_eq!(j["null"], 0, "every annotation column is filled: {j}");
    assert!(j["orth"].as_f64().unwrap() < 1e-5, "rotations orthonormal: {j}");
    assert!(j["zmin"].as_f64().unwrap() > 0.0 && j["zmax"].as_f64().unwrap() < 2.5, "{j}");
    assert_eq!(j["betas"], 10);
    // carphone has no K: it is placed with HaMeR's default focal and says so.
    assert!(j["src"].as_array().unwrap().iter().any(|s| s == "fallback"), "{j}");
    let card = std::fs::read_to_string(out.join("README.md")).unwrap();
    assert!(card.contains("Mode: `hamer`"), "{card}");
    assert!(card.contains("hamer: hamer_mano.onnx"), "{card}");
}

#[test]
fn mano_forward_kinematics_matches_smplx() {
    use egohafl::inputs::npy::read_npz;
    use egohafl::reconstruct::mano::{Mano, MANO_TO_OPENPOSE, TIP_VERTICES};
    let dir = tempfile::tempdir().unwrap();
    let n = 5;
    python(&[root().join("tests/mano_reference.py").to_str().unwrap(), dir.path().to_str().unwrap(), &n.to_string()]);
    let mano = Mano::load(&dir.path().join("mano.npz")).unwrap();
    let cases: Vec<serde_json::Value> = serde_json::from_str(&std::fs::read_to_string(dir.path().join("cases.json")).unwrap()).unwrap();
    let expected = read_npz(&std::fs::read(dir.path().join("expected.npz")).unwrap()).unwrap();
    let (ev, ej) = (&expected["vertices"], &expected["joints"]);
    assert_eq!(ev.shape, vec![n, 778, 3]);
    assert_eq!(ej.shape, vec![n, 16, 3]);
    let mut worst: f64 = 0.0;
    for (i, c) in cases.iter().enumerate() {
        let nums = |v: &serde_json::Value| -> Vec<f64> { v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect() };
        let rots: Vec<Vec<f64>> = c["rots"].as_array().unwrap().iter().map(nums).collect();
        let o = mano.forward_f64(&nums(&c["betas"]), &rots);
        for v in 0..778 {
            for k in 0..3 {
                worst = worst.max((o.vertices[v][k] - ev.data[(i * 778 + v) * 3 + k]).abs());
            }
        }
        for j in 0..16 {
            for k in 0..3 {
                worst = worst.max((o.joints16[j][k] - ej.data[(i * 16 + j) * 3 + k]).abs());
            }
        }
        // The 21 OpenPose joints are the 16 joints and the 5 fingertip vertices, reordered.
        for (q, &m) in MANO_TO_OPENPOSE.iter().enumerate() {
            let want = if m < 16 { o.joints16[m] } else { o.vertices[TIP_VERTICES[m - 16]] };
            assert_eq!(o.joints21[q], want);
        }
    }
    eprintln!("MANO forward kinematics: max |rust - smplx| = {worst:e}");
    assert!(worst < 1e-6, "max |rust - smplx| = {worst}");
}

#[test]
fn an_export_without_joints_gets_them_from_the_mano_file() {
    let dir = tempfile::tempdir().unwrap();
    python(&[root().join("tests/mano_reference.py").to_str().unwrap(), dir.path().to_str().unwrap(), "1"]);
    // The documented conversion, from the .pkl as MANO ships it.
    let npz = dir.path().join("converted.npz");
    python(&[
        root().join("docs/convert_mano.py").to_str().unwrap(),
        dir.path().join("MANO_RIGHT.pkl").to_str().unwrap(),
        npz.to_str().unwrap(),
    ]);
    let c = config_with_model(dir.path(), "hamer_tiny.onnx", &format!("mano_model = \"{}\"\n[place]\nrefine = false", npz.display()));
    let out = dir.path().join("out");
    let o = egohafl(&["build", c.to_str().unwrap(), "--output", out.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", text(&o));
    let check = python(&[
        "-c",
        &format!(
            "import pyarrow.parquet as pq, glob\n\
         rows = pq.read_table(glob.glob('{}/data/*.parquet')).to_pylist()\n\
         hands = [h for r in rows for f in r['annotation'] for h in f['hands']]\n\
         print(len(hands), sum(h['keypoints_3d'] is not None and len(h['keypoints_3d']) == 63 for h in hands))",
            out.display()
        ),
    ]);
    let v: Vec<u64> = check.split_whitespace().map(|x| x.parse().unwrap()).collect();
    assert!(v[0] > 0 && v[0] == v[1], "hands / hands with MANO joints: {v:?}");
    assert!(std::fs::read_to_string(out.join("README.md")).unwrap().contains("`mano` sha256"));
}

/// Builds the 3-6 s clip of `video` (named `video_id` in the manifest) with the HaMeR test model.
fn build_one_clip(dir: &Path, video: &Path, video_id: &str) -> Vec<serde_json::Value> {
    let r = root();
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("manifest.csv"), format!("video_uid,path\n{video_id},{}\n", video.file_name().unwrap().to_string_lossy()))
        .unwrap();
    std::fs::write(dir.join("captions.csv"), format!("video_id,start_second,end_second,text\n{video_id},3.0,6.0,a\n")).unwrap();
    std::fs::write(dir.join("k.csv"), format!("video_uid,start_frame,end_frame,fx,fy,cx,cy\n{video_id},0,400,770,770,480,270\n")).unwrap();
    let c = dir.join("build.toml");
    std::fs::write(
        &c,
        format!(
            "[inputs]\nmanifest = \"manifest.csv\"\ndata_root = \"{}\"\ncaptions = \"captions.csv\"\nintrinsics = \"k.csv\"\n[reconstruct]\nmodel = \"{}\"\n[place]\nrefine = false\n",
            video.parent().unwrap().display(),
            r.join("tests/models/hamer_mano.onnx").display()
        ),
    )
    .unwrap();
    crate::common::build(&c, &dir.join("out"), 2);
    let out = python(&[
        "-c",
        &format!(
            "import pyarrow.parquet as pq, glob, json\n\
         rows = pq.read_table(glob.glob('{}/out/data/*.parquet')).to_pylist()\n\
         print(json.dumps([{{'i': f['frame_index'], 'h': f['hands']}} for f in rows[0]['annotation']]))",
            dir.display()
        ),
    ]);
    serde_json::from_str(out.trim()).unwrap()
}

#[test]
fn a_mirrored_video_gives_mirrored_left_hands() {
    let dir = tempfile::tempdir().unwrap();
    let vids = dir.path().join("videos");
    std::fs::create_dir_all(&vids).unwrap();
    let orig = vids.join("orig.mp4");
    // The first 12 s: the clip's hands are those of the whole video, at less tracking.
    std::fs::copy(crate::common::pexels_12s(), &orig).unwrap();
    let mirrored = vids.join("mirrored.mp4");
    let o = std::process::Command::new("ffmpeg")
        .args([
            "-v",
            "error",
            "-y",
            "-i",
            orig.to_str().unwrap(),
            "-t",
            "7",
            "-vf",
            "hflip",
            "-an",
            "-c:v",
            "libx264",
            "-qp",
            "4",
            mirrored.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let a = build_one_clip(&dir.path().join("a"), &orig, "orig");
    let b = build_one_clip(&dir.path().join("b"), &mirrored, "mirrored");
    let w = 640.0;
    let mut compared = 0;
    let (mut angles, mut joint_errs, mut depth_errs) = (Vec::new(), Vec::new(), Vec::new());
    for (fa, fb) in a.iter().zip(&b) {
        let (ha, hb) = (fa["h"].as_array().unwrap(), fb["h"].as_array().unwrap());
        if ha.len() != 1 || hb.len() != 1 {
            continue;
        }
        let (ra, rb) = (&ha[0], &hb[0]);
        assert_eq!(ra["is_right"], true);
        assert_eq!(rb["is_right"], false, "the mirrored hand is a left hand");
        let f = |v: &serde_json::Value| -> Vec<f64> { v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect() };
        // 2D: near the mirror image of the original keypoints (MediaPipe itself is not exactly
        // mirror-symmetric: a few pixels apart, more while the hand covers the face).
        let (ka, kb) = (f(&ra["keypoints_2d"]), f(&rb["keypoints_2d"]));
        let kerr = (0..21).map(|i| ((w - 1.0 - ka[2 * i]) - kb[2 * i]).hypot(ka[2 * i + 1] - kb[2 * i + 1])).sum::<f64>() / 21.0;
        assert!(kerr < 20.0, "frame {}: keypoints {kerr} px from the mirror image", fa["i"]);
        // 3D: the network saw nearly the same crop (the left hand mirrored back), so after un-flipping the
        // left hand's rotation is the mirror M R M of the right hand's: the test model's Rz(a) becomes
        // Rz(-a). Without the un-flip it would be Rz(+a).
        let (ga, gb) = (f(&ra["mano_params"]["global_orient"]), f(&rb["mano_params"]["global_orient"]));
        let (angle_a, angle_b) = (ga[3].atan2(ga[0]), gb[3].atan2(gb[0]));
        angles.push((angle_a, angle_b));
        let (ja, jb) = (f(&ra["keypoints_3d"]), f(&rb["keypoints_3d"]));
        // Joints are mirrored in x (template rotated by the opposite angle, then x negated).
        let jerr = (0..21).map(|i| (jb[3 * i] + ja[3 * i]).abs() + (jb[3 * i + 1] - ja[3 * i + 1]).abs()).fold(0.0, f64::max);
        joint_errs.push(jerr);
        let (ta, tb) = (f(&ra["camera_t"]), f(&rb["camera_t"]));
        depth_errs.push((tb[2] - ta[2]).abs());
        compared += 1;
    }
    assert!(compared >= 12, "only {compared} frames with one hand in both");
    eprintln!("angles (right, left): {angles:?}\njoint errors: {joint_errs:?}\ndepth errors: {depth_errs:?}");
    for (a, b) in &angles {
        assert!(a.abs() > 0.05, "the test model's angle is large enough to tell the sign: {a}");
        assert!((a + b).abs() < 0.25 * a.abs(), "left angle {b} is not the mirror of right angle {a}");
    }
    // Medians: on a frame or two the two detections differ by more (see the 2D note above).
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    assert!(median(&mut joint_errs) < 0.01, "joint x-mirror error (m): {joint_errs:?}");
    assert!(median(&mut depth_errs) < 0.01, "depth difference (m): {depth_errs:?}");
}
