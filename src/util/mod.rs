//! Utilities the stages share, owning no stage of their own: whole-or-nothing file writes
//! ([`atomic`]), an external sort of byte records ([`extsort`]), Python pickles for SFHand's exports ([`pickle`]), MediaPipe's and OpenCV's image warps
//! ([`image_ops`]), the fault tests' stopping points ([`failpoint`]) and what an id read from data may be
//! and the path it may name ([`ids`]), a closed stdout ending the process quietly ([`pipe`]),
//! the one redaction layer for secrets ([`secrets`]), the folders a command may not write ([`places`]) and bounded
//! reads of small files ([`fs`]), Parquet footers held to per-row caps before a page is read ([`pqguard`]), and progress bars whose
//! pieces settle their estimates ([`progress`]).

pub mod atomic;
pub mod error;
pub mod extsort;
pub mod failpoint;
pub mod fileid;
pub mod fs;
pub mod hash;
pub mod ids;
pub mod image_ops;
pub mod pickle;
pub mod pipe;
pub mod places;
pub mod pqguard;
pub mod progress;
pub mod secrets;
pub mod spool;
