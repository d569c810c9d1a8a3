//! Checkpoint files: `checkpoint.bin` in the output folder, written atomically.
//!
//! Layout (little-endian): the 8 bytes `SPHGPUCK`, a u32 format version, a u64 header length,
//! the JSON header (scene text, scalars, array lengths, written frames), then the raw arrays
//! id (u32), pos, vel, acc (f32), phase (u32), shift (f32), and with the continuity density
//! sigma and its rate (f32), and with the compensated drift the position remainders (f32).

use super::write_atomic;
use crate::backend::Checkpoint;
use anyhow::{anyhow, bail, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

const MAGIC: &[u8; 8] = b"SPHGPUCK";
const VERSION: u32 = 1;

/// What a resumed run needs besides the particle state.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct RunMeta {
    /// The scene as it ran (TOML), overrides applied.
    pub scene_toml: String,
    /// Index of the last output written.
    pub output_index: usize,
    /// VTU frames written so far (time, file name), for the .pvd.
    pub frames: Vec<(f64, String)>,
    /// Wall-clock seconds it took to reach this state from t = 0, summed over the calls that
    /// led here (work a call did after the state it left, a watchdog-stopped call's after its
    /// last good state, is not counted; nor are its steps). 0 in files of older builds: a
    /// resumed run then takes the last wall_s of its diagnostics.csv.
    #[serde(default)]
    pub wall_s: f64,
    /// The `--set` overrides of the calls that ran so far, in order (empty in files of older
    /// builds; the scene above holds their effect either way).
    #[serde(default)]
    pub overrides: Vec<String>,
    /// The run's `--checkpoint-every` and (validations) `--error-every` intervals (s; 0 = off,
    /// and in files of older builds), which a resumed run keeps unless it is given others.
    #[serde(default)]
    pub checkpoint_every: f64,
    #[serde(default)]
    pub error_every: f64,
    /// A run started by `validate --init-from` (grid sequencing): the source state it began
    /// from (folder, time, step, particles, resolution, wall time), which the records of its
    /// resumed calls repeat. None otherwise, and in files of older builds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initialised_from: Option<serde_json::Value>,
}

impl RunMeta {
    /// The overrides of the calls so far, then `sets` (a resuming call's).
    pub fn overrides_then(&self, sets: &[String]) -> Vec<String> {
        self.overrides.iter().chain(sets).cloned().collect()
    }
}

#[derive(Serialize, Deserialize)]
struct Header {
    meta: RunMeta,
    dim: usize,
    t: f64,
    step: u64,
    dt_next: f64,
    dt_last: f64,
    crossings: u64,
    n: usize,
    nphase: usize,
    nshift: usize,
    /// sigma and its rate (continuity density only); absent in older files.
    #[serde(default)]
    nsigma: usize,
    /// position remainders of the compensated drift; absent in older files.
    #[serde(default)]
    ncarry: usize,
}

fn push_u32(out: &mut Vec<u8>, v: &[u32]) {
    out.extend_from_slice(bytemuck::cast_slice(v));
}
fn push_f32(out: &mut Vec<u8>, v: &[f32]) {
    out.extend_from_slice(bytemuck::cast_slice(v));
}

pub fn write(path: &Path, c: &Checkpoint, meta: &RunMeta) -> Result<()> {
    let h = Header {
        meta: meta.clone(),
        dim: c.dim,
        t: c.t,
        step: c.step,
        dt_next: c.dt_next,
        dt_last: c.dt_last,
        crossings: c.crossings,
        n: c.id.len(),
        nphase: c.phase.len(),
        nshift: c.shift.len(),
        nsigma: c.sigma.len(),
        ncarry: c.carry.len(),
    };
    let json = serde_json::to_vec(&h)?;
    let mut out = Vec::with_capacity(json.len() + 4 * (c.id.len() * (2 + 3 * c.dim)));
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&(json.len() as u64).to_le_bytes());
    out.extend_from_slice(&json);
    push_u32(&mut out, &c.id);
    push_f32(&mut out, &c.pos);
    push_f32(&mut out, &c.vel);
    push_f32(&mut out, &c.acc);
    push_u32(&mut out, &c.phase);
    push_f32(&mut out, &c.shift);
    push_f32(&mut out, &c.sigma);
    push_f32(&mut out, &c.dsig);
    push_f32(&mut out, &c.carry);
    write_atomic(path, &out)
}

