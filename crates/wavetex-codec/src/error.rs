//! The codec's error type, classified by cause.

use std::path::PathBuf;

/// Everything that can go wrong while encoding or decoding.
///
/// Variants are classified by cause: I/O, truncated or corrupt input (decoding), bad magic or
/// version (unsupported), limits exceeded, and invalid caller input.
#[derive(Debug, thiserror::Error)]
pub enum CodecError {
    /// Reading or writing a file failed.
    #[error("I/O error on {}: {cause}", path.display())]
    Io {
        /// The file involved.
        path: PathBuf,
        /// The underlying error (shown in the message, so not chained as a `source`).
        cause: std::io::Error,
    },
    /// The input ends before a structure is complete.
    #[error("truncated {what}: needed {needed} bytes, {available} available")]
    Truncated {
        /// Which structure was being read.
        what: String,
        /// Bytes the structure needs.
        needed: u64,
        /// Bytes actually available.
        available: u64,
    },
    /// The file does not start with the `.wtex` magic.
    #[error("bad magic: expected \"WTEX\", found {found:?}")]
    BadMagic {
        /// The first bytes found.
        found: [u8; 4],
    },
    /// The container format version is not one this build reads.
    #[error("unsupported format version {found} (this build reads version {supported})")]
    UnsupportedVersion {
        /// Version stored in the file.
        found: u16,
        /// Version this build supports.
        supported: u16,
    },
    /// A section's CRC-32 does not match its bytes.
    #[error("CRC mismatch in section {tag}: stored {stored:08x}, computed {computed:08x}")]
    Crc {
        /// Section tag (or `"header"` for the section table).
        tag: String,
        /// CRC stored in the file.
        stored: u32,
        /// CRC computed over the bytes.
        computed: u32,
    },
    /// The input is structurally inconsistent (sizes disagree, invalid values, garbage).
    #[error("corrupt {what}")]
    Corrupt {
        /// What is inconsistent, with field names where known.
        what: String,
    },
    /// A size exceeds what the input length (or a fixed cap) can justify.
    #[error("limit exceeded: {what}")]
    Limits {
        /// Which size and which limit.
        what: String,
    },
    /// Decoding would need more memory than the caller's [`crate::limits::Limits`] allow.
    #[error(
        "{what}: decoding needs about {}, above the memory limit of {} (Limits::max_alloc, \
         `--max-memory`)",
        crate::limits::human_bytes(*needed),
        crate::limits::human_bytes(*limit)
    )]
    MemoryLimit {
        /// What asked for the memory (section, counts).
        what: String,
        /// Estimated bytes.
        needed: u64,
        /// The budget left.
        limit: u64,
    },
    /// The caller passed arguments that cannot be encoded.
    #[error("invalid input: {what}")]
    InvalidInput {
        /// What is wrong with the arguments.
        what: String,
    },
}

impl CodecError {
    pub(crate) fn corrupt(what: impl Into<String>) -> Self {
        CodecError::Corrupt { what: what.into() }
    }
    pub(crate) fn limits(what: impl Into<String>) -> Self {
        CodecError::Limits { what: what.into() }
    }
    pub(crate) fn invalid(what: impl Into<String>) -> Self {
        CodecError::InvalidInput { what: what.into() }
    }
    pub(crate) fn truncated(what: impl Into<String>, needed: u64, available: u64) -> Self {
        CodecError::Truncated {
            what: what.into(),
            needed,
            available,
        }
    }
}

/// Result alias for the codec.
pub type Result<T> = std::result::Result<T, CodecError>;
