//! preview: one clip as a contact sheet: its 16 annotated frames, decoded again from the video at the
//! annotation size, with each hand's box and 2D skeleton drawn in its side's colour (right: orange,
//! left: blue). Reads the row from the dataset's shards, the video path from `sources.json` (or
//! `--video`).

use crate::decode::{sample, Decoder, Event, Segment};
use crate::image_ops::{draw_line, draw_rect, fill_square};
use arrow::array::{Array, AsArray};
use arrow::datatypes::{Float32Type, Float64Type, Int32Type, Int64Type};
use image::{Rgb, RgbImage};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use std::path::{Path, PathBuf};

pub const RIGHT: Rgb<u8> = Rgb([255, 120, 0]);
pub const LEFT: Rgb<u8> = Rgb([0, 140, 255]);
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
    #[error("cannot read dataset {path}: {message}")]
    Dataset { path: PathBuf, message: String },
    #[error("clip `{uid}` is not in the dataset at {path}")]
    NoSuchClip { uid: String, path: PathBuf },
    #[error("no video for `{video}`: pass --video, or build the dataset again so that sources.json names it")]
    NoVideo { video: String },
    #[error(transparent)]
    Decode(#[from] crate::decode::DecodeError),
    #[error("cannot write {path}: {message}")]
    Write { path: PathBuf, message: String },
}

/// A hand as read back for drawing.
#[derive(Debug, Clone)]
pub struct DrawnHand {
    pub is_right: bool,
    pub box_center: [f32; 2],
    pub box_size: f32,
    pub keypoints: Vec<[f32; 2]>,
}

#[derive(Debug, Clone)]
pub struct ClipView {
    pub video_id: String,
    pub vid_w: u32,
    pub vid_h: u32,
    pub frames: Vec<(i64, f64, Vec<DrawnHand>)>,
}

fn shard_paths(dataset: &Path) -> Result<Vec<PathBuf>, PreviewError> {
    let data = dataset.join("data");
    let rd = std::fs::read_dir(&data).map_err(|e| PreviewError::Dataset {
        path: data.clone(),
        message: e.to_string(),
    })?;
    let mut v: Vec<PathBuf> = rd
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.extension().is_some_and(|e| e == "parquet")
                && !p.file_name().unwrap().to_string_lossy().starts_with('.')
        })
        .collect();
    v.sort();
    Ok(v)
}

/// Finds a clip's row in the dataset's shards.
pub fn read_clip(dataset: &Path, uid: &str) -> Result<ClipView, PreviewError> {
    for path in shard_paths(dataset)? {
        let bad = |m: String| PreviewError::Dataset {
            path: path.clone(),
            message: m,
        };
        let f = std::fs::File::open(&path).map_err(|e| bad(e.to_string()))?;
        let reader = ParquetRecordBatchReaderBuilder::try_new(f)
            .and_then(|b| b.build())
            .map_err(|e| bad(e.to_string()))?;
        for batch in reader {
            let batch = batch.map_err(|e| bad(e.to_string()))?;
            let uids = batch
                .column_by_name("uid")
                .ok_or_else(|| bad("no uid column".into()))?
                .as_string::<i32>();
            let Some(row) = (0..uids.len()).find(|&i| uids.value(i) == uid) else {
                continue;
            };
            let col = |n: &str| {
                batch
                    .column_by_name(n)
                    .ok_or_else(|| bad(format!("no {n} column")))
            };
            let video_id = col("video_id")?.as_string::<i32>().value(row).to_owned();
            let vid_w = col("vid_w")?.as_primitive::<Int32Type>().value(row) as u32;
            let vid_h = col("vid_h")?.as_primitive::<Int32Type>().value(row) as u32;
            let ann = col("annotation")?.as_list::<i32>().value(row);
            let fr = ann.as_struct();
            let idx = fr
                .column_by_name("frame_index")
                .unwrap()
                .as_primitive::<Int64Type>();
            let ts = fr
                .column_by_name("timestamp")
                .unwrap()
                .as_primitive::<Float64Type>();
            let hands = fr.column_by_name("hands").unwrap().as_list::<i32>();
            let mut frames = Vec::new();
            for i in 0..fr.len() {
                let h = hands.value(i);
                let h = h.as_struct();
                let right = h.column_by_name("is_right").unwrap().as_boolean();
                let center = h.column_by_name("box_center").unwrap().as_fixed_size_list();
                let size = h
                    .column_by_name("box_size")
                    .unwrap()
                    .as_primitive::<Float32Type>();
                let kp = h
                    .column_by_name("keypoints_2d")
                    .unwrap()
                    .as_fixed_size_list();
                let drawn = (0..h.len())
                    .map(|j| {
                        let c = center.value(j);
                        let c = c.as_primitive::<Float32Type>();
                        let k = kp.value(j);
                        let k = k.as_primitive::<Float32Type>();
                        DrawnHand {
                            is_right: right.value(j),
                            box_center: [c.value(0), c.value(1)],
                            box_size: size.value(j),
                            keypoints: (0..21)
                                .map(|q| [k.value(2 * q), k.value(2 * q + 1)])
                                .collect(),
                        }
                    })
                    .collect();
                frames.push((idx.value(i), ts.value(i), drawn));
            }
            return Ok(ClipView {
                video_id,
                vid_w,
                vid_h,
                frames,
            });
        }
    }
    Err(PreviewError::NoSuchClip {
        uid: uid.to_owned(),
        path: dataset.to_path_buf(),
    })
}

