//! Reading the messages of a delta-logger MCAP file in file order, for the tools that turn a log
//! into something else (`deltactl export`'s CSV files, `delta-lab plot`'s figures).
//!
//! The reader does not need the file's summary or end magic: a file whose logger was killed reads
//! up to its last complete chunk, which is what an operator looking at a crash wants to see.

use mcap::sans_io::LinearReaderOptions;
use std::fs::File;
use std::io::{BufReader, Read, Seek};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The messages of one MCAP file, in the order the file holds them.
pub type Messages = mcap::io::MessageReader<BufReader<File>>;

#[derive(Debug, Error)]
pub enum ReadError {
    #[error("opening {path}: {source}", path = .path.display())]
    Open {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("reading {path}: {source}", path = .path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(
        "{path} is not an MCAP file (it does not start with the MCAP magic bytes)",
        path = .path.display()
    )]
    NotMcap { path: PathBuf },
}

/// The messages of `file`. A file that is not MCAP is an error naming it.
pub fn read_messages(file: &Path) -> Result<Messages, ReadError> {
    let mut input = File::open(file).map_err(|source| ReadError::Open {
        path: file.to_path_buf(),
        source,
    })?;
    let mut magic = [0u8; 8];
    let n = input.read(&mut magic).unwrap_or(0);
    if n < magic.len() || magic[..] != *mcap::MAGIC {
        return Err(ReadError::NotMcap {
            path: file.to_path_buf(),
        });
    }
    input.rewind().map_err(|source| ReadError::Io {
        path: file.to_path_buf(),
        source,
    })?;
    Ok(mcap::io::MessageReader::new_with_options(
        BufReader::new(input),
        LinearReaderOptions::default().with_skip_end_magic(true),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_that_is_not_mcap_is_refused_by_name() {
        let dir = std::env::temp_dir().join(format!("delta-logger-read-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("notes.mcap");
        std::fs::write(&file, b"not a log at all").unwrap();
        let e = read_messages(&file).err().expect("refused");
        let _ = std::fs::remove_dir_all(&dir);
        assert!(matches!(e, ReadError::NotMcap { .. }), "{e}");
        assert!(e.to_string().contains("notes.mcap"), "{e}");
    }

    #[test]
    fn a_missing_file_is_an_error_naming_it() {
        let e = read_messages(Path::new("/nonexistent/delta-rt/log.mcap"))
            .err()
            .expect("refused");
        assert!(matches!(e, ReadError::Open { .. }), "{e}");
        assert!(
            e.to_string().contains("/nonexistent/delta-rt/log.mcap"),
            "{e}"
        );
    }
}
