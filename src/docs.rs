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
//!
//! Charts the same way, from the same kind of files:
//!
//! ```text
//! <!-- generated: chart FILE [FILE ...] | X_KEY, Y_KEY[=Label], ... | png=PATH; OPTION; ... -->
//! ![title](PATH)
//! <!-- end generated -->
//! ```
//!
//! one line with points per Y_KEY (and per value of `group=KEY [KEY ...]`, `$file` for one per
//! file; with one Y_KEY a grouped series is named by its group alone: the values joined by `, `,
//! or `legend=TEMPLATE` with `{KEY}` for each value, `legend={backend}, h/dr = {h_over_dr}`), points
//! sorted by x, rows whose x or y is not a finite number left out (a ladder rung that stopped).
//! A Y_KEY may also be `mean(KEY KEY ...)`, the mean of those keys in the row (the mean RMS error
//! of the two cavity profiles), or `abs(KEY)` (a signed error on a log axis). Options, `;`-separated: `png=PATH` (required; relative to the
//! Markdown file), `title=TEXT`, `x_label=TEXT`, `y_label=TEXT`, `group=KEY ...`, `legend=TEMPLATE`, `where=KEY=VALUE`,
//! `log` (both axes), `log_x`, `log_y` (values of zero or less are left out there), `points`
//! (markers without lines), `pareto` (a dashed Pareto front over every point drawn: no other point
//! has both a smaller x and a smaller y, as the accuracy-against-speed charts want; when one point
//! dominates all, its series is named the front instead). `sphgpu docs` redraws the PNG; `--check` rebuilds the chart's data (so a chart whose
//! file lost a column fails) and fails when the PNG is missing, but does not compare pixels.

use anyhow::{anyhow, bail, Context, Result};
use std::path::{Path, PathBuf};

const OPEN: &str = "<!-- generated: table ";
const OPEN_CHART: &str = "<!-- generated: chart ";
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

/// A key's value as plain text for filters and groups: `$file` is the file's stem, a missing key
/// the empty string.
fn text_of(row: &Row, stem: &str, key: &str) -> Result<String> {
    if key == "$file" {
        return Ok(stem.to_string());
    }
    lookup(row, key).map(|v| format_value(&v, "")).transpose().map(Option::unwrap_or_default)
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
        // a fit that found nothing (droplet_refit_linear.csv) stays a word under any format
        (Value::String(s), _) if s.trim() == "no fit" => "no fit".to_string(),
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
    for (path, stem, row) in spec_rows(&spec.files, base)? {
        if let Some((k, want)) = &spec.filter {
            if &text_of(&row, &stem, k)? != want {
                continue;
            }
        }
        let mut cells = Vec::new();
        for c in &spec.columns {
            let cell = if c.key == "$file" {
                stem.clone()
            } else {
                let v = lookup(&row, &c.key).ok_or_else(|| anyhow!("{}: no `{}` in a row", path.display(), c.key))?;
                format_value(&v, &c.format).with_context(|| format!("{}: column `{}`", path.display(), c.key))?
            };
            cells.push(cell);
        }
        out.push_str(&format!("| {} |\n", cells.join(" | ")));
    }
    Ok(out)
}

/// A parsed chart header.
#[derive(Debug, Clone, PartialEq)]
struct ChartSpec {
    files: Vec<String>,
    x: String,
    /// (key, legend label)
    ys: Vec<(String, String)>,
    png: String,
    title: String,
    x_label: String,
    y_label: String,
    group: Vec<String>,
    legend: Option<String>,
    filter: Option<(String, String)>,
    log_x: bool,
    log_y: bool,
    points: bool,
    pareto: bool,
}

