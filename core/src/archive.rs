//! Zip archives from farm software, read with the limits docs/api.md sets: at most
//! [`MAX_ENTRIES`] entries and [`MAX_UNPACKED_BYTES`] unpacked, no entry whose path
//! leaves the archive. The sizes an archive declares are not trusted: every entry is
//! read through a limit, so a bomb that lies about its sizes stops at the limit too.

use std::io::{Cursor, Read};

/// The most entries an archive may hold.
pub const MAX_ENTRIES: usize = 1_000;
/// The most bytes an archive may unpack to, all entries together.
pub const MAX_UNPACKED_BYTES: u64 = 64 * 1024 * 1024;

/// Why an archive was not read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ArchiveError {
    /// It unpacks to more than [`MAX_UNPACKED_BYTES`] (the API's 413).
    TooLarge(String),
    /// It is not a zip, or breaks another limit (the API's 422).
    Bad(String),
}

impl std::fmt::Display for ArchiveError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ArchiveError::TooLarge(m) | ArchiveError::Bad(m) => f.write_str(m),
        }
    }
}

/// One file of an archive: its path inside it (with `/`) and its bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Entry {
    /// The path, folders included.
    pub path: String,
    /// The unpacked bytes.
    pub bytes: Vec<u8>,
}

impl Entry {
    /// The file name's extension, lower case (`shp`), or "".
    pub fn extension(&self) -> String {
        let name = self.path.rsplit('/').next().unwrap_or("");
        match name.rsplit_once('.') {
            Some((_, ext)) => ext.to_ascii_lowercase(),
            None => String::new(),
        }
    }

    /// The path without its extension (`fields/north`).
    pub fn stem(&self) -> &str {
        match self.path.rsplit_once('.') {
            Some((stem, ext)) if !ext.contains('/') => stem,
            _ => &self.path,
        }
    }
}

/// Every file of a zip archive, folders left out, in the archive's order.
pub fn unzip(bytes: &[u8]) -> Result<Vec<Entry>, ArchiveError> {
    let mut archive = zip::ZipArchive::new(Cursor::new(bytes))
        .map_err(|e| ArchiveError::Bad(format!("not a zip archive: {e}")))?;
    if archive.len() > MAX_ENTRIES {
        return Err(ArchiveError::Bad(format!(
            "the zip holds {} entries; at most {MAX_ENTRIES} are read",
            archive.len()
        )));
    }
    let mut left = MAX_UNPACKED_BYTES;
    let mut entries = Vec::new();
    for i in 0..archive.len() {
        let mut file = archive
            .by_index(i)
            .map_err(|e| ArchiveError::Bad(format!("zip entry {}: {e}", i + 1)))?;
        let name = file.name().map(|n| n.into_owned()).unwrap_or_default();
        if file.enclosed_name().is_none() {
            return Err(ArchiveError::Bad(format!(
                "zip entry {} '{name}' has a path that leaves the archive",
                i + 1
            )));
        }
        if file.is_dir() {
            continue;
        }
        let too_large = || {
            ArchiveError::TooLarge(format!(
                "the zip unpacks to more than {} MiB (at entry {} '{name}')",
                MAX_UNPACKED_BYTES >> 20,
                i + 1
            ))
        };
        if file.size() > left {
            return Err(too_large());
        }
        let mut unpacked = Vec::new();
        (&mut file)
            .take(left + 1)
            .read_to_end(&mut unpacked)
            .map_err(|e| ArchiveError::Bad(format!("zip entry {} '{name}': {e}", i + 1)))?;
        if unpacked.len() as u64 > left {
            return Err(too_large());
        }
        left -= unpacked.len() as u64;
        entries.push(Entry {
            path: name.replace('\\', "/"),
            bytes: unpacked,
        });
    }
    Ok(entries)
}

/// Whether a zip holds a file of this name (any case), read from its directory alone.
pub fn holds(bytes: &[u8], name: &str) -> bool {
    zip::ZipArchive::new(Cursor::new(bytes))
        .map(|a| {
            a.file_names()
                .any(|n| n.is_ok_and(|n| n.eq_ignore_ascii_case(name)))
        })
        .unwrap_or(false)
}

/// A zip of `files` (path, bytes), deflated.
pub fn zip_files(files: &[(String, Vec<u8>)]) -> std::io::Result<Vec<u8>> {
    use std::io::Write;
    let mut out = zip::ZipWriter::new(Cursor::new(Vec::new()));
    let options = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    for (path, bytes) in files {
        out.start_file(path.as_str(), options)
            .map_err(std::io::Error::other)?;
        out.write_all(bytes)?;
    }
    Ok(out.finish().map_err(std::io::Error::other)?.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_zip_round_trips_and_names_its_entries() {
        let zip = zip_files(&[
            ("layer/north.shp".into(), vec![1, 2, 3]),
            ("layer/north.DBF".into(), vec![4]),
        ])
        .expect("zipped");
        let entries = unzip(&zip).expect("unzipped");
        assert_eq!(entries.len(), 2);
        assert_eq!(entries[0].bytes, [1, 2, 3]);
        assert_eq!(entries[1].extension(), "dbf");
        assert_eq!(entries[1].stem(), "layer/north");
    }

    #[test]
    fn a_bomb_stops_at_the_limit_and_an_escaping_path_is_refused() {
        // 65 MiB of zeros deflate to a few tens of kilobytes.
        let bomb = zip_files(&[("zeros.bin".into(), vec![0; 65 << 20])]).expect("zipped");
        assert!(bomb.len() < 1 << 20);
        assert!(matches!(unzip(&bomb), Err(ArchiveError::TooLarge(m)) if m.contains("64 MiB")));
        let escape = zip_files(&[("../../etc/passwd".into(), vec![1])]).expect("zipped");
        assert!(
            matches!(unzip(&escape), Err(ArchiveError::Bad(m)) if m.contains("leaves the archive"))
        );
        assert!(
            matches!(unzip(b"not a zip"), Err(ArchiveError::Bad(m)) if m.contains("not a zip"))
        );
    }
}
