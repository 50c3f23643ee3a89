//! The commands that work with a built dataset folder, after the pipeline: [`hub`] (`upload`: the
//! folder to a Hugging Face dataset repository), [`export`] (the layout SFHand's training code reads),
//! [`preview`] (one clip as a picture), [`compare`] (two datasets clip by clip) and [`report`] (a
//! dataset's quality as a page). Each reads the dataset through [`crate::dataset::read`], the reader
//! that decodes into the writer's own row types, and none changes the dataset it reads, except
//! `report --card`, which adds its figure and a section to the card.

pub mod compare;
pub mod export;
pub mod hub;
pub mod list;
pub mod preview;
pub mod report;
