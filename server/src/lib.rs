//! The wheelgrid server: the imperative shell around `wheelgrid-core`.
//!
//! The binary `wheelgrid` only parses its command line ([`cli`]) and calls in here.
#![warn(missing_docs)]

pub mod calibrate;
pub mod cli;
pub mod demo;