/// Draws one hand onto a frame.
pub fn draw_hand(img: &mut RgbImage, h: &DrawnHand) {
    let color = if h.is_right { RIGHT } else { LEFT };
    let r = h.box_size / 2.0;
    let (cx, cy) = (h.box_center[0], h.box_center[1]);
    draw_rect(img, cx - r, cy - r, cx + r, cy + r, color, 1);
    for (a, b) in BONES {
        draw_line(
            img,
            (h.keypoints[a][0], h.keypoints[a][1]),
            (h.keypoints[b][0], h.keypoints[b][1]),
            color,
            1,
        );
    }
    for p in &h.keypoints {
        fill_square(
            img,
            p[0].round() as i64,
            p[1].round() as i64,
            2,
            Rgb([255, 255, 255]),
        );
    }
}

/// The video path recorded for a video at build time.
pub fn recorded_video(dataset: &Path, video: &str) -> Option<PathBuf> {
    let text = std::fs::read_to_string(dataset.join("sources.json")).ok()?;
    let map: std::collections::BTreeMap<String, PathBuf> = serde_json::from_str(&text).ok()?;
    map.get(video).cloned()
}

/// Decodes the clip's frames (at the annotation size) and lays them out with the hands drawn.
pub fn contact_sheet(view: &ClipView, video: &Path) -> Result<RgbImage, PreviewError> {
    let mut dec = Decoder::open(video, view.vid_w.min(view.vid_h), 1)?;
    let targets: Vec<(f64, usize)> = view
        .frames
        .iter()
        .enumerate()
        .map(|(i, f)| (f.1, i))
        .collect();
    let start = targets.first().map_or(0.0, |t| t.0);
    let end = targets.last().map_or(0.0, |t| t.0);
    let mut images: Vec<Option<RgbImage>> = vec![None; view.frames.len()];
    sample(
        &mut dec,
        &[Segment {
            start: (start - 1.0).max(0.0),
            end,
            targets,
        }],
        &mut |ev| {
            if let Event::Pick { frame, ids } = ev {
                for &i in ids {
                    images[i] = Some(frame.image.clone());
                }
            }
        },
    )?;
    let (w, h) = dec.out_size();
    let th = ((TILE_WIDTH as f64) * h as f64 / w as f64).round() as u32;
    let rows = (view.frames.len() as u32).div_ceil(COLUMNS);
    let mut sheet = RgbImage::from_pixel(
        TILE_WIDTH * COLUMNS,
        th.max(1) * rows.max(1),
        Rgb([24, 24, 24]),
    );
    for (i, (img, (_, _, hands))) in images.into_iter().zip(&view.frames).enumerate() {
        let mut img = img.unwrap_or_else(|| RgbImage::from_pixel(w, h, Rgb([64, 0, 0])));
        for hand in hands {
            draw_hand(&mut img, hand);
        }
        let tile = image::imageops::resize(
            &img,
            TILE_WIDTH,
            th.max(1),
            image::imageops::FilterType::Triangle,
        );
        image::imageops::replace(
            &mut sheet,
            &tile,
            ((i as u32 % COLUMNS) * TILE_WIDTH) as i64,
            ((i as u32 / COLUMNS) * th) as i64,
        );
    }
    Ok(sheet)
}

pub fn preview(
    dataset: &Path,
    uid: &str,
    video: Option<&Path>,
    output: &Path,
) -> Result<(), PreviewError> {
    let view = read_clip(dataset, uid)?;
    let video = match video {
        Some(v) => v.to_path_buf(),
        None => recorded_video(dataset, &view.video_id).ok_or_else(|| PreviewError::NoVideo {
            video: view.video_id.clone(),
        })?,
    };
    let sheet = contact_sheet(&view, &video)?;
    let mut png = Vec::new();
    sheet
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| PreviewError::Write {
            path: output.to_path_buf(),
            message: e.to_string(),
        })?;
    crate::atomic::write_file(output, &png).map_err(|e| PreviewError::Write {
        path: output.to_path_buf(),
        message: e.to_string(),
    })
}
