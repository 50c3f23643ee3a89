//! startup: what the process sets before any thread starts, so that every command behaves the same
//! whatever the environment: a closed stdout ends it quietly, tokens are read by egohafl alone (with a
//! cap), ONNX Runtime writes nothing outside the output, and an upload's memory is bounded by its
//! largest shard.

/// Called first in `main`, before any thread starts (it sets environment variables).
pub fn prepare_process() {
    // `egohafl status | head -1`: end quietly when the reader goes, never a panic (exit 101).
    crate::util::pipe::end_quietly_when_stdout_closes();
    // Ctrl-C: a line saying what to do, and the shell's status for it (130).
    let handler = on_interrupt as extern "C" fn(libc::c_int);
    unsafe { libc::signal(libc::SIGINT, handler as libc::sighandler_t) };
    // Tokens read with a cap, by egohafl alone.
    crate::util::secrets::own_token_resolution();
    // ONNX Runtime keeps a device id and an event store under `$HOME/.cache/Microsoft/` unless this is
    // set (its telemetry switch alone does not stop that), and egohafl writes nothing outside its output
    // and work directory.
    if std::env::var_os("ORT_DISABLE_TELEMETRY").is_none() {
        std::env::set_var("ORT_DISABLE_TELEMETRY", "1");
    }
    // An upload's memory bounded by its largest shard, not by how many there are (see the constant).
    use crate::publish::hub::{XET_FILE_INGESTION, XET_FILE_INGESTION_ENV};
    if std::env::var_os(XET_FILE_INGESTION_ENV).is_none() {
        std::env::set_var(XET_FILE_INGESTION_ENV, XET_FILE_INGESTION);
    }
}

/// The status a command interrupted by Ctrl-C (SIGINT) exits with, as a shell reports it.
pub const EXIT_INTERRUPTED: i32 = 130;

/// SIGINT: says so and ends at once (only async-signal-safe calls). Everything egohafl writes is
/// written under a temporary name and renamed, so nothing half-written is left in place; the next run
/// removes the temporaries and resumes from the cache.
extern "C" fn on_interrupt(_: libc::c_int) {
    const MSG: &[u8] = b"\ninterrupted: run the same command to resume (what was done is kept)\n";
    unsafe {
        libc::write(2, MSG.as_ptr().cast(), MSG.len());
        libc::_exit(EXIT_INTERRUPTED);
    }
}
