//! startup: what the process sets before any thread starts, so that every command behaves the same
//! whatever the environment: a closed stdout ends it quietly, tokens are read by egohafl alone (with a
//! cap), ONNX Runtime writes nothing outside the output, and an upload's memory is bounded by its
//! largest shard.

/// Called first in `main`, before any thread starts (it sets environment variables).
pub fn prepare_process() {
    // `egohafl status | head -1`: end quietly when the reader goes, never a panic (exit 101).
    crate::util::pipe::end_quietly_when_stdout_closes();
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
