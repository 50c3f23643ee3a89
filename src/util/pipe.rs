//! pipe: what a closed stdout does. Rust starts every program with SIGPIPE ignored, so a write to a
//! pipe whose reader has gone (`egohafl status --all | head -1`) fails, and `println!` turns that failure
//! into a panic (exit 101, "failed printing to stdout"). egohafl's commands print through `println!`,
//! so the process takes SIGPIPE's default instead, as any Unix filter does: it ends quietly when its
//! reader does. Sockets are not affected: the standard library (and so the Hub client) writes to them
//! with `MSG_NOSIGNAL`, and a closed connection stays an error it handles.

/// Restores SIGPIPE's default action (call first thing in `main`, before any thread starts).
pub fn end_quietly_when_stdout_closes() {
    // SAFETY: setting a signal's disposition to its default, before other threads exist.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
