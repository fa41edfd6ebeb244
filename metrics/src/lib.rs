//! Analysis of a run, shared by the benchmarks and the summaries: percentiles of a sample
//! ([`stats`]) and the follow lag between a commanded and a followed path ([`lag`]). Pure
//! functions over plain values; no I/O.
#![warn(missing_docs)]

pub mod lag;
pub mod stats;
