//! The project's structure, checked: the diagnostic codes and their
//! documentation agree.

use volgraph::diag::Code;

/// `docs/diagnostics.md` lists exactly the codes of [`Code`], in order, each
/// with the variant's one-line meaning.
#[test]
fn diagnostic_codes_equal_their_documentation() {
    let md = std::fs::read_to_string(crate::common::root().join("docs/diagnostics.md")).expect("docs/diagnostics.md");
    let documented: Vec<(String, String)> = md
        .lines()
        .filter_map(|l| {
            let cells: Vec<&str> = l.strip_prefix('|')?.strip_suffix('|')?.split(" | ").map(str::trim).collect();
            let code = cells.first()?;
            let is_code = code.len() == 4 && code.as_bytes()[0].is_ascii_uppercase() && code[1..].bytes().all(|b| b.is_ascii_digit());
            (is_code && cells.len() == 2).then(|| (code.to_string(), cells[1].to_string()))
        })
        .collect();
    let declared: Vec<(String, String)> = Code::ALL.iter().map(|c| (c.as_str().to_string(), c.meaning().to_string())).collect();
    for (d, c) in documented.iter().zip(&declared) {
        assert_eq!(d, c, "docs/diagnostics.md and diag::Code disagree");
    }
    assert_eq!(documented.len(), declared.len(), "docs/diagnostics.md lists {} codes, diag::Code has {}", documented.len(), declared.len());
    let mut texts: Vec<&str> = Code::ALL.iter().map(|c| c.as_str()).collect();
    texts.sort();
    texts.dedup();
    assert_eq!(texts.len(), Code::ALL.len(), "two variants share a code");
}
