//! The dataset card (`README.md`): YAML front matter the Hub and `datasets` read (`configs` with
//! `data_files` per split, `dataset_info.features` generated from the Arrow schema, split sizes,
//! licence, task categories, size category) and a body with the counts (clips, frames, hands, dropped
//! by reason) and the provenance (model sha256s, code version, config). Deterministic: no clock.

use super::shard::ShardInfo;
use arrow::datatypes::{DataType, Field, Schema};
use serde::Serialize;
use serde_norway::Value;
use std::collections::BTreeMap;
use std::fmt::Write;

/// What the card counts; the same numbers the build summary prints.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Counts {
    pub clips: BTreeMap<String, u64>,
    pub frames: u64,
    pub frames_with_hands: u64,
    pub hands: u64,
    pub right_hands: u64,
    pub left_hands: u64,
    pub videos: u64,
    pub dropped: BTreeMap<String, u64>,
    /// Hands removed (only `max_hands`: more hands on a frame than `[place] max_hands_per_frame`).
    pub hands_dropped: BTreeMap<String, u64>,
    /// Hands kept with their 3D fields null, by the filter that rejected the 3D.
    pub hands_rejected: BTreeMap<String, u64>,
    /// Hands with 3D placed in the camera frame.
    pub hands_placed: u64,
    pub reprojection: Option<ReprojectionStats>,
}

/// Reprojection error distribution over the placed hands (px).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ReprojectionStats {
    pub median_px: f64,
    pub p90_px: f64,
    pub mean_px: f64,
    pub hands: u64,
}

/// Where the data came from.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Provenance {
    pub code_version: String,
    /// The reconstruct mode that made the 3D columns: `hamer`, `world-landmarks` or `off`.
    pub mode: String,
    pub detector: String,
    pub models: BTreeMap<String, String>,
    pub track_scope: String,
    /// The config file's name (its folder stays on the builder's machine).
    pub config_file: String,
    pub config_sha256: String,
    pub config: String,
}

/// What the card says about the data's origin and terms: from `[output]` and the inputs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct About {
    /// The source videos are Ego4D's: its licence binds the data.
    pub ego4d: bool,
    pub license: String,
    pub license_name: Option<String>,
    pub license_link: Option<String>,
    pub description: Option<String>,
    pub citation: Option<String>,
    pub tags: Vec<String>,
}

impl About {
    /// From the config, with Ego4D detected from the video ids unless the config says.
    pub fn new<'v>(cfg: &crate::config::OutputConfig, mut video_ids: impl Iterator<Item = &'v str>) -> About {
        let ego4d = cfg.ego4d.unwrap_or_else(|| video_ids.any(is_ego4d_uid));
        let (license, license_name, license_link) = match (&cfg.license, ego4d) {
            (Some(l), _) => (l.clone(), cfg.license_name.clone(), cfg.license_link.clone()),
            (None, true) => (
                "other".to_owned(),
                Some("ego4d-license".to_owned()),
                Some(cfg.license_link.clone().unwrap_or_else(|| LICENSE_LINK.to_owned())),
            ),
            (None, false) => ("unknown".to_owned(), cfg.license_name.clone(), cfg.license_link.clone()),
        };
        About {
            ego4d,
            license,
            license_name,
            license_link,
            description: cfg.description.clone(),
            citation: cfg.citation.clone(),
            tags: cfg.tags.clone(),
        }
    }

    fn terms(&self) -> String {
        if self.ego4d && self.license == "other" && self.license_name.as_deref() == Some("ego4d-license") {
            return "The source videos are Ego4D's: their licence (the Ego4D licence agreement) binds every use of this data.".into();
        }
        let link = self.license_link.as_deref().map(|l| format!(" ({l})")).unwrap_or_default();
        let ego4d = if self.ego4d { " The source videos are Ego4D's: the Ego4D licence agreement binds every use of them." } else { "" };
        match self.license.as_str() {
            "unknown" => {
                format!("The licence of the source videos is not stated{link}: set `[output] license` in the build config.{ego4d}")
            }
            "other" => format!("Licence: {}{link}.{ego4d}", self.license_name.as_deref().unwrap_or("other")),
            l => format!("Licence: `{l}`{link}.{ego4d}"),
        }
    }
}

/// Whether a video id has Ego4D's form: a lowercase or uppercase UUID (`8-4-4-4-12` hex digits).
pub fn is_ego4d_uid(id: &str) -> bool {
    let b = id.as_bytes();
    b.len() == 36 && b.iter().enumerate().all(|(i, c)| if [8, 13, 18, 23].contains(&i) { *c == b'-' } else { c.is_ascii_hexdigit() })
}

