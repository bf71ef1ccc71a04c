//! # lcmgen
//!
//! A small generator for the LCM type language, in the spirit of lcm-gen:
//! it parses `package`, `struct`, `const`, every primitive type, fixed and
//! variable-length (and multi-dimensional) arrays, strings and nested
//! types; computes fingerprints exactly as lcm-gen does; and emits Rust
//! structs with encode, decode and serde derives against `lcm-codec`.
//! Generated code is produced at build time and never committed.
#![warn(missing_docs)]

pub mod ast;
pub mod hash;
pub mod parse;
pub mod rust;

use std::path::Path;

/// Why generation failed.
#[derive(Debug, thiserror::Error)]
pub enum GenError {
    /// A syntax or semantic error in a `.lcm` file.
    #[error("{file}:{line}: {msg}")]
    Parse {
        /// File.
        file: String,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        msg: String,
    },
    /// A member names a type that no file defines.
    #[error("unknown type {0}")]
    UnknownType(String),
    /// Two files define the same type.
    #[error("type {0} is defined twice")]
    Duplicate(String),
    /// A file could not be read.
    #[error("{0}: {1}")]
    Io(String, std::io::Error),
}

/// Parse every `.lcm` file in `dir` (sorted by name).
pub fn parse_dir(dir: &Path) -> Result<Vec<ast::Struct>, GenError> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .map_err(|e| GenError::Io(dir.display().to_string(), e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "lcm"))
        .collect();
    files.sort();
    let mut out = Vec::new();
    for f in files {
        let name = f.display().to_string();
        let text = std::fs::read_to_string(&f).map_err(|e| GenError::Io(name.clone(), e))?;
        out.extend(parse::parse(&text, &name)?);
    }
    Ok(out)
}

/// Parse `dir` and generate Rust for it, rooted at `root`.
pub fn generate_dir(dir: &Path, root: &str) -> Result<String, GenError> {
    rust::generate(&parse_dir(dir)?, root)
}
