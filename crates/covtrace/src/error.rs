//! The library's error: a message and, where known, the scene file and line it concerns.
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Where in a scene description something was written.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SourceLoc {
    pub file: Arc<PathBuf>,
    pub line: u32,
    pub col: u32,
}

impl fmt::Display for SourceLoc {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}:{}", self.file.display(), self.line, self.col)
    }
}

#[derive(Clone, Debug)]
pub struct Error {
    pub loc: Option<SourceLoc>,
    pub msg: String,
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub fn new(msg: impl Into<String>) -> Error {
        Error { loc: None, msg: msg.into() }
    }
    pub fn at(loc: &SourceLoc, msg: impl Into<String>) -> Error {
        Error { loc: Some(loc.clone()), msg: msg.into() }
    }
    /// An I/O failure on `path`.
    pub fn io(path: &Path, e: &std::io::Error) -> Error {
        Error::new(format!("{}: {}", path.display(), e))
    }
    /// Attach a location if the error has none yet.
    pub fn with_loc(mut self, loc: &SourceLoc) -> Error {
        if self.loc.is_none() {
            self.loc = Some(loc.clone());
        }
        self
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.loc {
            Some(l) => write!(f, "{}: {}", l, self.msg),
            None => write!(f, "{}", self.msg),
        }
    }
}

impl std::error::Error for Error {}

/// Shorthand for `Err(Error::new(format!(..)))`.
#[macro_export]
macro_rules! bail {
    ($($arg:tt)*) => { return Err($crate::error::Error::new(format!($($arg)*))) };
}