pub struct CardInput<'a> {
    pub name: &'a str,
    pub about: &'a About,
    pub splits: &'a [(String, Vec<ShardInfo>)],
    pub counts: &'a Counts,
    pub provenance: &'a Provenance,
}

fn dtype_name(t: &DataType) -> Option<&'static str> {
    Some(match t {
        DataType::Utf8 | DataType::LargeUtf8 => "string",
        DataType::Float32 => "float32",
        DataType::Float64 => "float64",
        DataType::Int32 => "int32",
        DataType::Int64 => "int64",
        DataType::Boolean => "bool",
        _ => return None,
    })
}

/// A YAML mapping with its keys in the order given (`datasets` reads a feature's kind from its first key).
fn map(pairs: Vec<(&str, Value)>) -> Value {
    Value::Mapping(pairs.into_iter().map(|(k, v)| (Value::from(k), v)).collect())
}

fn seq(items: impl IntoIterator<Item = Value>) -> Value {
    Value::Sequence(items.into_iter().collect())
}

/// `datasets`' feature description of a list of fields (the form `Features._to_yaml_list` writes).
fn features_value(fields: &[std::sync::Arc<Field>]) -> Value {
    seq(fields.iter().map(|f| {
        let mut pairs = vec![("name", Value::from(f.name().as_str()))];
        pairs.extend(feature_type(f.data_type()));
        map(pairs)
    }))
}

fn feature_type(t: &DataType) -> Vec<(&'static str, Value)> {
    match t {
        DataType::List(item) | DataType::LargeList(item) => match item.data_type() {
            DataType::Struct(fs) => vec![("list", features_value(fs))],
            other => vec![("list", Value::from(dtype_name(other).unwrap_or("string")))],
        },
        DataType::FixedSizeList(item, n) => {
            vec![("list", Value::from(dtype_name(item.data_type()).unwrap_or("float32"))), ("length", Value::from(*n))]
        }
        DataType::Struct(fs) => vec![("struct", features_value(fs))],
        other => vec![("dtype", Value::from(dtype_name(other).unwrap_or("string")))],
    }
}

fn size_category(n: u64) -> &'static str {
    match n {
        0..1_000 => "n<1K",
        1_000..10_000 => "1K<n<10K",
        10_000..100_000 => "10K<n<100K",
        100_000..1_000_000 => "100K<n<1M",
        _ => "1M<n<10M",
    }
}

/// What each column holds, with units and pixel frames, so the card stands alone.
const COLUMNS: &str = "
## Columns

One row per 3-second clip. Pixel quantities are in the annotation frame (`vid_w x vid_h`, x right,
y down, pixel centres at integers); 3D quantities are in metres in the camera frame (x right, y down,
z forward).

