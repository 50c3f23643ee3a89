//! preview: one clip as a picture a person reads at a glance. A header names the clip (uid, video, the
//! annotated window, the caption) and holds the legend of every mark; below, its 16 annotated frames,
//! decoded again from the video at the annotation size, each labelled with its number, time and hands
//! (`R`/`L`, `3D` where placed, else `2D` with the reason its 3D was rejected). Each hand is drawn in
//! its side's colour (right: orange, left: blue): its box (the 2D keypoints' extent, solid), HaMeR's
//! crop (`box_center`, `box_size`: the box rescaled, dashed), its 2D skeleton and, where it has 3D
//! joints and `camera_t`, the joints reprojected with the row's K in a lighter colour of the same side
//! (right: yellow, left: cyan). Beside the sheet, the trajectory panels ([`plot`]). The PNG carries the
//! same facts as text (`egohafl:clip`: the clip and every hand, JSON) for scripts and for a reader who
//! wants the numbers. Reads the row from the dataset's shards, the video path from `sources.json` (or
//! `--video`).

pub(crate) mod plot;
pub(crate) mod text;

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
/// The header band: clip, caption, two lines of legend.
const HEADER: u32 = 82;
/// The PNG text chunk holding the clip and its hands as JSON.
pub const TEXT_KEY: &str = "egohafl:clip";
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
    #[error("clip `{uid}` is not in the dataset at {path}{}; `egohafl ls {}` lists its clips", suggest(.near), path.display())]
    NoSuchClip { uid: String, path: PathBuf, near: Vec<String> },
    #[error("no video for `{video}`: pass --video, or build the dataset again so that sources.json names it")]
    NoVideo { video: String },
    #[error("{video} is not the video of clip `{uid}`: {why}; pass the video the dataset was built from (its `video_id` is `{video_id}`)")]
    WrongVideo { video: PathBuf, uid: String, video_id: String, why: String },
    #[error(transparent)]
    Decode(#[from] crate::decode::DecodeError),
    #[error("cannot write {path}")]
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
    /// Why its 3D is null though 3D was asked for.
    pub rejection: Option<crate::dataset::schema::Rejection>,
}

impl DrawnHand {
    /// The hand's own box: its 2D keypoints' extent, `(x0, y0, x1, y1)`.
    pub fn keypoint_box(&self) -> (f32, f32, f32, f32) {
        let (mut x0, mut y0, mut x1, mut y1) = (f32::INFINITY, f32::INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY);
        for p in &self.keypoints {
            (x0, y0, x1, y1) = (x0.min(p[0]), y0.min(p[1]), x1.max(p[0]), y1.max(p[1]));
        }
        (x0, y0, x1, y1)
    }

    /// The hand in the PNG's text: side, box, crop, whether it has 3D and why not.
    fn facts(&self) -> serde_json::Value {
        let (x0, y0, x1, y1) = self.keypoint_box();
        serde_json::json!({
            "side": if self.is_right { "right" } else { "left" },
            "hand_box_xyxy": [x0, y0, x1, y1],
            "hamer_crop": { "box_center": self.box_center, "box_size": self.box_size },
            "has_3d": self.camera_t.is_some(),
            "rejection": self.rejection.map(|r| r.as_str()),
        })
    }
}

/// The nearest uids, for a message.
fn suggest(near: &[String]) -> String {
    if near.is_empty() {
        String::new()
    } else {
        format!(" (nearest: {})", near.iter().map(|u| format!("`{u}`")).collect::<Vec<_>>().join(", "))
    }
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
            None => crate::place::fallback_camera(&crate::config::PlaceConfig::default(), self.vid_w, self.vid_h).0,
        }
    }
}

