//! Generated tables in the Markdown docs: `sphgpu docs` rewrites every block
//!
//! ```text
//! <!-- generated: table FILE [FILE ...] | COLUMN, COLUMN, ... [| where KEY=VALUE] -->
//! ...the table, rewritten...
//! <!-- end generated -->
//! ```
//!
//! from the result files it names (CSV with a header line, or JSON: an object is one row, an
//! array one row per element), so the tables in docs/ are never typed by hand and
//! `sphgpu docs --check` (run by the tests) fails when one no longer matches its files.
//! FILE is relative to the Markdown file's folder. A COLUMN is `KEY[:FORMAT][=Header]`: KEY a
//! CSV column name or a dotted JSON path (`errors.rms_u`, `backend.device`), or `$file` for the
//! file's name without extension. FORMAT: `4` (fixed, 4 decimals), `e2` (scientific), `%1`
//! (percent of a fraction, 1 decimal, signed), `i` (integer with thousands separators), `pf`
//! (a boolean as pass / FAIL); none: the value as written.

use anyhow::{anyhow, bail, Context, Result};
use std::path::{Path, PathBuf};

const OPEN: &str = "<!-- generated: table ";
const CLOSE: &str = "<!-- end generated -->";

/// The Markdown files `sphgpu docs` keeps current, relative to the repository root.
pub const DOC_FILES: [&str; 4] = ["README.md", "docs/validation.md", "docs/performance.md", "docs/stability.md"];

/// One column of a generated table.
#[derive(Debug, Clone, PartialEq)]
struct Column {
    key: String,
    format: String,
    header: String,
}

/// A parsed block header.
#[derive(Debug, Clone, PartialEq)]
struct Spec {
    files: Vec<String>,
    columns: Vec<Column>,
    filter: Option<(String, String)>,
}

fn parse_spec(s: &str) -> Result<Spec> {
    let mut parts = s.split('|').map(str::trim);
    let files: Vec<String> = parts.next().unwrap_or("").split_whitespace().map(String::from).collect();
    if files.is_empty() {
        bail!("no result file named");
    }
    let cols = parts.next().ok_or_else(|| anyhow!("no columns after `|`"))?;
    let mut columns = Vec::new();
    for c in cols.split(',').map(str::trim).filter(|c| !c.is_empty()) {
        let (kf, header) = match c.split_once('=') {
            Some((a, b)) => (a.trim(), b.trim().to_string()),
            None => (c, String::new()),
        };
        let (key, format) = match kf.split_once(':') {
            Some((k, f)) => (k.trim().to_string(), f.trim().to_string()),
            None => (kf.to_string(), String::new()),
        };
        let header = if header.is_empty() { key.clone() } else { header };
        columns.push(Column { key, format, header });
    }
    if columns.is_empty() {
        bail!("no columns");
    }
    let filter = match parts.next() {
        Some(w) => {
            let w = w.strip_prefix("where").ok_or_else(|| anyhow!("expected `where KEY=VALUE`, got `{w}`"))?;
            let (k, v) = w.split_once('=').ok_or_else(|| anyhow!("expected `where KEY=VALUE`"))?;
            Some((k.trim().to_string(), v.trim().to_string()))
        }
        None => None,
    };
    Ok(Spec { files, columns, filter })
}

/// A row: (key, value) pairs, values as JSON so numbers keep their type.
type Row = Vec<(String, serde_json::Value)>;

fn csv_rows(text: &str) -> Result<Vec<Row>> {
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<String> = split_csv(lines.next().ok_or_else(|| anyhow!("empty CSV"))?);
    let mut rows = Vec::new();
    for l in lines {
        let cells = split_csv(l);
        let row = header.iter().zip(cells).map(|(h, c)| (h.clone(), serde_json::Value::String(c))).collect();
        rows.push(row);
    }
    Ok(rows)
}

/// Split one CSV line, honouring double quotes.
fn split_csv(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    for ch in line.chars() {
        match ch {
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cur)),
            _ => cur.push(ch),
        }
    }
    out.push(cur);
    out
}