| column | type | meaning |
|---|---|---|
| `uid`, `video_id` | string | clip id (from the caption row), Ego4D video uid |
| `start_second`, `end_second` | float32, s | the caption row's times (float32, as in the EgoHaFL release) |
| `clip_start`, `clip_end` | float64, s | the annotated window (16 frames at the centres of 16 equal segments) |
| `caption`, `sentences` | string, list<string> | the caption's sentences joined, and as a list |
| `fx`, `fy`, `cx`, `cy` | float32, px of the annotation frame | the K the 3D was placed with (`intrinsics_source` says which): `keypoints_3d + camera_t` projected with it land on `keypoints_2d` |
| `vid_w`, `vid_h` | int32, px | the annotation frame |
| `intrinsics_source` | string | `egovid:overlap:CLIP`, `egovid:nearest:CLIP`, `clip_list` (the released list's K), `fallback:hfovN` (a pinhole of N degrees horizontal field of view), `fallback:hamer-focal`, `none` |
| `intrinsics_cost` | float32, null | the EgoVid clip's pose-fit cost (`cost.txt`, lower is better) when its K was used |
| `annotation` | list of 16 frames | `frame_index`, `timestamp` (s, the decoded frame, within half a frame of the plan), `hands` |

Per hand: `is_right` (bool, a physical right hand), `score` (presence, 0..1), `handedness` (P(right)),
`box_center` (2, px) and `box_size` (px) of HaMeR's square crop, `keypoints_2d` (42 = 21 x (x, y), px,
OpenPose order), `camera_t` (3, m: the hand's translation, the trajectory), `mano_params`
(`global_orient` 1x3x3, `hand_pose` 15x3x3 rotation matrices row-major, `betas` 10), `keypoints_3d`
(63 = 21 x (x, y, z), m, camera axes, not translated: `keypoints_3d + camera_t` are the joints in the
camera frame), `reprojection_error` (px), `rejection` (why the 3D fields are null although 3D was asked
for: `not_reconstructed`, `non_finite`, `placement_failed`, `behind_camera`, `depth_window`; the 2D
fields are always kept).
";

pub const CITATION: &str = "@inproceedings{liu2026sfhand,\n  title     = {SFHand: Learning Embodied Manipulation by Streaming Egocentric 3D Hand Forecasting},\n  author    = {Liu, Ruicong and Huang, Yifei and Ouyang, Liangyang and Kang, Caixin and Sato, Yoichi},\n  booktitle = {Proceedings of the IEEE/CVF Conference on Computer Vision and Pattern Recognition (CVPR)},\n  year      = {2026}\n}";

/// The Ego4D licence the source videos (and so this data) are bound by.
pub const LICENSE_LINK: &str = "https://ego4ddataset.com/ego4d-license/";

/// The card's YAML front matter, through a YAML serializer (any name, quote or unicode is escaped).
fn front_matter(input: &CardInput, schema: &Schema) -> String {
    let total: u64 = input.counts.clips.values().sum();
    let mut tags = vec!["egocentric", "hands", "trajectory-forecasting"];
    if input.about.ego4d {
        tags.push("ego4d");
    }
    match input.provenance.mode.as_str() {
        "hamer" => tags.extend(["3d-hand-pose", "mano"]),
        "world-landmarks" => tags.push("3d-hand-pose"),
        _ => tags.push("2d-hand-pose"),
    }
    let live: Vec<&(String, Vec<ShardInfo>)> = input.splits.iter().filter(|(_, s)| !s.is_empty()).collect();
    let data_files = seq(live
        .iter()
        .map(|(split, _)| map(vec![("split", Value::from(split.as_str())), ("path", Value::from(format!("data/{split}-*")))])));
    let splits = seq(live.iter().map(|(split, shards)| {
        map(vec![
            ("name", Value::from(split.as_str())),
            ("num_bytes", Value::from(shards.iter().map(|s| s.bytes).sum::<u64>())),
            ("num_examples", Value::from(shards.iter().map(|s| s.rows).sum::<u64>())),
        ])
    }));
    let download: u64 = live.iter().flat_map(|(_, s)| s.iter()).map(|s| s.bytes).sum();
    for t in &input.about.tags {
        if !tags.contains(&t.as_str()) {
            tags.push(t);
        }
    }
    let strs = |v: &[&str]| seq(v.iter().map(|s| Value::from(*s)));
    let a = input.about;
    let mut pairs = vec![("license", Value::from(a.license.as_str()))];
    pairs.extend(a.license_name.as_deref().map(|n| ("license_name", Value::from(n))));
    pairs.extend(a.license_link.as_deref().map(|l| ("license_link", Value::from(l))));
    pairs.extend([
        ("pretty_name", Value::from(input.name)),
        ("language", strs(&["en"])),
        ("task_categories", strs(&["robotics", "keypoint-detection", "video-text-to-text"])),
        ("tags", strs(&tags)),
        ("size_categories", strs(&[size_category(total)])),
    ]);
    pairs.extend([
        ("configs", seq([map(vec![("config_name", Value::from("default")), ("data_files", data_files)])])),
        (
            "dataset_info",
            map(vec![
                ("features", features_value(schema.fields())),
                ("splits", splits),
                ("download_size", Value::from(download)),
                ("dataset_size", Value::from(download)),
            ]),
        ),
    ]);
    serde_norway::to_string(&map(pairs)).expect("the card's metadata serialises to YAML")
}

/// The card's counts: clips per split, frames and hands, and the reasons anything was rejected or dropped.
fn counts_section(y: &mut String, c: &Counts, mode: &str) {
    y.push_str("## Counts\n\n| | value |\n|---|---|\n");
    for (split, n) in &c.clips {
        let _ = writeln!(y, "| clips ({split}) | {n} |");
    }
    let _ = writeln!(y, "| videos | {} |\n| annotated frames | {} |\n| frames with a hand | {} |\n| hands | {} |\n| right hands | {} |\n| left hands | {} |", c.videos, c.frames, c.frames_with_hands, c.hands, c.right_hands, c.left_hands);
    if mode != "detect-only" {
        let _ = writeln!(y, "| hands with 3D | {} |", c.hands_placed);
    }
    if let Some(e) = &c.reprojection {
        let _ = writeln!(
            y,
            "| reprojection error, median (px) | {} |\n| reprojection error, p90 (px) | {} |\n| reprojection error, mean (px) | {} |",
            e.median_px, e.p90_px, e.mean_px
        );
    }
    if !c.hands_rejected.is_empty() {
        y.push_str("\nHands kept with their 3D rejected (2D fields kept, 3D fields null, the reason in `rejection`):\n\n| reason | hands |\n|---|---|\n");
        for (r, n) in &c.hands_rejected {
            let _ = writeln!(y, "| `{r}` | {n} |");
        }
    }
    if !c.hands_dropped.is_empty() {
        y.push_str("\nHands removed (more on a frame than `max_hands_per_frame`), by reason:\n\n| reason | hands |\n|---|---|\n");
        for (r, n) in &c.hands_dropped {
            let _ = writeln!(y, "| `{r}` | {n} |");
        }
    }
    if !c.dropped.is_empty() {
        y.push_str("\nClips dropped, by reason:\n\n| reason | clips |\n|---|---|\n");
        for (r, n) in &c.dropped {
            let _ = writeln!(y, "| `{r}` | {n} |");
        }
    }
}

pub fn render(input: &CardInput, schema: &Schema) -> String {
    let mut y = String::new();
    y.push_str("---\n");
    y.push_str(&front_matter(input, schema));
    y.push_str("---\n\n");

    let c = input.counts;
    let p = input.provenance;
    let _ = writeln!(y, "# {}\n", input.name);
    let a = input.about;
    let source = if a.ego4d { "from Ego4D" } else { "from the videos named in the provenance below" };
    let default = format!(
        "Egocentric 3-second clips {source}, each with one fine-grained caption and per-frame hand annotations on 16 \
evenly spread frames, in the layout of EgoHaFL (*SFHand: Learning Embodied Manipulation by Streaming Egocentric 3D \
Hand Forecasting*, CVPR 2026). Built with egohafl from the videos, captions and intrinsics named in the provenance \
below. One row per clip; the columns are described below and in egohafl's `docs/format.md`."
    );
    let _ = writeln!(y, "{}\n\n{}\n", a.description.as_deref().map(str::trim).unwrap_or(&default), a.terms());
    let _ = writeln!(y, "**Mode: `{}`.** {}\n", p.mode, match p.mode.as_str() {
        "detect-only" => "Hands come from the 2D detector only: `camera_t`, `mano_params` and `keypoints_3d` are null.",
        "world-landmarks" => "No MANO: `keypoints_3d` are MediaPipe's world landmarks (metres), rotated into camera axes by a rotation + translation fit (PnP) on the 2D keypoints under each clip's K, and `camera_t` is the fitted translation; `mano_params` are null.",
        _ => "Hands carry HaMeR's MANO parameters, 3D joints and metric `camera_t` computed with each clip's K.",
    });
    counts_section(&mut y, c, p.mode.as_str());
    y.push_str(COLUMNS);
    y.push_str("\n## Provenance\n\n");
    let _ = writeln!(y, "- egohafl {}\n- hand detector: {} (track scope `{}`)", p.code_version, p.detector, p.track_scope);
    for (name, sha) in &p.models {
        // HaMeR's id covers its graph and every external data file it names: not one file's sha256.
        let what = if name.starts_with("hamer: ") { "id (sha256 over the graph and its external data files)" } else { "sha256" };
        let _ = writeln!(y, "- `{name}` {what} `{sha}`");
    }
    let _ = writeln!(
        y,
        "- build config `{}` (file sha256 `{}`; as parsed, with paths relative to the config's folder and paths outside it reduced to their names):\n\n```toml\n{}\n```\n",
        p.config_file,
        p.config_sha256,
        p.config.trim_end()
    );
    y.push_str("## Files\n\n| file | rows | bytes | sha256 |\n|---|---|---|---|\n");
    for (_, shards) in input.splits {
        for s in shards {
            let _ = writeln!(y, "| `{}` | {} | {} | `{}` |", s.path, s.rows, s.bytes, s.sha256);
        }
    }
    y.push_str("\n## Citation\n\n```bibtex\n");
    if let Some(c) = &a.citation {
        let _ = writeln!(y, "{}\n", c.trim());
    }
    let _ = writeln!(y, "{CITATION}\n```");
    y
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn features_follow_datasets_yaml() {
        let schema = crate::dataset::schema::schema();
        let s = serde_norway::to_string(&features_value(schema.fields())).unwrap();
        // `datasets` reads a feature's kind from its first key after `name`: `list` before `length`.
        assert!(s.contains("- name: box_center\n      list: float32\n      length: 2\n"), "{s}");
        assert!(s.contains("- name: annotation\n  list:\n  - name: frame_index\n    dtype: int64\n"), "{s}");
        assert!(s.contains("- name: mano_params\n      struct:\n      - name: global_orient\n"), "{s}");
        assert!(s.contains("- name: sentences\n  list: string\n"), "{s}");
    }

    #[test]
    fn size_categories_match_the_hub() {
        assert_eq!(size_category(10), "n<1K");
        assert_eq!(size_category(247_000), "100K<n<1M");
    }
}
