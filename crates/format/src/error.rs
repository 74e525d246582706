//! The error type of every reader and writer.

use crate::container::Kind;
use std::path::PathBuf;

/// An artifact could not be written or was refused on reading. The message names the file and,
/// for a refused file, the stage that makes it, so the user knows what to rerun.
#[derive(Debug, thiserror::Error)]
#[error("{}: {kind}", path.display())]
pub struct FormatError {
    /// The file concerned.
    pub path: PathBuf,
    /// What went wrong.
    pub kind: FormatErrorKind,
}

/// What went wrong with an artifact.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FormatErrorKind {
    /// The operating system refused a read or write.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The file does not start with zonal's magic bytes.
    #[error("not a zonal artifact (bad magic bytes){}", expected_kind(expected))]
    BadMagic {
        /// The kind the caller wanted (`None` when any kind would do, as for zonal-inspect).
        expected: Option<Kind>,
    },
    /// The file is a zonal artifact of another kind, or of a kind this build does not know.
    #[error("this is a {found} artifact{}", expected_kind(expected))]
    WrongKind {
        /// The kind the caller wanted (`None` when any known kind would do).
        expected: Option<Kind>,
        /// The kind in the file.
        found: String,
    },
    /// The format version is not the one this build reads.
    #[error("format version {found} of {kind}, but this build of zonal reads version {supported}; rerun {} to re-create it", crate::hints::rerun(*kind))]
    WrongVersion {
        /// Kind of artifact.
        kind: Kind,
        /// Version in the file.
        found: u32,
        /// Version this build reads.
        supported: u32,
    },
    /// The byte-order mark is not little-endian.
    #[error("byte-order mark {0:#010x} is not little-endian 0x01020304; the file is foreign or corrupt")]
    ByteOrder(u32),
    /// The file is shorter (or longer) than its header says.
    #[error("file is {actual} bytes but its header says {expected}: truncated or corrupt; rerun {}", crate::hints::rerun(*kind))]
    Truncated {
        /// Kind of artifact.
        kind: Kind,
        /// Length in the header.
        expected: u64,
        /// Length on disk.
        actual: u64,
    },
    /// The artifact was made from other inputs than the ones now given.
    #[error("stale: made from inputs with hash {found}, but the current inputs hash to {expected}; rerun {}", crate::hints::rerun(*kind))]
    Stale {
        /// Kind of artifact.
        kind: Kind,
        /// Hash in the file.
        found: String,
        /// Hash of the current inputs.
        expected: String,
    },
    /// The file is of the current version but in a layout that development builds wrote before
    /// it was settled (never released); this build reads only the settled one.
    #[error("{kind} artifact in an unreleased earlier layout ({detail}), which this build does not read; rerun {} to re-create it", crate::hints::rerun(*kind))]
    OldLayout {
        /// Kind of artifact.
        kind: Kind,
        /// What marks the old layout.
        detail: String,
    },
    /// The metadata block or a section is malformed.
    #[error("corrupt {kind} artifact: {detail}; rerun {}", crate::hints::rerun(*kind))]
    Corrupt {
        /// Kind of artifact.
        kind: Kind,
        /// What is wrong.
        detail: String,
    },
    /// The data checksum does not match (only checked by `verify`).
    #[error("data checksum {found:#010x} does not match the header's {expected:#010x}: corrupt; rerun {}", crate::hints::rerun(*kind))]
    Checksum {
        /// Kind of artifact.
        kind: Kind,
        /// CRC in the header.
        expected: u32,
        /// CRC of the data on disk.
        found: u32,
    },
}

fn expected_kind(k: &Option<Kind>) -> String {
    match k {
        Some(k) => format!("; expected a {k} file made by {}", crate::hints::rerun(*k)),
        None => format!("; zonal-inspect reads {}", Kind::ALL.map(|k| k.name()).join(", ")),
    }
}

impl FormatError {
    /// Wraps `kind` with the file it concerns.
    pub fn new(path: impl Into<PathBuf>, kind: FormatErrorKind) -> Self {
        FormatError { path: path.into(), kind }
    }
}
