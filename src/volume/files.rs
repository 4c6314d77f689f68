//! Where the volume loaders read files from: the disk ([`Disk`]), or files
//! handed over in memory ([`InMemory`]: a browser's dropped or picked files,
//! bytes from another program), so one loader serves both. A loader asks for
//! a file by path — the named one, a NIfTI pair's other half, an NRRD
//! header's detached data file — and reads it front to back.

use std::collections::BTreeMap;
use std::io::{self, BufRead, BufReader};
use std::path::{Path, PathBuf};

/// A set of files the loaders can read.
pub trait Files {
    /// The file at `path` as a buffered reader, and its length in bytes.
    fn open(&self, path: &Path) -> io::Result<(Box<dyn BufRead + '_>, u64)>;
    /// Whether `path` is a file of the set.
    fn is_file(&self, path: &Path) -> bool;
    /// Whether `path` is a folder on disk (a DICOM series); never for files in memory.
    fn is_dir(&self, path: &Path) -> bool;
}

/// The file system.
pub struct Disk;

impl Files for Disk {
    fn open(&self, path: &Path) -> io::Result<(Box<dyn BufRead + '_>, u64)> {
        let file = std::fs::File::open(path)?;
        let len = file.metadata()?.len();
        Ok((Box::new(BufReader::new(file)), len))
    }
    fn is_file(&self, path: &Path) -> bool {
        path.is_file()
    }
    fn is_dir(&self, path: &Path) -> bool {
        path.is_dir()
    }
}

/// Files held in memory, by path (relative paths as given: a detached data
/// file is looked up beside its header, as on disk).
#[derive(Debug, Default, Clone)]
pub struct InMemory {
    pub files: BTreeMap<PathBuf, Vec<u8>>,
}

impl InMemory {
    /// One file.
    pub fn one(path: impl Into<PathBuf>, bytes: Vec<u8>) -> InMemory {
        InMemory { files: BTreeMap::from([(path.into(), bytes)]) }
    }
}

impl Files for InMemory {
    fn open(&self, path: &Path) -> io::Result<(Box<dyn BufRead + '_>, u64)> {
        let bytes = self.files.get(path).ok_or_else(|| io::Error::new(io::ErrorKind::NotFound, "no such file among the files given"))?;
        Ok((Box::new(io::Cursor::new(bytes.as_slice())), bytes.len() as u64))
    }
    fn is_file(&self, path: &Path) -> bool {
        self.files.contains_key(path)
    }
    fn is_dir(&self, _path: &Path) -> bool {
        false
    }
}
