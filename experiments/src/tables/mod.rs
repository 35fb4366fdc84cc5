//! The paper's tables from evaluated runs: [`paper`] (its columns and published rows),
//! [`table1`], [`table2`] (with Table A1), [`a2`], [`a3`], rows over training seeds ([`seeds`]), the `s2a tables` command over them
//! ([`command`]) and Table A4's own stage, `s2a blending` ([`a4`]).

pub mod a2;
pub mod a3;
pub mod a4;
pub mod command;
pub mod paper;
pub mod seeds;
pub mod table1;
pub mod table2;