fn parse_chart_spec(s: &str) -> Result<ChartSpec> {
    let mut parts = s.splitn(3, '|').map(str::trim);
    let files: Vec<String> = parts.next().unwrap_or("").split_whitespace().map(String::from).collect();
    if files.is_empty() {
        bail!("no result file named");
    }
    let keys: Vec<&str> = parts
        .next()
        .ok_or_else(|| anyhow!("no `X_KEY, Y_KEY, ...` after `|`"))?
        .split(',')
        .map(str::trim)
        .filter(|k| !k.is_empty())
        .collect();
    if keys.len() < 2 {
        bail!("a chart needs an x key and at least one y key (`X_KEY, Y_KEY, ...`)");
    }
    let ys = keys[1..]
        .iter()
        .map(|k| match k.split_once('=') {
            Some((a, b)) => (a.trim().to_string(), b.trim().to_string()),
            None => (k.to_string(), k.to_string()),
        })
        .collect();
    let mut c = ChartSpec {
        files,
        x: keys[0].to_string(),
        ys,
        png: String::new(),
        title: String::new(),
        x_label: keys[0].to_string(),
        y_label: String::new(),
        group: Vec::new(),
        legend: None,
        filter: None,
        log_x: false,
        log_y: false,
        points: false,
        pareto: false,
    };
    for o in parts.next().unwrap_or("").split(';').map(str::trim).filter(|o| !o.is_empty()) {
        let (k, v) = o.split_once('=').map_or((o, ""), |(k, v)| (k.trim(), v.trim()));
        match k {
            "png" => c.png = v.to_string(),
            "title" => c.title = v.to_string(),
            "x_label" => c.x_label = v.to_string(),
            "y_label" => c.y_label = v.to_string(),
            "group" => c.group = v.split_whitespace().map(String::from).collect(),
            "legend" => c.legend = Some(v.to_string()),
            "where" => {
                let (a, b) = v.split_once('=').ok_or_else(|| anyhow!("expected `where=KEY=VALUE`, got `{o}`"))?;
                c.filter = Some((a.trim().to_string(), b.trim().to_string()));
            }
            "log" => (c.log_x, c.log_y) = (true, true),
            "log_x" => c.log_x = true,
            "log_y" => c.log_y = true,
            "points" => c.points = true,
            "pareto" => c.pareto = true,
            _ => bail!(
                "unknown chart option `{k}`; the options are png, title, x_label, y_label, group, legend, where, \
                 log, log_x, log_y, points, pareto"
            ),
        }
    }
    if let Some(t) = &c.legend {
        // every `{KEY}` of the template must be a group key, and a template needs one
        let keys: Vec<&str> = t.split('{').skip(1).filter_map(|p| p.split_once('}').map(|q| q.0)).collect();
        if keys.is_empty() {
            bail!("`legend={t}` has no `{{KEY}}`; write the group keys' values into it, `legend=h/dr = {{h_over_dr}}`");
        }
        if let Some(k) = keys.iter().find(|k| !c.group.iter().any(|g| g == *k)) {
            bail!("`legend={t}` names `{{{k}}}`, which is not a group key (`group={}`)", c.group.join(" "));
        }
        if let Some(g) = c.group.iter().find(|g| !keys.contains(&g.as_str())) {
            bail!("`legend={t}` leaves out the group key `{g}`, so series that differ only in it would merge; add `{{{g}}}`");
        }
    }
    if !c.png.ends_with(".png") {
        bail!("a chart needs `png=PATH.png` among its options (after the second `|`)");
    }
    if c.y_label.is_empty() {
        c.y_label = c.ys.iter().map(|y| y.1.as_str()).collect::<Vec<_>>().join(", ");
    }
    Ok(c)
}

/// A cell as a number: JSON numbers, and CSV cells that parse (NaN included, dropped later).
fn as_f64(v: &serde_json::Value) -> Option<f64> {
    match v {
        serde_json::Value::Number(n) => n.as_f64(),
        serde_json::Value::String(s) => s.trim().parse().ok(),
        _ => None,
    }
}