fn json_rows(text: &str) -> Result<Vec<Row>> {
    let v: serde_json::Value = serde_json::from_str(text)?;
    let items = match v {
        serde_json::Value::Array(a) => a,
        o => vec![o],
    };
    Ok(items.into_iter().map(|o| vec![("".to_string(), o)]).collect())
}

/// The value of `key` in a row: a CSV column, or a dotted path into the JSON object.
fn lookup(row: &Row, key: &str) -> Option<serde_json::Value> {
    if let Some((_, v)) = row.iter().find(|(k, _)| k == key) {
        return Some(v.clone());
    }
    let (_, root) = row.iter().find(|(k, _)| k.is_empty())?;
    let mut cur = root;
    for part in key.split('.') {
        cur = match cur {
            serde_json::Value::Object(m) => m.get(part)?,
            serde_json::Value::Array(a) => a.get(part.parse::<usize>().ok()?)?,
            _ => return None,
        };
    }
    Some(cur.clone())
}

fn thousands(v: i64) -> String {
    let s = v.unsigned_abs().to_string();
    let mut out = String::new();
    for (k, ch) in s.chars().enumerate() {
        if k > 0 && (s.len() - k) % 3 == 0 {
            out.push(',');
        }
        out.push(ch);
    }
    if v < 0 {
        format!("-{out}")
    } else {
        out
    }
}

fn format_value(v: &serde_json::Value, f: &str) -> Result<String> {
    use serde_json::Value;
    Ok(match (v, f) {
        (Value::Null, _) => String::new(),
        (Value::Bool(b), "pf") => (if *b { "pass" } else { "FAIL" }).to_string(),
        (Value::Bool(b), _) => (if *b { "yes" } else { "no" }).to_string(),
        (Value::String(s), "") | (Value::String(s), "pf") => s.clone(),
        (Value::String(s), f) => {
            // a CSV cell under a numeric format
            let x: f64 = s.trim().parse().map_err(|_| anyhow!("`{s}` is not a number (format `{f}`)"))?;
            let n = serde_json::Number::from_f64(x).ok_or_else(|| anyhow!("`{s}` is not finite"))?;
            format_value(&Value::Number(n), f)?
        }
        (Value::Number(n), f) => {
            let x = n.as_f64().unwrap_or(f64::NAN);
            if f.is_empty() {
                n.to_string()
            } else if f == "i" {
                thousands(x.round() as i64)
            } else if let Some(d) = f.strip_prefix('e') {
                let d: usize = d.parse().with_context(|| format!("format `{f}`"))?;
                format!("{x:.d$e}")
            } else if let Some(d) = f.strip_prefix('%') {
                let d: usize = d.parse().with_context(|| format!("format `{f}`"))?;
                format!("{:+.d$}%", 100.0 * x)
            } else {
                let d: usize = f.parse().with_context(|| format!("format `{f}`"))?;
                format!("{x:.d$}")
            }
        }
        (other, _) => other.to_string(),
    })
}

/// The Markdown table of one block.
fn render_table(spec: &Spec, base: &Path) -> Result<String> {
    let mut out = String::new();
    out.push_str(&format!("| {} |\n", spec.columns.iter().map(|c| c.header.as_str()).collect::<Vec<_>>().join(" | ")));
    out.push_str(&format!("|{}\n", "---|".repeat(spec.columns.len())));
    for f in &spec.files {
        let path = base.join(f);
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        let rows = if f.ends_with(".json") { json_rows(&text) } else { csv_rows(&text) }
            .with_context(|| format!("parsing {}", path.display()))?;
        let stem = Path::new(f).file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_default();
        for row in rows {
            if let Some((k, want)) = &spec.filter {
                let got = lookup(&row, k).map(|v| format_value(&v, "")).transpose()?.unwrap_or_default();
                if &got != want {
                    continue;
                }
            }
            let mut cells = Vec::new();
            for c in &spec.columns {
                let cell = if c.key == "$file" {
                    stem.clone()
                } else {
                    let v =
                        lookup(&row, &c.key).ok_or_else(|| anyhow!("{}: no `{}` in a row", path.display(), c.key))?;
                    format_value(&v, &c.format).with_context(|| format!("{}: column `{}`", path.display(), c.key))?
                };
                cells.push(cell);
            }
            out.push_str(&format!("| {} |\n", cells.join(" | ")));
        }
    }
    Ok(out)
}

