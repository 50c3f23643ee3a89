//! Integration tests: the real `egohafl` binary on real videos, with the real FFmpeg, the real ONNX
//! Runtime and real readers (pyarrow, polars, duckdb, HF `datasets`). One module per topic.
//! Needs `bash .ci/setup.sh` first (sample videos, libonnxruntime, Python readers): `.ci/run` does it.

mod accuracy;
mod bad_inputs;
mod cache_proof;
mod cli;
mod common;
mod damaged;
mod determinism;
mod export;
mod faults;
mod findings;
mod fixture;
mod hostile_hub;
mod incremental;
mod nothing_lost;
mod own_files;
mod probes;
mod publish;
mod readers;
mod reconstruct;
mod report;
mod releases;
mod republish;
mod slurm;
mod streaming;
mod tracking;
mod trust;
mod untrusted;
