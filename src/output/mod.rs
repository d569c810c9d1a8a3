//! Output files: VTU frames and a PVD series (ParaView), diagnostics CSV, JSON run summary, PNG plots.
//! Every file is written to a temporary name and renamed into place, so a killed run never
//! leaves a truncated file that looks valid.

pub mod checkpoint;
pub mod csv;
pub mod plots;
pub mod report;
pub mod vtk;

use anyhow::{anyhow, bail, Result};
use std::path::{Path, PathBuf};

/// Write `bytes` to `path` atomically (temporary file in the same folder, then rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp: PathBuf = {
        let mut name = path.file_name().map(|s| s.to_os_string()).unwrap_or_default();
        name.push(".part");
        path.with_file_name(name)
    };
    if let Err(e) = std::fs::write(&tmp, bytes) {
        let _ = std::fs::remove_file(&tmp); // no half-written .part left behind on a full disk
        return Err(write_error(path, &e));
    }
    if let Err(e) = std::fs::rename(&tmp, path) {
        let _ = std::fs::remove_file(&tmp);
        bail!("cannot rename {} into place: {e}", path.display());
    }
    Ok(())
}

/// The error of a failed write, naming the file, the OS's reason and, where the cause is known,
/// the fix: a full disk or an exhausted quota, a read-only or forbidden folder.
fn write_error(path: &Path, e: &std::io::Error) -> anyhow::Error {
    use std::io::ErrorKind as K;
    let hint = match e.kind() {
        K::StorageFull | K::QuotaExceeded => {
            " (the disk is full: free space there or choose another folder with --out; \
             the files written before this one are complete)"
        }
        K::ReadOnlyFilesystem | K::PermissionDenied => " (choose a writable folder with --out)",
        _ => "",
    };
    anyhow!("cannot write {}: {e}{hint}", path.display())
}

/// Create the output folder and prove it is writable before any work starts.
pub fn prepare_dir(dir: &Path) -> Result<()> {
    // name the file that stands where a folder is needed, rather than the OS's "Not a directory"
    if let Some(file) = dir.ancestors().find(|a| a.is_file()) {
        bail!(
            "cannot create output folder {}: {} is a file, not a folder (choose another with --out)",
            dir.display(),
            file.display()
        );
    }
    std::fs::create_dir_all(dir)
        .map_err(|e| anyhow!("cannot create output folder {}: {e} (choose another with --out)", dir.display()))?;
    let probe = dir.join(".sphgpu-write-test");
    std::fs::write(&probe, b"ok")
        .map_err(|e| anyhow!("output folder {} is not writable: {e} (choose another with --out)", dir.display()))?;
    let _ = std::fs::remove_file(probe);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_disk_is_named_with_its_fix() {
        // /dev/full answers every write with ENOSPC, as a full disk does
        let full = Path::new("/dev/full");
        if !full.exists() {
            eprintln!("skipped: no /dev/full on this system");
            return;
        }
        let e = std::fs::write(full, b"frame").unwrap_err();
        let msg = write_error(Path::new("out/frame_0001.vtu"), &e).to_string();
        assert!(msg.starts_with("cannot write out/frame_0001.vtu: "), "{msg}");
        assert!(msg.contains("No space left on device"), "{msg}");
        assert!(msg.contains("the disk is full: free space there or choose another folder with --out"), "{msg}");
        // and write_atomic leaves neither the file nor its .part behind when the write fails
        let dir = std::env::temp_dir().join(format!("sphgpu-write-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let target = dir.join("missing-folder").join("x.csv");
        let msg = write_atomic(&target, b"a,b\n").unwrap_err().to_string();
        assert!(msg.contains("cannot write") && msg.contains("x.csv"), "{msg}");
        assert!(!target.exists() && !dir.join("missing-folder/x.csv.part").exists());
        // a rename that fails (a folder holds the name) leaves no .part either
        let blocked = dir.join("y.csv");
        std::fs::create_dir_all(blocked.join("inside")).unwrap();
        let msg = write_atomic(&blocked, b"a,b\n").unwrap_err().to_string();
        assert!(msg.contains("cannot rename") && msg.contains("y.csv"), "{msg}");
        assert!(!dir.join("y.csv.part").exists());
        std::fs::remove_dir_all(&dir).ok();
    }
}
