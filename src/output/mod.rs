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
    std::fs::write(&tmp, bytes).map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| anyhow!("cannot rename {} into place: {e}", path.display()))?;
    Ok(())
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
