//! Writing files so that a failure never leaves a half-written one, and checking that a
//! file read back is the one that was written.

use std::io::Read;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

use crate::RlError;

/// The temporary name `path` is first written under: hidden, same directory (so the rename
/// is atomic), extension kept last (libtorch picks the format from it).
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("file");
    path.with_file_name(format!(".tmp-{}-{name}", std::process::id()))
}

/// Writes `path` through `write(tmp)` and a rename: a reader sees the old file or the whole
/// new one. If `write` fails (a full disk, say), the temporary file is removed and the old
/// file is untouched.
pub fn write_atomic_with(path: &Path, write: impl FnOnce(&Path) -> Result<(), RlError>) -> Result<(), RlError> {
    let tmp = temp_path(path);
    let result = write(&tmp).and_then(|_| std::fs::rename(&tmp, path).map_err(|e| RlError::io(path, e)));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// [`write_atomic_with`] for bytes in memory.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), RlError> {
    write_atomic_with(path, |tmp| std::fs::write(tmp, bytes).map_err(|e| RlError::io(tmp, e)))
}

/// Removes the temporary files (`.tmp-*`) a killed process left in `dir`. Call it only
/// while holding the directory's run lock: then no live writer owns any of them.
pub fn remove_temporaries(dir: &Path) -> Result<usize, RlError> {
    let rd = match std::fs::read_dir(dir) {
        Ok(rd) => rd,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
        Err(e) => return Err(RlError::io(dir, e)),
    };
    let mut n = 0;
    for e in rd.flatten() {
        if e.file_name().to_string_lossy().starts_with(".tmp-") && e.path().is_file() {
            std::fs::remove_file(e.path()).map_err(|err| RlError::io(e.path(), err))?;
            n += 1;
        }
    }
    Ok(n)
}

/// The SHA-256 of a file, as lower-case hex (what `sha256sum` prints).
pub fn sha256_file(path: &Path) -> Result<String, RlError> {
    let mut f = std::fs::File::open(path).map_err(|e| RlError::io(path, e))?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = f.read(&mut buf).map_err(|e| RlError::io(path, e))?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(hex(&h.finalize()))
}

/// The SHA-256 of bytes, as lower-case hex.
pub fn sha256_bytes(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

fn hex(d: &[u8]) -> String {
    d.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_leaves_no_temporary_and_keeps_the_old_file() {
        let dir = std::env::temp_dir().join(format!("racer-files-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("weights.safetensors");
        write_atomic(&p, b"old").unwrap();
        // A writer that gets half-way and then hits a full disk.
        let r = write_atomic_with(&p, |tmp| {
            std::fs::write(tmp, b"partial").unwrap();
            Err(RlError::io(tmp, std::io::Error::other("No space left on device")))
        });
        assert!(r.is_err());
        let names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, vec!["weights.safetensors".to_string()], "leftovers: {names:?}");
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn sha256_matches_the_standard_test_vector() {
        // FIPS 180-2 example: SHA-256("abc").
        assert_eq!(
            sha256_bytes(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
