//! zonal-compare as a library: the error measures of an image against a reference
//! ([`metrics`]), shared by the `zonal-compare` binary and the pipeline-vs-reference bench.
pub mod metrics;