/// Rewrite every generated block of a Markdown text; `base` is the folder its paths are
/// relative to. Errors name the line of the block.
pub fn render(md: &str, base: &Path) -> Result<String> {
    let mut out = String::with_capacity(md.len());
    let mut lines = md.split_inclusive('\n').enumerate();
    while let Some((no, line)) = lines.next() {
        out.push_str(line);
        let t = line.trim();
        let Some(rest) = t.strip_prefix(OPEN) else { continue };
        let spec_text =
            rest.strip_suffix("-->").ok_or_else(|| anyhow!("line {}: the block header must end with `-->`", no + 1))?;
        let spec = parse_spec(spec_text).with_context(|| format!("line {}: generated table", no + 1))?;
        let mut closed = false;
        for (_, l) in lines.by_ref() {
            if l.trim() == CLOSE {
                out.push_str(&render_table(&spec, base).with_context(|| format!("line {}", no + 1))?);
                out.push_str(l);
                closed = true;
                break;
            }
        }
        if !closed {
            bail!("line {}: generated table without `{CLOSE}`", no + 1);
        }
    }
    Ok(out)
}

/// Regenerate (or, with `check`, only compare) the blocks of each file; returns the files that
/// changed (or would change).
pub fn regenerate(root: &Path, files: &[PathBuf], check: bool) -> Result<Vec<PathBuf>> {
    let mut changed = Vec::new();
    for f in files {
        let path = if f.is_absolute() { f.clone() } else { root.join(f) };
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        let base = path.parent().unwrap_or(Path::new("."));
        let new = render(&text, base).with_context(|| path.display().to_string())?;
        if new != text {
            changed.push(f.clone());
            if !check {
                crate::output::write_atomic(&path, new.as_bytes())?;
            }
        }
    }
    Ok(changed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_and_json_tables_with_formats_and_filter() {
        let dir = std::env::temp_dir().join(format!("sphgpu-docs-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join("l.csv"),
            "resolution,rms_u,configuration\n32,0.00861,cpu\n64,0.00452,\"cuda, b128\"\n",
        )
        .unwrap();
        std::fs::write(dir.join("r.json"), r#"{"errors":{"rms_u":0.0142},"pass":true,"steps":169146,"rel":0.0891}"#)
            .unwrap();
        let md = "x\n<!-- generated: table l.csv | resolution=N, rms_u:3=RMS u | where configuration=cuda, b128 -->\nold\n\
                  <!-- end generated -->\n<!-- generated: table r.json | $file=case, errors.rms_u:4, pass:pf, steps:i, rel:%1 -->\n\
                  <!-- end generated -->\ny\n";
        let out = render(md, &dir).unwrap();
        assert_eq!(
            out,
            "x\n<!-- generated: table l.csv | resolution=N, rms_u:3=RMS u | where configuration=cuda, b128 -->\n\
             | N | RMS u |\n|---|---|\n| 64 | 0.005 |\n<!-- end generated -->\n\
             <!-- generated: table r.json | $file=case, errors.rms_u:4, pass:pf, steps:i, rel:%1 -->\n\
             | case | errors.rms_u | pass | steps | rel |\n|---|---|---|---|---|\n| r | 0.0142 | pass | 169,146 | +8.9% |\n\
             <!-- end generated -->\ny\n"
        );
        // rendering is idempotent, and a missing key or an unclosed block is an error
        assert_eq!(render(&out, &dir).unwrap(), out);
        let bad = "<!-- generated: table r.json | nope -->\n<!-- end generated -->\n";
        assert!(format!("{:#}", render(bad, &dir).unwrap_err()).contains("no `nope`"));
        let open = "<!-- generated: table r.json | pass -->\n";
        assert!(format!("{:#}", render(open, &dir).unwrap_err()).contains("without"));
        std::fs::remove_dir_all(&dir).ok();
    }
}