/// Finds a clip's row in the dataset's shards, reading only the row group that holds it
/// ([`crate::dataset::read::find_clip`]).
pub fn read_clip(dataset: &Path, uid: &str) -> Result<ClipView, PreviewError> {
    let Some(c) = crate::dataset::read::find_clip(dataset, uid)?.map(|c| c.row) else {
        let near = crate::dataset::read::nearest_uids(dataset, uid, NEAREST)?;
        return Err(PreviewError::NoSuchClip { uid: uid.to_owned(), path: dataset.to_path_buf(), near });
    };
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
                    rejection: h.rejection,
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
    let (x0, y0, x1, y1) = h.keypoint_box();
    draw_rect(img, x0, y0, x1, y1, color, 1);
    let r = h.box_size / 2.0;
    let (cx, cy) = (h.box_center[0], h.box_center[1]);
    dashed_rect(img, (cx - r, cy - r, cx + r, cy + r), color);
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

/// A rectangle of 6-px dashes: HaMeR's crop, told apart from the hand's solid box.
fn dashed_rect(img: &mut RgbImage, (x0, y0, x1, y1): (f32, f32, f32, f32), color: Rgb<u8>) {
    const DASH: f32 = 6.0;
    let mut side = |a: (f32, f32), b: (f32, f32)| {
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let n = (len / DASH).ceil().max(1.0) as usize;
        for k in (0..n).step_by(2) {
            let (s, e) = (k as f32 / n as f32, ((k + 1) as f32 / n as f32).min(1.0));
            draw_line(img, (a.0 + (b.0 - a.0) * s, a.1 + (b.1 - a.1) * s), (a.0 + (b.0 - a.0) * e, a.1 + (b.1 - a.1) * e), color, 0);
        }
    };
    side((x0, y0), (x1, y0));
    side((x1, y0), (x1, y1));
    side((x1, y1), (x0, y1));
    side((x0, y1), (x0, y0));
}

/// How many nearest uids an unknown one is answered with.
const NEAREST: usize = 3;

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
    for (color, label) in
        [(RIGHT, "right hand"), (RIGHT_3D, "right 3D joints reprojected"), (LEFT, "left hand"), (LEFT_3D, "left 3D joints reprojected")]
    {
        fill_square(sheet, x as i64 + 5, 52, 5, color);
        text::draw(sheet, label, x + 14.0, 44.0, 12.0, WHITE);
        x += 26.0 + text::width(label, 12.0);
    }
    // The marks, each drawn as it is on the frames.
    let mut x = 6.0;
    let y = 70.0;
    draw_rect(sheet, x, y - 5.0, x + 16.0, y + 5.0, WHITE, 1);
    let label = "hand box (2D keypoints' extent)";
    text::draw(sheet, label, x + 22.0, y - 7.0, 12.0, WHITE);
    x += 34.0 + text::width(label, 12.0);
    dashed_rect(sheet, (x, y - 5.0, x + 16.0, y + 5.0), WHITE);
    let label = "HaMeR crop (box_center, box_size)";
    text::draw(sheet, label, x + 22.0, y - 7.0, 12.0, WHITE);
    x += 34.0 + text::width(label, 12.0);
    fill_square(sheet, x as i64 + 4, y as i64, 2, WHITE);
    let label = "2D keypoint   R/L 3D: placed   2D (why): its 3D rejected";
    text::draw(sheet, label, x + 12.0, y - 7.0, 12.0, WHITE);
}

/// A frame tile's label: its number, time, and hands (`R`/`L`, `3D` where placed, else `2D` and the
/// reason its 3D was rejected).
fn tile_label(i: usize, time: f64, hands: &[DrawnHand]) -> String {
    let hs: Vec<String> = hands
        .iter()
        .map(|h| {
            let side = if h.is_right { "R" } else { "L" };
            match (h.camera_t, h.rejection) {
                (Some(_), _) => format!("{side} 3D"),
                (None, Some(r)) => format!("{side} 2D ({})", r.as_str()),
                (None, None) => format!("{side} 2D"),
            }
        })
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
                images[i] = Some(frame.image.as_ref().clone());
            }
        }
        crate::decode::Flow::Continue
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
    let write_err = |e: Box<dyn std::error::Error + Send + Sync>| PreviewError::Write { path: output.to_path_buf(), source: e };
    let png = encode_png(&sheet, &facts(&view).to_string()).map_err(|e| write_err(Box::new(e)))?;
    crate::util::atomic::write_file(output, &png).map_err(|e| write_err(Box::new(e)))
}

/// The clip and every hand of its frames, as the PNG's text says them.
pub fn facts(view: &ClipView) -> serde_json::Value {
    let frames: Vec<serde_json::Value> = view
        .frames
        .iter()
        .enumerate()
        .map(|(i, (index, time, hands))| {
            let hands: Vec<serde_json::Value> = hands.iter().map(DrawnHand::facts).collect();
            serde_json::json!({ "tile": i + 1, "frame_index": index, "timestamp": time, "hands": hands })
        })
        .collect();
    serde_json::json!({
        "uid": view.uid,
        "video_id": view.video_id,
        "window": [view.window.0, view.window.1],
        "caption": view.caption,
        "legend": {
            "solid box": "the hand's box: its 2D keypoints' extent",
            "dashed box": "HaMeR's crop: box_center, box_size (the hand's box rescaled, as HaMeR reads it)",
            "R / L": "right (orange) / left (blue) hand",
            "3D": "placed: camera_t and 3D joints, reprojected with the row's K (yellow / cyan)",
            "2D (reason)": "its 3D was rejected for that reason (docs/format.md, `rejection`); its 2D is kept",
        },
        "frames": frames,
    })
}

/// The sheet as PNG bytes with `text` in an iTXt chunk under [`TEXT_KEY`].
fn encode_png(sheet: &RgbImage, text: &str) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, sheet.width(), sheet.height());
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.add_itxt_chunk(TEXT_KEY.to_owned(), text.to_owned())?;
    let mut w = enc.write_header()?;
    w.write_image_data(sheet.as_raw())?;
    w.finish()?;
    Ok(out)
}
