//! Whole-file writes that never leave a truncated file behind.
//!
//! The content goes to a temporary file in the target's directory (same file system, so the final
//! `rename` is atomic), is synced to disk, and then replaces the target in one step. Readers see the
//! old complete file or the new complete file. The temporary name carries the process id, so two
//! processes writing the same target do not clobber each other's temporary file; two threads of one
//! process must not write the same target at the same time.

use std::ffi::OsString;
use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// Replaces the file at `path` with `bytes`, atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    write_atomic_with(path, |writer| writer.write_all(bytes))
}

/// Replaces the file at `path` with whatever `write_content` writes, atomically.
///
/// If `write_content` fails, the previous file is left untouched and the temporary file is removed.
/// Errors carry `path` in their message.
pub fn write_atomic_with(
    path: &Path,
    write_content: impl FnOnce(&mut BufWriter<File>) -> io::Result<()>,
) -> io::Result<()> {
    let temp_path = temp_path_for(path)?;
    let result = write_then_rename(&temp_path, path, write_content);
    if result.is_err() {
        // The temp file may not exist (e.g. the directory is missing); nothing more to clean then.
        let _ = fs::remove_file(&temp_path);
    }
    result.map_err(|error| error_naming_path(error, path))
}

/// `dir/.name.tmp-<pid>`: hidden, and in the target's directory so that `rename` cannot cross devices.
fn temp_path_for(path: &Path) -> io::Result<PathBuf> {
    let file_name = path
        .file_name()
        .ok_or_else(|| error_naming_path(io::Error::new(io::ErrorKind::InvalidInput, "not a file path"), path))?;
    let mut temp_name = OsString::from(".");
    temp_name.push(file_name);
    temp_name.push(format!("{TEMP_MARK}{}", std::process::id()));
    Ok(path.with_file_name(temp_name))
}

const TEMP_MARK: &str = ".tmp-";

/// Removes the temporary files (`temp_path_for`) that writes into `dir` left behind when their
/// process was killed mid-write; returns how many. Call it only where no other process is writing.
pub fn remove_stale_temp_files(dir: &Path) -> io::Result<usize> {
    let mut removed = 0;
    for entry in fs::read_dir(dir)? {
        let path = entry?.path();
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let is_temp = name.starts_with('.')
            && name
                .rsplit_once(TEMP_MARK)
                .is_some_and(|(_, pid)| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()));
        if is_temp && path.is_file() {
            fs::remove_file(&path)
                .map_err(|error| io::Error::new(error.kind(), format!("removing {}: {error}", path.display())))?;
            removed += 1;
        }
    }
    Ok(removed)
}

fn write_then_rename(
    temp_path: &Path,
    path: &Path,
    write_content: impl FnOnce(&mut BufWriter<File>) -> io::Result<()>,
) -> io::Result<()> {
    let mut writer = BufWriter::new(File::create(temp_path)?);
    write_content(&mut writer)?;
    let file = writer.into_inner().map_err(io::IntoInnerError::into_error)?;
    file.sync_all()?;
    // Close before renaming: Windows refuses to rename an open file.
    drop(file);
    fs::rename(temp_path, path)
}

fn error_naming_path(error: io::Error, path: &Path) -> io::Error {
    io::Error::new(error.kind(), format!("writing {}: {error}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::fresh_test_dir;

    fn file_names_in(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> =
            fs::read_dir(dir).unwrap().map(|entry| entry.unwrap().file_name().into_string().unwrap()).collect();
        names.sort();
        names
    }

    #[test]
    fn creates_then_replaces_content_without_leftover_temp_files() {
        let dir = fresh_test_dir("atomic_replace");
        let path = dir.join("state.txt");

        write_atomic(&path, b"first version, longer than the second").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"first version, longer than the second");

        write_atomic(&path, b"second").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"second");
        assert_eq!(file_names_in(&dir), ["state.txt"]);
    }

    #[test]
    fn stale_temp_files_and_only_those_are_removed() {
        let dir = fresh_test_dir("atomic_stale_temp");
        let names = [".checkpoint.bin.tmp-28871", ".hidden", "data.tmp-1", ".x.tmp-abc", ".y.tmp-", "state.txt"];
        for name in names {
            fs::write(dir.join(name), b"x").unwrap();
        }
        assert_eq!(remove_stale_temp_files(&dir).unwrap(), 1);
        assert_eq!(file_names_in(&dir), [".hidden", ".x.tmp-abc", ".y.tmp-", "data.tmp-1", "state.txt"]);
    }

    #[test]
    fn failing_writer_keeps_old_file_and_removes_temp_file() {
        let dir = fresh_test_dir("atomic_failing_writer");
        let path = dir.join("state.txt");
        write_atomic(&path, b"old").unwrap();

        let error = write_atomic_with(&path, |writer| {
            // More than the BufWriter capacity, so the temp file really holds partial data.
            writer.write_all(&vec![b'x'; 100_000])?;
            Err(io::Error::other("simulated failure"))
        })
        .unwrap_err();

        assert_eq!(fs::read(&path).unwrap(), b"old");
        assert_eq!(file_names_in(&dir), ["state.txt"]);
        let message = error.to_string();
        assert!(message.contains(&path.display().to_string()), "{message}");
        assert!(message.contains("simulated failure"), "{message}");
    }

    #[test]
    fn failing_rename_removes_temp_file_and_names_path() {
        let dir = fresh_test_dir("atomic_failing_rename");
        // A non-empty directory cannot be replaced by a file, so the rename step fails.
        let path = dir.join("occupied");
        fs::create_dir(&path).unwrap();
        fs::write(path.join("inner.txt"), b"keep").unwrap();

        let error = write_atomic(&path, b"new").unwrap_err();

        assert_eq!(file_names_in(&dir), ["occupied"]);
        assert_eq!(fs::read(path.join("inner.txt")).unwrap(), b"keep");
        assert!(error.to_string().contains(&path.display().to_string()), "{error}");
    }

    #[test]
    fn missing_directory_error_names_path() {
        let dir = fresh_test_dir("atomic_missing_dir");
        let path = dir.join("no_such_dir").join("file.txt");

        let error = write_atomic(&path, b"data").unwrap_err();

        assert_eq!(error.kind(), io::ErrorKind::NotFound);
        assert!(error.to_string().contains(&path.display().to_string()), "{error}");
    }
}