/// A chart's y value in a row: a key, `abs(KEY)` or `mean(KEY KEY ...)`.
fn y_value(row: &Row, key: &str) -> Result<f64> {
    let one = |k: &str| -> Result<f64> {
        let v = lookup(row, k).ok_or_else(|| anyhow!("no `{k}` in a row"))?;
        as_f64(&v).ok_or_else(|| anyhow!("`{k}` is not a number"))
    };
    if let Some(k) = key.strip_prefix("abs(").and_then(|k| k.strip_suffix(')')) {
        return Ok(one(k.trim())?.abs());
    }
    match key.strip_prefix("mean(").and_then(|k| k.strip_suffix(')')) {
        Some(keys) => {
            let keys: Vec<&str> = keys.split_whitespace().collect();
            if keys.is_empty() {
                bail!("`{key}` names no key (write `mean(KEY KEY ...)`)");
            }
            Ok(keys.iter().map(|k| one(k)).sum::<Result<f64>>()? / keys.len() as f64)
        }
        None => one(key),
    }
}

/// Rows, each with its file's path and stem (for `$file`).
type FileRows = Vec<(PathBuf, String, Row)>;

/// The rows of every file named.
fn spec_rows(files: &[String], base: &Path) -> Result<FileRows> {
    let mut out = Vec::new();
    for f in files {
        let path = base.join(f);
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        let rows = if f.ends_with(".json") { json_rows(&text) } else { csv_rows(&text) }
            .with_context(|| format!("parsing {}", path.display()))?;
        let stem = Path::new(f).file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_default();
        out.extend(rows.into_iter().map(|r| (path.clone(), stem.clone(), r)));
    }
    Ok(out)
}

