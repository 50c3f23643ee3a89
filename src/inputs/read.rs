//! read: the inputs stage ([`InputsStage`]): every input a config names (the video list, captions and
//! clip lists, intrinsics, the test list) read into [`ReadInputs`]. Caption rows are not held: they go
//! from their readers into a sort by video on disk ([`super::rows`]), which the plan reads a video at
//! a time. Bad rows are dropped with a problem each; a file that cannot be read at all is an error.

use super::{captions, intrinsics, manifest, InputError, IntrinsicsIndex};
use crate::config::LoadedConfig;
use crate::report::Problem;
use crate::stage::{StageCounters, StageName};
use std::collections::BTreeMap;

/// The inputs of a build, read.
pub struct ReadInputs {
    pub videos: BTreeMap<String, super::VideoEntry>,
    /// The caption rows (captions file and clip lists), sorted by video on disk for the plan.
    pub captions: super::rows::SortedRows,
    /// How many caption rows were read (`captions` is consumed by the plan).
    pub caption_rows: usize,
    pub intrinsics: IntrinsicsIndex,
    pub test_list: Option<std::collections::BTreeSet<String>>,
    pub problems: Vec<Problem>,
}

/// The inputs stage: the files a config names in, their rows out; counts caption rows kept and the
/// rows (of any input) dropped, by reason.
pub struct InputsStage<'a>(pub &'a LoadedConfig);

impl crate::stage::Stage for InputsStage<'_> {
    const NAME: StageName = StageName::Inputs;
    type Input<'i> = ();
    type Output<'i> = ReadInputs;
    type Error = InputError;
    fn run<'i>(&mut self, _: Self::Input<'i>, counters: &mut StageCounters) -> Result<Self::Output<'i>, InputError> {
        let inp = read_inputs(self.0)?;
        counters.kept += inp.caption_rows as u64;
        for p in &inp.problems {
            counters.drop(p.reason, p.clips);
        }
        Ok(inp)
    }
}

/// Reads every input a config names.
pub fn read_inputs(cfg: &LoadedConfig) -> Result<ReadInputs, InputError> {
    let i = &cfg.config.inputs;
    let (videos, mut problems) = match (&i.manifest, cfg.videos_root()) {
        (Some(m), Some(root)) => manifest::read_manifest(&cfg.resolve(m), &root)?,
        (None, Some(d)) => manifest::read_videos_dir(&d)?,
        (_, None) => unreachable!("validated in LoadedConfig::load"),
    };
    let tmp = std::env::temp_dir();
    let sort_err = |source| InputError::Io { path: tmp.clone(), source };
    let mut sort = super::rows::RowSort::new(&tmp).map_err(sort_err)?;
    let mut failed = None;
    let mut push = |r: captions::CaptionRow| {
        if failed.is_none() {
            failed = sort.push(&r).err();
        }
    };
    if let Some(c) = &i.captions {
        problems.extend(captions::for_each_caption(&cfg.resolve(c), &mut push)?);
    }
    if let Some(lists) = &i.clips {
        // The video ids of each list (one entry a video, not a row): a video in both would put its
        // clips in both splits.
        let mut ids: [std::collections::BTreeSet<String>; 2] = Default::default();
        for (list, test) in [(&lists.train, false), (&lists.test, true)] {
            if let Some(l) = list {
                problems.extend(super::clip_list::for_each_listed(&cfg.resolve(l), test, &mut |r| {
                    let seen = &mut ids[r.listed.as_ref().map_or(test, |l| l.test) as usize];
                    if !seen.contains(&*r.video_id) {
                        seen.insert(r.video_id.to_string());
                    }
                    push(r)
                })?);
            }
        }
        let both: Vec<&String> = ids[0].intersection(&ids[1]).collect();
        let named = lists.test.as_ref().or(lists.train.as_ref());
        if let (false, Some(test)) = (both.is_empty() || i.allow_split_overlap, named) {
            let first: Vec<&str> = both.iter().take(5).map(|s| s.as_str()).collect();
            let message = format!(
                "{} video(s) have clips in both the train and the test list (first: {}): their clips would be in both splits, and the test split would leak into train; remove them from one list, or set `[inputs] allow_split_overlap = true` to keep them",
                both.len(),
                first.join(", ")
            );
            return Err(InputError::Invalid { path: cfg.resolve(test), message });
        }
    }
    if let Some(e) = failed {
        return Err(sort_err(e));
    }
    let caption_rows = sort.len();
    let captions = sort.finish().map_err(sort_err)?;
    let intrinsics = match &i.intrinsics {
        Some(k) => {
            let (mut idx, p) = intrinsics::read_intrinsics(&cfg.resolve(k), i.egovid_max_cost)?;
            problems.extend(p);
            if let Some(m) = &i.egovid_metadata {
                problems.extend(intrinsics::apply_metadata(&mut idx, &cfg.resolve(m))?);
            }
            idx
        }
        None => IntrinsicsIndex::default(),
    };
    let test_list = i.test_list.as_ref().map(|t| super::read_test_list(&cfg.resolve(t))).transpose()?;
    Ok(ReadInputs { videos, captions, caption_rows, intrinsics, test_list, problems })
}
