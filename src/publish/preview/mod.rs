//! preview: one clip as a picture a person reads at a glance. A header names the clip (uid, video, the
//! annotated window, the caption) and holds the legend; below, its 16 annotated frames, decoded again
//! from the video at the annotation size, each labelled with its time and its hands (`R`/`L`, with or
//! without 3D), each hand's box and 2D skeleton in its side's colour (right: orange, left: blue) and,
//! where the hand has 3D joints and `camera_t`, the joints reprojected with the row's K in a lighter
//! colour of the same side (right: yellow, left: cyan). Beside the sheet, the trajectory panels
//! ([`plot`]). Reads the row from the dataset's shards, the video path from `sources.json` (or `--video`).

mod plot;
mod text;

use crate::decode::{sample, Decoder, Event, Segment};
use crate::util::image_ops::{draw_line, draw_rect, fill_square};
use image::{Rgb, RgbImage};
use std::path::{Path, PathBuf};

pub const RIGHT: Rgb<u8> = Rgb([255, 120, 0]);
pub const LEFT: Rgb<u8> = Rgb([0, 140, 255]);
/// Reprojected 3D joints, per side.
pub const RIGHT_3D: Rgb<u8> = Rgb([255, 230, 0]);
pub const LEFT_3D: Rgb<u8> = Rgb([0, 235, 235]);
const PANEL_WIDTH: u32 = plot::PANEL_WIDTH;
/// The header band: clip, caption, legend.
const HEADER: u32 = 64;
const WHITE: Rgb<u8> = Rgb([240, 240, 240]);
/// Bones of the 21-joint hand (OpenPose order).
pub const BONES: [(usize, usize); 20] = [
    (0, 1),
    (1, 2),
    (2, 3),
    (3, 4),
    (0, 5),
    (5, 6),
    (6, 7),
    (7, 8),
    (0, 9),
    (9, 10),
    (10, 11),
    (11, 12),
    (0, 13),
    (13, 14),
    (14, 15),
    (15, 16),
    (0, 17),
    (17, 18),
    (18, 19),
    (19, 20),
];
const TILE_WIDTH: u32 = 320;
const COLUMNS: u32 = 4;