pub fn read(path: &Path) -> Result<(Checkpoint, RunMeta)> {
    let bytes = std::fs::read(path).map_err(|e| anyhow!("cannot read checkpoint {}: {e}", path.display()))?;
    let bad = |what: &str| anyhow!("{} is not a valid sphgpu checkpoint ({what})", path.display());
    if bytes.len() < 20 || &bytes[..8] != MAGIC {
        return Err(bad("wrong magic bytes"));
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().unwrap());
    if version != VERSION {
        bail!("{}: checkpoint format {version}, this build reads {VERSION}", path.display());
    }
    let hl = u64::from_le_bytes(bytes[12..20].try_into().unwrap()) as usize;
    let h: Header = serde_json::from_slice(bytes.get(20..20 + hl).ok_or_else(|| bad("truncated header"))?)
        .map_err(|_| bad("unreadable header"))?;
    let mut off = 20 + hl;
    let mut take = |count: usize| -> Result<&[u8]> {
        let s = bytes.get(off..off + 4 * count).ok_or_else(|| bad("truncated arrays"))?;
        off += 4 * count;
        Ok(s)
    };
    let u32s =
        |b: &[u8]| -> Vec<u32> { b.chunks_exact(4).map(|c| u32::from_le_bytes(c.try_into().unwrap())).collect() };
    let f32s =
        |b: &[u8]| -> Vec<f32> { b.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect() };
    let nd = h.n * h.dim;
    let id = u32s(take(h.n)?);
    let pos = f32s(take(nd)?);
    let vel = f32s(take(nd)?);
    let acc = f32s(take(nd)?);
    let phase = u32s(take(h.nphase)?);
    let shift = f32s(take(h.nshift)?);
    let sigma = f32s(take(h.nsigma)?);
    let dsig = f32s(take(h.nsigma)?);
    let carry = f32s(take(h.ncarry)?);
    let c = Checkpoint {
        dim: h.dim,
        t: h.t,
        step: h.step,
        dt_next: h.dt_next,
        dt_last: h.dt_last,
        crossings: h.crossings,
        id,
        pos,
        vel,
        acc,
        phase,
        shift,
        sigma,
        dsig,
        carry,
    };
    Ok((c, h.meta))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A checkpoint of an older build (its header without the run's wall time, overrides,
    /// sigma and carry counts) still reads, with those fields at their defaults.
    #[test]
    fn an_older_header_reads_with_defaults() {
        let c = Checkpoint {
            dim: 2,
            t: 1.5,
            step: 7,
            dt_next: 1e-3,
            dt_last: 1e-3,
            crossings: 0,
            id: vec![0, 1],
            pos: vec![0.1, 0.2, 0.3, 0.4],
            vel: vec![0.0; 4],
            acc: vec![0.0; 4],
            phase: vec![],
            shift: vec![],
            sigma: vec![],
            dsig: vec![],
            carry: vec![],
        };
        let meta = RunMeta {
            scene_toml: "name = \"x\"".into(),
            output_index: 3,
            wall_s: 12.5,
            overrides: vec!["a=1".into()],
            ..Default::default()
        };
        let dir = std::env::temp_dir().join(format!("sphgpu-ck-old-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("checkpoint.bin");
        write(&path, &c, &meta).unwrap();
        let (back, m) = read(&path).unwrap();
        assert_eq!(m, meta);
        assert_eq!(back.pos, c.pos);
        // strip the newer header fields, as an older build wrote it
        let bytes = std::fs::read(&path).unwrap();
        let hl = u64::from_le_bytes(bytes[12..20].try_into().unwrap()) as usize;
        let mut h: serde_json::Value = serde_json::from_slice(&bytes[20..20 + hl]).unwrap();
        h["meta"].as_object_mut().unwrap().retain(|k, _| k != "wall_s" && k != "overrides");
        h.as_object_mut().unwrap().remove("nsigma");
        h.as_object_mut().unwrap().remove("ncarry");
        let hj = serde_json::to_vec(&h).unwrap();
        let mut old = bytes[..12].to_vec();
        old.extend_from_slice(&(hj.len() as u64).to_le_bytes());
        old.extend_from_slice(&hj);
        old.extend_from_slice(&bytes[20 + hl..]);
        std::fs::write(&path, &old).unwrap();
        let (back, m) = read(&path).unwrap();
        assert_eq!((m.wall_s, m.overrides.len(), m.output_index), (0.0, 0, 3));
        assert_eq!((back.t, back.step, back.pos.clone(), back.sigma.len()), (1.5, 7, c.pos.clone(), 0));
        let _ = std::fs::remove_dir_all(dir);
    }
}
