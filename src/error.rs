//! The one error type of the crate.

use std::path::{Path, PathBuf};

/// Everything that can go wrong in the pipeline.
///
/// Input problems name the file and, where known, the line or record; the CLI prints the
/// `Display` form as its one-line error message.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The file could not be opened or read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The file was read but its content is not a mesh we can use.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong, with a line or record number where there is one.
        message: String,
    },
    /// The mesh was read but is unfit for the requested computation.
    #[error("{context}: {message}")]
    InvalidMesh {
        /// The mesh's file name, or a description of a generated mesh.
        context: String,
        /// What is wrong and what can be done.
        message: String,
    },
    /// A request that cannot be met (k larger than the mesh, bad parameter, ...).
    #[error("{0}")]
    InvalidRequest(String),
    /// The mesh has too few vertices for what was asked (k, or the eigenpairs a small t needs).
    #[error("{0}")]
    TooSmall(String),
    /// A numerical failure (factorisation, non-convergence).
    #[error("{0}")]
    Numerical(String),
    /// The request needs more memory than the machine has available (refused before
    /// anything was allocated).
    #[error("{0}")]
    OutOfMemory(String),
    /// The work was cancelled (Ctrl-C, or a front end's cancellation flag).
    #[error("interrupted")]
    Interrupted,
    /// The GPU (or its driver) is missing, too small, or failed mid-run.
    #[error("GPU: {0}")]
    Device(String),
    /// An output could not be written.
    #[error("{path}: cannot write: {source}")]
    Write {
        /// The output file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
}

impl Error {
    pub(crate) fn parse(path: &Path, message: impl Into<String>) -> Self {
        Error::Parse {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }

    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn write(path: &Path, source: std::io::Error) -> Self {
        Error::Write {
            path: path.to_path_buf(),
            source,
        }
    }

    /// Process exit code the CLI uses for this error: 3 for bad input (the file or the mesh),
    /// 4 for requests that cannot be met, 5 for GPU trouble (no adapter, out of memory, device
    /// lost: `--backend cpu` is the way out), 130 when interrupted, 1 for everything else. (2 is clap's usage error.)
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Io { .. } | Error::Parse { .. } | Error::InvalidMesh { .. } => 3,
            Error::InvalidRequest(_) | Error::TooSmall(_) | Error::OutOfMemory(_) => 4,
            Error::Device(_) => 5,
            Error::Numerical(_) | Error::Write { .. } => 1,
            Error::Interrupted => 130,
        }
    }
}

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