#[derive(Debug, thiserror::Error)]
pub enum PreviewError {
    #[error(transparent)]
    Dataset(#[from] crate::dataset::read::ReadError),
    #[error("clip `{uid}` is not in the dataset at {path}")]
    NoSuchClip { uid: String, path: PathBuf },
    #[error("no video for `{video}`: pass --video, or build the dataset again so that sources.json names it")]
    NoVideo { video: String },
    #[error("{video} is not the video of clip `{uid}`: {why}; pass the video the dataset was built from (its `video_id` is `{video_id}`)")]
    WrongVideo { video: PathBuf, uid: String, video_id: String, why: String },
    #[error(transparent)]
    Decode(#[from] crate::decode::DecodeError),
    #[error("cannot write {path}: {source}")]
    Write { path: PathBuf, source: Box<dyn std::error::Error + Send + Sync> },
}

/// A hand as read back for drawing.
#[derive(Debug, Clone)]
pub struct DrawnHand {
    pub is_right: bool,
    pub box_center: [f32; 2],
    pub box_size: f32,
    pub keypoints: Vec<[f32; 2]>,
    pub camera_t: Option<[f32; 3]>,
    pub keypoints_3d: Option<Vec<f32>>,
}

#[derive(Debug, Clone)]
pub struct ClipView {
    pub uid: String,
    pub caption: String,
    pub window: (f64, f64),
    pub video_id: String,
    pub vid_w: u32,
    pub vid_h: u32,
    /// `fx, fy, cx, cy` in pixels of the annotation frame, when the clip has a K.
    pub k: Option<[f32; 4]>,
    pub frames: Vec<(i64, f64, Vec<DrawnHand>)>,
}

impl ClipView {
    /// The camera of the annotation frame: the row's K (stored in that frame), else the default fallback.
    pub fn camera(&self) -> crate::place::Camera {
        match self.k {
            Some(k) => crate::place::Camera { fx: k[0] as f64, fy: k[1] as f64, cx: k[2] as f64, cy: k[3] as f64 },
            None => crate::config::PlaceConfig::default().fallback_camera(self.vid_w, self.vid_h).0,
        }
    }
}

/// Finds a clip's row in the dataset's shards, reading only the row group that holds it
/// ([`crate::dataset::read::find_clip`]).
pub fn read_clip(dataset: &Path, uid: &str) -> Result<ClipView, PreviewError> {
    let c = crate::dataset::read::find_clip(dataset, uid)?
        .map(|c| c.row)
        .ok_or_else(|| PreviewError::NoSuchClip { uid: uid.to_owned(), path: dataset.to_path_buf() })?;
    let frames = c
        .frames
        .iter()
        .map(|f| {
            let hands = f
                .hands
                .iter()
                .map(|h| DrawnHand {
                    is_right: h.is_right,
                    box_center: h.box_center,
                    box_size: h.box_size,
                    keypoints: h.keypoints_2d.to_vec(),
                    camera_t: h.camera_t,
                    keypoints_3d: h.keypoints_3d.clone(),
                })
                .collect();
            (f.frame_index, f.timestamp, hands)
        })
        .collect();
    Ok(ClipView {
        uid: c.uid,
        caption: c.caption,
        window: (c.clip_start, c.clip_end),
        video_id: c.video_id,
        vid_w: c.vid_w.max(1) as u32,
        vid_h: c.vid_h.max(1) as u32,
        k: c.k,
        frames,
    })
}

/// Draws one hand onto a frame (with its 3D joints reprojected through `cam`, when it has them).
pub fn draw_hand(img: &mut RgbImage, h: &DrawnHand, cam: &crate::place::Camera) {
    let color = if h.is_right { RIGHT } else { LEFT };
    let r = h.box_size / 2.0;
    let (cx, cy) = (h.box_center[0], h.box_center[1]);
    draw_rect(img, cx - r, cy - r, cx + r, cy + r, color, 1);
    for (a, b) in BONES {
        draw_line(img, (h.keypoints[a][0], h.keypoints[a][1]), (h.keypoints[b][0], h.keypoints[b][1]), color, 1);
    }
    for p in &h.keypoints {
        fill_square(img, p[0].round() as i64, p[1].round() as i64, 2, Rgb([255, 255, 255]));
    }
    if let (Some(t), Some(j)) = (h.camera_t, &h.keypoints_3d) {
        let px: Vec<Option<(f32, f32)>> = j
            .chunks_exact(3)
            .map(|q| {
                let p = nalgebra::Vector3::new((q[0] + t[0]) as f64, (q[1] + t[1]) as f64, (q[2] + t[2]) as f64);
                (p.z > 0.0).then(|| {
                    let (u, v) = cam.project(&p);
                    (u as f32, v as f32)
                })
            })
            .collect();
        let reprojected = if h.is_right { RIGHT_3D } else { LEFT_3D };
        for (a, b) in BONES {
            if let (Some(pa), Some(pb)) = (px[a], px[b]) {
                draw_line(img, pa, pb, reprojected, 0);
            }
        }
        for p in px.iter().flatten() {
            fill_square(img, p.0.round() as i64, p.1.round() as i64, 2, reprojected);
        }
    }
}

/// The header: the clip, its caption and the legend.
fn header(sheet: &mut RgbImage, view: &ClipView) {
    let w = sheet.width() as f32;
    let title = format!(
        "{}   video {}   window {:.2}-{:.2} s   {}x{}",
        view.uid, view.video_id, view.window.0, view.window.1, view.vid_w, view.vid_h
    );
    text::draw(sheet, &text::fit(&title, 16.0, w - 12.0), 6.0, 4.0, 16.0, WHITE);
    text::draw(sheet, &text::fit(&format!("“{}”", view.caption), 14.0, w - 12.0), 6.0, 24.0, 14.0, WHITE);
    let mut x = 6.0;
    for (color, label) in [
        (RIGHT, "right hand (box, 2D keypoints)"),
        (RIGHT_3D, "right 3D reprojected"),
        (LEFT, "left hand"),
        (LEFT_3D, "left 3D reprojected"),
    ] {
        fill_square(sheet, x as i64 + 5, 52, 5, color);
        text::draw(sheet, label, x + 14.0, 44.0, 12.0, WHITE);
        x += 26.0 + text::width(label, 12.0);
    }
}

/// A frame tile's label: its number, time, and hands (`R`/`L`, `3D` where placed).
fn tile_label(i: usize, time: f64, hands: &[DrawnHand]) -> String {
    let hs: Vec<String> = hands
        .iter()
        .map(|h| format!("{}{}", if h.is_right { "R" } else { "L" }, if h.camera_t.is_some() { " 3D" } else { " 2D" }))
        .collect();
    let hs = if hs.is_empty() { "no hand".to_owned() } else { hs.join(", ") };
    format!("#{:02}  {time:.3} s  {hs}", i + 1)
}

pub use crate::dataset::sources::{recorded_sources, Recorded};

/// Every video path recorded at build time (`sources.json`), by video id; `None` when it is unreadable.
pub fn recorded_videos(dataset: &Path) -> Option<std::collections::BTreeMap<String, PathBuf>> {
    Some(recorded_sources(dataset)?.into_iter().map(|(k, v)| (k, v.path().to_path_buf())).collect())
}

/// The video path recorded for a video at build time.
pub fn recorded_video(dataset: &Path, video: &str) -> Option<PathBuf> {
    recorded_videos(dataset)?.remove(video)
}

/// Refuses a video that cannot be the row's: one whose frame, brought to the row's short side, is not
/// the row's `vid_w x vid_h` (another aspect, or smaller than the annotation frame), or that ends before
/// the clip's last annotated frame.
pub fn check_video(view: &ClipView, video: &Path) -> Result<(), PreviewError> {
    let info = crate::decode::probe(video)?;
    let wrong =
        |why: String| PreviewError::WrongVideo { video: video.to_path_buf(), uid: view.uid.clone(), video_id: view.video_id.clone(), why };
    let (w, h) = crate::decode::annotation_size(info.width, info.height, view.vid_w.min(view.vid_h));
    if w.abs_diff(view.vid_w) > 1 || h.abs_diff(view.vid_h) > 1 {
        return Err(wrong(format!(
            "it is {}x{} (at the row's short side, {w}x{h}), the row's frame is {}x{}",
            info.width, info.height, view.vid_w, view.vid_h
        )));
    }
    let last = view.frames.iter().map(|f| f.1).fold(view.window.0, f64::max);
    if info.duration + 1.0 / info.fps < last {
        return Err(wrong(format!("it lasts {:.3} s, the clip's last annotated frame is at {last:.3} s", info.duration)));
    }
    Ok(())
}

/// Decodes the clip's frames (at the annotation size) and lays them out with the hands drawn.
pub fn contact_sheet(view: &ClipView, video: &Path) -> Result<RgbImage, PreviewError> {
    let mut dec = Decoder::open(video, view.vid_w.min(view.vid_h), 1)?;
    let targets: Vec<(f64, usize)> = view.frames.iter().enumerate().map(|(i, f)| (f.1, i)).collect();
    let start = targets.first().map_or(0.0, |t| t.0);
    let end = targets.last().map_or(0.0, |t| t.0);
    let mut images: Vec<Option<RgbImage>> = vec![None; view.frames.len()];
    sample(&mut dec, &[Segment { start: (start - 1.0).max(0.0), end, targets }], &mut |ev| {
        if let Event::Pick { frame, ids } = ev {
            for &i in ids {
                images[i] = Some(frame.image.clone());
            }
        }
    })?;
    let (w, h) = dec.out_size();
    let th = ((TILE_WIDTH as f64) * h as f64 / w as f64).round() as u32;
    let rows = (view.frames.len() as u32).div_ceil(COLUMNS);
    let grid_h = th.max(1) * rows.max(1);
    let mut sheet = RgbImage::from_pixel(TILE_WIDTH * COLUMNS + PANEL_WIDTH, HEADER + grid_h, Rgb([24, 24, 24]));
    header(&mut sheet, view);
    let cam = view.camera();
    for (i, (img, (_, time, hands))) in images.into_iter().zip(&view.frames).enumerate() {
        let mut img = img.unwrap_or_else(|| RgbImage::from_pixel(w, h, Rgb([64, 0, 0])));
        for hand in hands {
            draw_hand(&mut img, hand, &cam);
        }
        let mut tile = image::imageops::resize(&img, TILE_WIDTH, th.max(1), image::imageops::FilterType::Triangle);
        for y in 0..16.min(tile.height()) {
            for x in 0..tile.width() {
                let p = tile.get_pixel_mut(x, y);
                p.0 = p.0.map(|c| c / 3);
            }
        }
        text::draw(&mut tile, &tile_label(i, *time, hands), 3.0, 1.0, 12.0, WHITE);
        let (tx, ty) = ((i as u32 % COLUMNS) * TILE_WIDTH, HEADER + (i as u32 / COLUMNS) * th);
        image::imageops::replace(&mut sheet, &tile, tx as i64, ty as i64);
    }
    image::imageops::replace(&mut sheet, &plot::trajectory_panel(view, grid_h), (TILE_WIDTH * COLUMNS) as i64, HEADER as i64);
    Ok(sheet)
}

pub fn preview(dataset: &Path, uid: &str, video: Option<&Path>, output: &Path) -> Result<(), PreviewError> {
    let view = read_clip(dataset, uid)?;
    let video = match video {
        Some(v) => v.to_path_buf(),
        None => recorded_video(dataset, &view.video_id).ok_or_else(|| PreviewError::NoVideo { video: view.video_id.clone() })?,
    };
    check_video(&view, &video)?;
    let sheet = contact_sheet(&view, &video)?;
    let mut png = Vec::new();
    sheet
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| PreviewError::Write { path: output.to_path_buf(), source: Box::new(e) })?;
    crate::util::atomic::write_file(output, &png).map_err(|e| PreviewError::Write { path: output.to_path_buf(), source: Box::new(e) })
}
