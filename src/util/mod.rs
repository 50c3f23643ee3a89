//! Utilities the stages share, owning no stage of their own: whole-or-nothing file writes
//! ([`atomic`]), an external sort of byte records ([`extsort`]), Python pickles for SFHand's exports ([`pickle`]), MediaPipe's and OpenCV's image warps
//! ([`image_ops`]) and the fault tests' stopping points ([`failpoint`]).

pub mod atomic;
pub mod extsort;
pub mod failpoint;
pub mod image_ops;
pub mod pickle;
pub mod spool;