/// The chart of one block, and the Markdown image line that stands for it.
fn build_chart(spec: &ChartSpec, base: &Path) -> Result<(crate::output::plots::Chart, String)> {
    use crate::output::plots::{Chart, Series, Style};
    // series in the order their group first appears, one per y key within a group
    let mut series: Vec<Series> = Vec::new();
    for (path, stem, row) in spec_rows(&spec.files, base)? {
        if let Some((k, want)) = &spec.filter {
            if &text_of(&row, &stem, k)? != want {
                continue;
            }
        }
        let group = match &spec.legend {
            Some(t) => {
                let mut g = t.clone();
                for k in &spec.group {
                    g = g.replace(&format!("{{{k}}}"), &text_of(&row, &stem, k)?);
                }
                g
            }
            None => spec.group.iter().map(|k| text_of(&row, &stem, k)).collect::<Result<Vec<_>>>()?.join(", "),
        };
        let p = path.display();
        let x = lookup(&row, &spec.x).ok_or_else(|| anyhow!("{p}: no `{}` in a row", spec.x))?;
        let x = as_f64(&x).ok_or_else(|| anyhow!("{p}: `{}` is not a number", spec.x))?;
        let style = if spec.points { Style::Points } else { Style::LinePoints };
        for (key, label) in &spec.ys {
            let y = y_value(&row, key).with_context(|| format!("{p}"))?;
            let name = match (group.is_empty(), spec.ys.len()) {
                (true, _) => label.clone(),
                (false, 1) => group.clone(), // one y key: the group names its series
                _ => format!("{group}: {label}"),
            };
            match series.iter_mut().find(|s| s.label == name) {
                Some(s) => s.points.push((x, y)),
                None => series.push(Series { label: name, points: vec![(x, y)], style }),
            }
        }
    }
    // a log axis cannot show zero or less (an exact zero error): such points go with the non-finite
    for s in &mut series {
        s.points
            .retain(|p| p.0.is_finite() && p.1.is_finite() && (!spec.log_x || p.0 > 0.0) && (!spec.log_y || p.1 > 0.0));
        s.points.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    series.retain(|s| !s.points.is_empty());
    if series.is_empty() {
        bail!("the chart {} has no finite point in {}", spec.png, spec.files.join(" "));
    }
    if spec.pareto {
        crate::validate::analytic::mark_pareto_front(&mut series);
    }
    let mut chart = Chart {
        title: spec.title.clone(),
        x_label: spec.x_label.clone(),
        y_label: spec.y_label.clone(),
        log_x: spec.log_x,
        log_y: spec.log_y,
        series,
        ..Default::default()
    };
    // the legend goes where it hides the fewest points
    chart.legend = crate::output::plots::quiet_corner(&chart).with_context(|| format!("chart {}", spec.png))?;
    let alt = if spec.title.is_empty() { spec.png.clone() } else { spec.title.clone() };
    Ok((chart, format!("![{alt}]({})\n", spec.png)))
}

/// Rewrite every generated block of a Markdown text; `base` is the folder its paths are
/// relative to. Errors name the line of the block.
pub fn render(md: &str, base: &Path) -> Result<String> {
    render_with(md, base, false)
}

/// [`render`], drawing each chart's PNG when `draw` is set; without it a chart's PNG must exist.
fn render_with(md: &str, base: &Path, draw: bool) -> Result<String> {
    let mut out = String::with_capacity(md.len());
    let mut lines = md.split_inclusive('\n').enumerate();
    while let Some((no, line)) = lines.next() {
        out.push_str(line);
        let t = line.trim();
        let (rest, chart) = match (t.strip_prefix(OPEN), t.strip_prefix(OPEN_CHART)) {
            (Some(r), _) => (r, false),
            (_, Some(r)) => (r, true),
            _ => continue,
        };
        let what = if chart { "chart" } else { "table" };
        let spec_text =
            rest.strip_suffix("-->").ok_or_else(|| anyhow!("line {}: the block header must end with `-->`", no + 1))?;
        let body = if chart {
            let spec = parse_chart_spec(spec_text).with_context(|| format!("line {}: generated chart", no + 1))?;
            let (c, md_line) = build_chart(&spec, base).with_context(|| format!("line {}", no + 1))?;
            let png = base.join(&spec.png);
            if draw {
                crate::output::plots::line_chart(&png, &c).with_context(|| format!("line {}", no + 1))?;
            } else if !png.exists() {
                bail!("line {}: the chart {} is missing: run `sphgpu docs` to draw it", no + 1, png.display());
            }
            md_line
        } else {
            let spec = parse_spec(spec_text).with_context(|| format!("line {}: generated table", no + 1))?;
            render_table(&spec, base).with_context(|| format!("line {}", no + 1))?
        };
        let mut closed = false;
        for (_, l) in lines.by_ref() {
            if l.trim() == CLOSE {
                out.push_str(&body);
                out.push_str(l);
                closed = true;
                break;
            }
        }
        if !closed {
            bail!("line {}: generated {what} without `{CLOSE}`", no + 1);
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
        let new = render_with(&text, base, !check).with_context(|| path.display().to_string())?;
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

    /// Each series of a chart as (label, points).
    fn labelled_points(c: &crate::output::plots::Chart) -> Vec<(String, Vec<(f64, f64)>)> {
        c.series.iter().map(|s| (s.label.clone(), s.points.clone())).collect()
    }

    #[test]
    fn charts_from_csv_with_groups_skip_stopped_rows_and_need_their_png() {
        let dir = std::env::temp_dir().join(format!("sphgpu-docs-chart-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("img")).unwrap();
        std::fs::write(
            dir.join("l.csv"),
            "resolution,rms_u,rms_v,configuration\n128,0.05,0.04,cuda pb1\n64,0.17,0.20,cpu pb1\n\
             64,0.11,0.13,cpu pt100\n256,NaN,NaN,cuda pt100\n",
        )
        .unwrap();
        let head = "<!-- generated: chart l.csv | resolution, rms_u=RMS u, rms_v=RMS v | png=img/c.png; \
                    title=Re 10000, ladder; group=configuration; log -->\n";
        let md = format!("{head}old\n<!-- end generated -->\n");
        // the check (draw = false) wants the PNG; drawing makes it, and the block is its image line
        let e = format!("{:#}", render(&md, &dir).unwrap_err());
        assert!(e.contains("is missing") && e.contains("sphgpu docs"), "{e}");
        let out = render_with(&md, &dir, true).unwrap();
        assert_eq!(out, format!("{head}![Re 10000, ladder](img/c.png)\n<!-- end generated -->\n"));
        assert!(std::fs::metadata(dir.join("img/c.png")).unwrap().len() > 1000);
        assert_eq!(render(&out, &dir).unwrap(), out);
        // the series: per group and y key, sorted by x, the NaN rung (a stopped run) left out
        let spec =
            parse_chart_spec(head.trim().strip_prefix(OPEN_CHART).unwrap().strip_suffix("-->").unwrap()).unwrap();
        let (c, _) = build_chart(&spec, &dir).unwrap();
        let got = labelled_points(&c);
        assert_eq!(
            got,
            vec![
                ("cuda pb1: RMS u".to_string(), vec![(128.0, 0.05)]),
                ("cuda pb1: RMS v".to_string(), vec![(128.0, 0.04)]),
                ("cpu pb1: RMS u".to_string(), vec![(64.0, 0.17)]),
                ("cpu pb1: RMS v".to_string(), vec![(64.0, 0.20)]),
                ("cpu pt100: RMS u".to_string(), vec![(64.0, 0.11)]),
                ("cpu pt100: RMS v".to_string(), vec![(64.0, 0.13)]),
            ]
        );
        assert!(c.log_x && c.log_y);
        assert_eq!(c.y_label, "RMS u, RMS v");
        // a filter keeps one group; bad headers name what is wrong
        let one = "l.csv | resolution, rms_u | png=img/d.png; where=configuration=cpu pt100";
        let (c, _) = build_chart(&parse_chart_spec(one).unwrap(), &dir).unwrap();
        assert_eq!(c.series.len(), 1);
        assert_eq!(c.series[0].points, vec![(64.0, 0.11)]);
        let e = format!("{:#}", parse_chart_spec("l.csv | resolution, rms_u | title=x").unwrap_err());
        assert!(e.contains("png="), "{e}");
        let e = format!("{:#}", parse_chart_spec("l.csv | resolution, rms_u | png=a.png; colour=red").unwrap_err());
        assert!(e.contains("unknown chart option `colour`"), "{e}");
        let e = format!("{:#}", parse_chart_spec("l.csv | resolution | png=a.png").unwrap_err());
        assert!(e.contains("at least one y key"), "{e}");
        let e = format!(
            "{:#}",
            build_chart(&parse_chart_spec("l.csv | resolution, nope | png=a.png").unwrap(), &dir).unwrap_err()
        );
        assert!(e.contains("no `nope`"), "{e}");
        // accuracy against speed: the mean of two keys as markers, and the Pareto front over all
        // groups (the cpu point at 3 s is slower and worse than the gpu one at 2 s, so not on it)
        std::fs::write(
            dir.join("t.csv"),
            "wall_s,rms_u,rms_v,configuration\n1,0.5,0.25,gpu\n2,0.25,0.25,gpu\n3,0.5,0.5,cpu\n\
             4,0.125,0.0625,cpu\n",
        )
        .unwrap();
        let spec = "t.csv | wall_s, mean(rms_u rms_v)=mean RMS | png=img/e.png; group=configuration; points; pareto";
        let (c, _) = build_chart(&parse_chart_spec(spec).unwrap(), &dir).unwrap();
        let got = labelled_points(&c);
        assert_eq!(
            got,
            vec![
                ("gpu".to_string(), vec![(1.0, 0.375), (2.0, 0.25)]),
                ("cpu".to_string(), vec![(3.0, 0.5), (4.0, 0.09375)]),
                ("Pareto front".to_string(), vec![(1.0, 0.375), (2.0, 0.25), (4.0, 0.09375)]),
            ]
        );
        assert_eq!(c.series[0].style, crate::output::plots::Style::Points);
        // several group keys, named by a template; a template naming another key is refused
        let spec =
            "t.csv | wall_s, rms_u | png=img/f.png; group=configuration rms_v; legend={configuration} at {rms_v}";
        let (c2, _) = build_chart(&parse_chart_spec(spec).unwrap(), &dir).unwrap();
        let labels: Vec<&str> = c2.series.iter().map(|s| s.label.as_str()).collect();
        assert_eq!(labels, ["gpu at 0.25", "cpu at 0.5", "cpu at 0.0625"]);
        let spec = "t.csv | wall_s, rms_u | png=img/f.png; group=configuration rms_v";
        let (c2, _) = build_chart(&parse_chart_spec(spec).unwrap(), &dir).unwrap();
        assert_eq!(c2.series[0].label, "gpu, 0.25");
        let e = format!(
            "{:#}",
            parse_chart_spec("t.csv | wall_s, rms_u | png=a.png; group=configuration; legend={wall_s}").unwrap_err()
        );
        assert!(e.contains("`{wall_s}`, which is not a group key"), "{e}");
        let e = format!(
            "{:#}",
            parse_chart_spec("t.csv | wall_s, rms_u | png=a.png; group=configuration rms_v; legend={rms_v}")
                .unwrap_err()
        );
        assert!(e.contains("leaves out the group key `configuration`"), "{e}");
        let e = format!(
            "{:#}",
            parse_chart_spec("t.csv | wall_s, rms_u | png=a.png; group=configuration; legend=no key").unwrap_err()
        );
        assert!(e.contains("has no `{KEY}`"), "{e}");
        // several y keys in a group: `group: label`; the legend goes where quiet_corner puts it
        let spec = "t.csv | wall_s, rms_u=u, rms_v=v | png=img/g.png; group=configuration; log";
        let (c3, _) = build_chart(&parse_chart_spec(spec).unwrap(), &dir).unwrap();
        let labels: Vec<&str> = c3.series.iter().map(|s| s.label.as_str()).collect();
        assert_eq!(labels, ["gpu: u", "gpu: v", "cpu: u", "cpu: v"]);
        assert_eq!(c3.legend, crate::output::plots::quiet_corner(&c3).unwrap());
        // one point that dominates all others: no front series, its own series is named the front;
        // a zero on a log axis is left out rather than failing the chart
        std::fs::write(dir.join("u.csv"), "wall_s,err,configuration\n1,0.1,gpu\n2,0.5,cpu\n3,0,cpu\n").unwrap();
        let spec = "u.csv | wall_s, err | png=img/h.png; group=configuration; points; pareto; log";
        let (c4, _) = build_chart(&parse_chart_spec(spec).unwrap(), &dir).unwrap();
        let got = labelled_points(&c4);
        assert_eq!(
            got,
            [("gpu (the Pareto front)".to_string(), vec![(1.0, 0.1)]), ("cpu".to_string(), vec![(2.0, 0.5)])]
        );
        assert_eq!(c.series[2].style, crate::output::plots::Style::Dashed);
        let e = format!(
            "{:#}",
            build_chart(&parse_chart_spec("t.csv | wall_s, mean() | png=a.png").unwrap(), &dir).unwrap_err()
        );
        assert!(e.contains("names no key"), "{e}");
        let e = format!(
            "{:#}",
            build_chart(&parse_chart_spec("t.csv | wall_s, mean(rms_u rms_w) | png=a.png").unwrap(), &dir).unwrap_err()
        );
        assert!(e.contains("no `rms_w`"), "{e}");
        let row: Row = vec![("e".into(), serde_json::json!(-0.75)), ("f".into(), serde_json::json!("0.25"))];
        assert_eq!(y_value(&row, "abs(e)").unwrap(), 0.75);
        assert_eq!(y_value(&row, "mean(e f)").unwrap(), -0.25);
        std::fs::remove_dir_all(&dir).ok();
    }
}
