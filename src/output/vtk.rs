//! VTK XML UnstructuredGrid (.vtu) particle frames and a .pvd collection that ParaView opens as a
//! time series. Binary data is inline base64 (format="binary", UInt32 header).
//!
//! Hand-written rather than through `vtkio`: its only XML-capable release is a 2022 release
//! candidate (0.7.0-rc2) that pulls C compression libraries; the subset needed here is ~100 lines.

use super::write_atomic;
use crate::backend::Snapshot;
use anyhow::Result;
use std::fmt::Write;
use std::path::Path;

const B64: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

/// Standard base64 with padding.
pub fn base64(data: &[u8]) -> String {
    let mut out = String::with_capacity(data.len().div_ceil(3) * 4);
    for c in data.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let n = ((b[0] as u32) << 16) | ((b[1] as u32) << 8) | b[2] as u32;
        out.push(B64[(n >> 18) as usize & 63] as char);
        out.push(B64[(n >> 12) as usize & 63] as char);
        out.push(if c.len() > 1 { B64[(n >> 6) as usize & 63] as char } else { '=' });
        out.push(if c.len() > 2 { B64[n as usize & 63] as char } else { '=' });
    }
    out
}

fn data_array(out: &mut String, name: &str, ty: &str, ncomp: usize, bytes: &[u8]) {
    let mut block = (bytes.len() as u32).to_le_bytes().to_vec();
    block.extend_from_slice(bytes);
    let _ = writeln!(
        out,
        "        <DataArray type=\"{ty}\" Name=\"{name}\" NumberOfComponents=\"{ncomp}\" format=\"binary\">{}</DataArray>",
        base64(&block)
    );
}

/// Pad a dim-component vector field to 3 components (VTK points are always 3D).
fn to3(dim: usize, v: &[f32]) -> Vec<f32> {
    if dim == 3 {
        return v.to_vec();
    }
    v.chunks(dim).flat_map(|c| [c[0], c[1], 0.0]).collect()
}

/// The .vtu text of one particle frame.
pub fn vtu_string(s: &Snapshot) -> String {
    let n = s.len();
    let mut out = String::new();
    out.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt32\">\n");
    let _ = writeln!(out, "  <UnstructuredGrid>\n    <Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">");
    out.push_str("      <PointData Scalars=\"density\" Vectors=\"velocity\">\n");
    data_array(&mut out, "velocity", "Float32", 3, bytemuck::cast_slice(&to3(s.dim, &s.vel)));
    data_array(&mut out, "density", "Float32", 1, bytemuck::cast_slice(&s.rho));
    data_array(&mut out, "pressure", "Float32", 1, bytemuck::cast_slice(&s.p));
    data_array(&mut out, "phase", "UInt32", 1, bytemuck::cast_slice(&s.phase));
    data_array(&mut out, "id", "UInt32", 1, bytemuck::cast_slice(&s.id));
    out.push_str("      </PointData>\n      <Points>\n");
    data_array(&mut out, "Points", "Float32", 3, bytemuck::cast_slice(&to3(s.dim, &s.pos)));
    out.push_str("      </Points>\n      <Cells>\n");
    let conn: Vec<i32> = (0..n as i32).collect();
    let offs: Vec<i32> = (1..=n as i32).collect();
    let types: Vec<u8> = vec![1u8; n]; // VTK_VERTEX
    data_array(&mut out, "connectivity", "Int32", 1, bytemuck::cast_slice(&conn));
    data_array(&mut out, "offsets", "Int32", 1, bytemuck::cast_slice(&offs));
    data_array(&mut out, "types", "UInt8", 1, &types);
    out.push_str("      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n");
    out
}

/// Write one frame.
pub fn write_vtu(path: &Path, s: &Snapshot) -> Result<()> {
    write_atomic(path, vtu_string(s).as_bytes())
}

/// Write the .pvd collection listing (time, file name) pairs.
pub fn write_pvd(path: &Path, frames: &[(f64, String)]) -> Result<()> {
    let mut out = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n  <Collection>\n",
    );
    for (t, f) in frames {
        let _ = writeln!(out, "    <DataSet timestep=\"{t:.9e}\" group=\"\" part=\"0\" file=\"{f}\"/>");
    }
    out.push_str("  </Collection>\n</VTKFile>\n");
    write_atomic(path, out.as_bytes())
}

/// Write a .pvtu that joins the .vtu `pieces` (one per MPI rank, same folder) into one data set.
pub fn write_pvtu(path: &Path, pieces: &[String]) -> Result<()> {
    let mut out = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"PUnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt32\">\n  <PUnstructuredGrid GhostLevel=\"0\">\n    <PPointData Scalars=\"density\" Vectors=\"velocity\">\n",
    );
    for (name, ty, nc) in [
        ("velocity", "Float32", 3),
        ("density", "Float32", 1),
        ("pressure", "Float32", 1),
        ("phase", "UInt32", 1),
        ("id", "UInt32", 1),
    ] {
        let _ = writeln!(out, "      <PDataArray type=\"{ty}\" Name=\"{name}\" NumberOfComponents=\"{nc}\"/>");
    }
    out.push_str("    </PPointData>\n    <PPoints>\n      <PDataArray type=\"Float32\" Name=\"Points\" NumberOfComponents=\"3\"/>\n    </PPoints>\n");
    for p in pieces {
        let _ = writeln!(out, "    <Piece Source=\"{p}\"/>");
    }
    out.push_str("  </PUnstructuredGrid>\n</VTKFile>\n");
    write_atomic(path, out.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn base64_known_vectors() {
        assert_eq!(base64(b""), "");
        assert_eq!(base64(b"f"), "Zg==");
        assert_eq!(base64(b"fo"), "Zm8=");
        assert_eq!(base64(b"foo"), "Zm9v");
        assert_eq!(base64(b"foobar"), "Zm9vYmFy");
    }
}
