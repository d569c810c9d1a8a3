//! The generated tables and charts of README.md and docs/*.md match the result files they are made from
//! (`sphgpu docs` rewrites them; this test fails when someone edits a table by hand or commits a
//! new result without regenerating).

use std::path::{Path, PathBuf};

#[test]
fn generated_doc_tables_match_their_result_files() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let files: Vec<PathBuf> =
        sphgpu::docs::DOC_FILES.iter().map(PathBuf::from).filter(|p| root.join(p).exists()).collect();
    assert!(files.iter().any(|f| f.ends_with("validation.md")), "docs/validation.md is missing");
    let stale = sphgpu::docs::regenerate(root, &files, true).unwrap_or_else(|e| panic!("{e:#}"));
    assert!(stale.is_empty(), "stale generated tables in {stale:?}: run `sphgpu docs` in the repository root");
    // and the docs do carry generated tables (a test over no blocks would prove nothing)
    let text = std::fs::read_to_string(root.join("docs/validation.md")).unwrap();
    assert!(text.matches("<!-- generated: table ").count() >= 8);
    assert!(text.matches("<!-- generated: chart ").count() >= 1);
}
