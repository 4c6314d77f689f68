//! The prelude as items, so a shader holds only the part its code reaches.
//!
//! [`PRELUDE`] is split once (on first use) into items: each module-scope
//! declaration (`struct`, `const`, `fn`, `alias`, `var`, `override`) with
//! the comment lines right above it and the blank lines before those. A
//! comment block that stands alone (the prelude's heading) is an item
//! without a name, which every shader keeps. Each item knows the other
//! items its text names: whole identifiers as [`tokens`] reads them, so
//! comments, numbers and member accesses (`s.normal`) name nothing, and a
//! name is never matched as a prefix of a longer one.
//!
//! [`Prelude::select`] takes the code a shader holds besides the prelude
//! (generated code, node bodies, parameter structs, globals), finds the
//! items it names and, transitively, the items those name, and gives them
//! back in prelude order, so a shader's prelude reads like the prelude
//! with the unused items left out. Names the prelude uses but does not
//! declare (`NV`, `frame`, `lut_atlas`, `field_fetch`) are the compiler's.

use crate::registry::contract::{PRELUDE, Token, tokens};
use std::collections::HashMap;
use std::ops::Range;
use std::sync::OnceLock;

/// One item of the prelude.
#[derive(Debug)]
pub struct Item {
    /// The declared name (`None`: a comment block that belongs to no declaration).
    pub name: Option<&'static str>,
    /// Its text: blank lines before it, its comment lines, the declaration
    /// to the end of its last line. The items' texts, in order, are the prelude.
    pub text: &'static str,
    /// Whether `text` starts with a blank line.
    blank_before: bool,
    /// The other items it names (indices, sorted).
    deps: Vec<usize>,
}

/// The prelude split into items, and an index of their names.
#[derive(Debug)]
pub struct Prelude {
    pub items: Vec<Item>,
    by_name: HashMap<&'static str, usize>,
    /// Bit [`quick_key`] of every item's name.
    keys: [u64; 16],
}

/// [`PRELUDE`] split into items (once per process).
pub fn prelude() -> &'static Prelude {
    static SPLIT: OnceLock<Prelude> = OnceLock::new();
    SPLIT.get_or_init(|| Prelude::split(PRELUDE))
}

/// Calls `f` on each identifier `src` uses: comments, numbers (`1e5`,
/// `0xffu`) and member names after `.` (`s.normal`, `(*st).acc`) are no
/// uses. The same tokens as [`tokens`], without building them: this runs
/// over every shader's code.
fn for_each_used<'a>(src: &'a str, mut f: impl FnMut(&'a str)) {
    let b = src.as_bytes();
    let n = b.len();
    let mut i = 0;
    // Whether the last byte before `i` that is no white space and in no comment is `.`.
    let mut dot = false;
    while i < n {
        let c = b[i];
        if c.is_ascii_alphabetic() || c == b'_' {
            let start = i;
            i += 1;
            while i < n && (b[i].is_ascii_alphanumeric() || b[i] == b'_') {
                i += 1;
            }
            if !dot {
                f(&src[start..i]);
            }
            dot = false;
        } else if c <= b' ' {
            i += 1;
        } else if c == b'/' && b.get(i + 1) == Some(&b'/') {
            i = b[i..].iter().position(|&x| x == b'\n').map_or(n, |p| i + p);
        } else if c == b'/' && b.get(i + 1) == Some(&b'*') {
            // Block comments nest in WGSL.
            let mut depth = 0usize;
            while i < n {
                if b[i] == b'/' && b.get(i + 1) == Some(&b'*') {
                    depth += 1;
                    i += 2;
                } else if b[i] == b'*' && b.get(i + 1) == Some(&b'/') {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
        } else if c.is_ascii_digit() {
            while i < n && (b[i].is_ascii_alphanumeric() || b[i] == b'_' || b[i] == b'.') {
                // an exponent sign belongs to the number
                if (b[i] == b'e' || b[i] == b'E') && matches!(b.get(i + 1), Some(b'+' | b'-')) {
                    i += 1;
                }
                dot = b[i] == b'.';
                i += 1;
            }
        } else {
            dot = c == b'.';
            i += 1;
        }
    }
}

/// A cheap key of a name (its length and first and last bytes) for
/// [`Prelude::may_name`], which rules out most identifiers before hashing.
fn quick_key(name: &str) -> usize {
    let b = name.as_bytes();
    (b.len() * 31 + b[0] as usize * 7 + b[b.len() - 1] as usize) % 1024
}

/// The declarations of `src` at module scope: (keyword start, end after
/// the closing `;` or `}`, name), by brace depth on tokens.
fn declarations(src: &str) -> Vec<(usize, usize, &str)> {
    let toks = tokens(src);
    let mut out = Vec::new();
    let mut depth = 0i32;
    let mut pos = 0usize;
    // The declaration being read: (start of its keyword, its name once seen).
    let mut open: Option<(usize, Option<&str>)> = None;
    let mut after_var = false;
    for t in &toks {
        let (text, start) = match t {
            Token::Ident(s) | Token::Comment(s) | Token::Other(s) => (*s, pos),
        };
        pos += text.len();
        match t {
            Token::Ident(kw) if depth == 0 && open.is_none() && matches!(*kw, "fn" | "struct" | "const" | "alias" | "var" | "override") => {
                open = Some((start, None));
                after_var = *kw == "var";
            }
            Token::Ident(name) if depth == 0 => {
                if let Some((_, n @ None)) = &mut open {
                    // `var<private> name`: the address space is no name.
                    if !(after_var && matches!(*name, "private" | "workgroup" | "uniform" | "storage" | "function" | "read" | "read_write"))
                    {
                        *n = Some(*name);
                    }
                }
            }
            Token::Other(other) => {
                for (i, c) in other.char_indices() {
                    match c {
                        '{' => depth += 1,
                        '}' => {
                            depth -= 1;
                            if depth == 0
                                && let Some((s, Some(name))) = open.take()
                            {
                                out.push((s, start + i + 1, name));
                            }
                        }
                        ';' if depth == 0 => {
                            if let Some((s, Some(name))) = open.take() {
                                out.push((s, start + i + 1, name));
                            }
                        }
                        _ => {}
                    }
                }
            }
            _ => {}
        }
    }
    out
}

impl Prelude {
    /// Splits `src` (a prelude) into items; see the module docs.
    pub fn split(src: &'static str) -> Prelude {
        // Byte offset of the start of each line, and of the line holding an offset.
        let line_starts: Vec<usize> = std::iter::once(0).chain(src.match_indices('\n').map(|(i, _)| i + 1)).collect();
        let line_of = |off: usize| line_starts.partition_point(|&s| s <= off) - 1;
        let line_text = |l: usize| {
            let end = line_starts.get(l + 1).copied().unwrap_or(src.len());
            &src[line_starts[l]..end]
        };
        let nlines = if src.ends_with('\n') { line_starts.len() - 1 } else { line_starts.len() };
        // Each declaration as whole lines: [first, last].
        let mut decls: Vec<(usize, usize, &'static str)> = Vec::new();
        for (start, end, name) in declarations(src) {
            let first = line_of(start);
            let last = line_of(end - 1);
            decls.push((first, last, name));
        }
        let mut items: Vec<(Range<usize>, Option<&'static str>)> = Vec::new();
        let mut next = 0usize; // first line not yet in an item
        for &(first, last, name) in &decls {
            // Comment (and attribute) lines right above the declaration belong to it.
            let mut top = first;
            while top > next && line_text(top - 1).trim_start().starts_with(['/', '@']) {
                top -= 1;
            }
            // Blank lines before it too; a comment block between belongs to no declaration.
            let mut lead = top;
            while lead > next && line_text(lead - 1).trim().is_empty() {
                lead -= 1;
            }
            if lead > next {
                items.push((next..lead, None));
            }
            items.push((lead..last + 1, Some(name)));
            next = last + 1;
        }
        if next < nlines {
            // Trailing blank lines join the last item; a trailing comment is an item of its own.
            let rest_blank = (next..nlines).all(|l| line_text(l).trim().is_empty());
            match items.last_mut() {
                Some((r, _)) if rest_blank => r.end = nlines,
                _ => items.push((next..nlines, None)),
            }
        }
        let byte = |l: usize| line_starts.get(l).copied().unwrap_or(src.len());
        let mut items: Vec<Item> = items
            .into_iter()
            .map(|(lines, name)| {
                let text = &src[byte(lines.start)..if lines.end >= nlines { src.len() } else { byte(lines.end) }];
                Item { name, text, blank_before: text.lines().next().is_some_and(|l| l.trim().is_empty()), deps: Vec::new() }
            })
            .collect();
        let by_name: HashMap<&'static str, usize> = items.iter().enumerate().filter_map(|(i, it)| it.name.map(|n| (n, i))).collect();
        for (i, item) in items.iter_mut().enumerate() {
            let mut deps = Vec::new();
            for_each_used(item.text, |n| deps.extend(by_name.get(n).copied().filter(|&j| j != i)));
            deps.sort_unstable();
            deps.dedup();
            item.deps = deps;
        }
        let mut keys = [0u64; 16];
        for name in by_name.keys() {
            let k = quick_key(name);
            keys[k / 64] |= 1 << (k % 64);
        }
        Prelude { items, by_name, keys }
    }

    /// The item `name` names, if any.
    fn lookup(&self, name: &str) -> Option<usize> {
        let k = quick_key(name);
        if self.keys[k / 64] & (1 << (k % 64)) == 0 {
            return None;
        }
        self.by_name.get(name).copied()
    }

    /// Which items `code` (everything the shader holds but the prelude)
    /// needs: the unnamed ones, those it names, and what those name,
    /// transitively.
    pub fn reachable(&self, code: &[&str]) -> Vec<bool> {
        let mut keep: Vec<bool> = self.items.iter().map(|it| it.name.is_none()).collect();
        let mut work: Vec<usize> = Vec::new();
        for src in code {
            for_each_used(src, |name| {
                if let Some(i) = self.lookup(name)
                    && !keep[i]
                {
                    keep[i] = true;
                    work.push(i);
                }
            });
        }
        while let Some(i) = work.pop() {
            for &j in &self.items[i].deps {
                if !keep[j] {
                    keep[j] = true;
                    work.push(j);
                }
            }
        }
        keep
    }

    /// The texts of the items `code` needs (see [`Prelude::reachable`]), in
    /// prelude order. Where a left-out item started with a blank line and
    /// the next kept one does not, that one gets it, so the groups of the
    /// prelude stay apart. With every item kept this is the prelude itself.
    pub fn select(&self, code: &[&str]) -> Vec<String> {
        let keep = self.reachable(code);
        let mut out = Vec::new();
        let mut pending_blank = false;
        for (item, kept) in self.items.iter().zip(keep) {
            if kept {
                let sep = if pending_blank && !item.blank_before { "\n" } else { "" };
                out.push(format!("{sep}{}", item.text));
                pending_blank = false;
            } else if item.blank_before {
                pending_blank = true;
            }
        }
        out
    }

    /// The item named `name`.
    pub fn item(&self, name: &str) -> Option<&Item> {
        self.by_name.get(name).map(|&i| &self.items[i])
    }

    /// The names of the items `name` names directly (prelude order).
    pub fn deps(&self, name: &str) -> Vec<&'static str> {
        self.item(name).map(|it| it.deps.iter().filter_map(|&j| self.items[j].name).collect()).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::registry::contract::declared_names;

    /// [`for_each_used`] on [`tokens`]: the reference it must agree with.
    fn used_by_tokens(src: &str) -> Vec<&str> {
        let mut out = Vec::new();
        let mut member = false;
        for t in tokens(src) {
            match t {
                Token::Ident(name) => {
                    if !member {
                        out.push(name);
                    }
                    member = false;
                }
                // A comment (and the white space around it) between `.` and
                // the member leaves it a member.
                Token::Other(text) if text.trim().is_empty() => {}
                Token::Other(text) => member = text.trim_end().ends_with('.'),
                Token::Comment(_) => {}
            }
        }
        out
    }

    fn used(src: &str) -> Vec<&str> {
        let mut out = Vec::new();
        for_each_used(src, |n| out.push(n));
        out
    }

    #[test]
    fn the_scanner_agrees_with_the_tokens() {
        let tricky = "a.b (*st).acc x. /* y */ z 1e-5 0xffu 1.0f w // v\n/* /* nested */ q */ r s[0].t 2.u\n_u8 vec3f(1.0).xyz";
        assert_eq!(used(tricky), used_by_tokens(tricky));
        assert_eq!(used(tricky), vec!["a", "st", "x", "w", "r", "s", "_u8", "vec3f"]);
        let mut sources = vec![PRELUDE.to_string()];
        let nodes = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("nodes");
        for stage in std::fs::read_dir(nodes).unwrap() {
            for f in std::fs::read_dir(stage.unwrap().path()).into_iter().flatten() {
                let f = f.unwrap().path();
                if f.extension().is_some_and(|e| e == "wgsl") {
                    sources.push(std::fs::read_to_string(f).unwrap());
                }
            }
        }
        assert!(sources.len() > 20);
        for src in &sources {
            assert_eq!(used(src), used_by_tokens(src));
        }
    }

    #[test]
    fn the_items_are_the_prelude() {
        let p = prelude();
        let joined: String = p.items.iter().map(|it| it.text).collect();
        assert_eq!(joined, PRELUDE);
        // Every declaration is an item of its own, and only comments are unnamed.
        let names: std::collections::BTreeSet<String> = p.items.iter().filter_map(|it| it.name.map(String::from)).collect();
        assert_eq!(names, declared_names(PRELUDE));
        assert_eq!(names.len(), p.items.iter().filter(|it| it.name.is_some()).count(), "a name declared twice");
        for it in p.items.iter().filter(|it| it.name.is_none()) {
            assert!(it.text.lines().all(|l| l.trim().is_empty() || l.trim_start().starts_with("//")), "unnamed code:\n{}", it.text);
        }
        // Each named item's declaration is its text's first line that is no comment.
        for (name, item) in p.items.iter().filter_map(|it| it.name.map(|n| (n, it))) {
            let decl = item.text.lines().find(|l| !l.trim().is_empty() && !l.trim_start().starts_with("//")).unwrap();
            assert!(declared_names(decl).contains(name), "{name}: {decl}");
        }
        // Everything kept gives the prelude back.
        let all: Vec<&str> = p.items.iter().filter_map(|it| it.name).collect();
        assert_eq!(p.select(&[&all.join(" ")]).concat(), PRELUDE);
    }

    #[test]
    fn comments_go_with_the_item_below_them() {
        let p = prelude();
        let item = p.item("ray_box").unwrap();
        assert!(item.text.starts_with("\n// Entry and exit t of a ray through the box"), "{}", item.text);
        assert!(item.text.ends_with("}\n"));
        let item = p.item("OBJECT_LABEL_ROWS").unwrap();
        assert_eq!(item.text, "const OBJECT_LABEL_ROWS: u32 = 256u; // 65536 labels, LUT_WIDTH per row\n");
        assert_eq!(p.deps("OBJECT_LABEL_ROWS"), Vec::<&str>::new(), "a name in a trailing comment is no use");
        let item = p.item("frag_pixel").unwrap();
        assert!(item.text.contains("var<private> frag_pixel: vec2f;"));
    }

    #[test]
    fn dependencies_are_transitive_and_exact() {
        let p = prelude();
        let kept = |code: &str| -> Vec<&str> {
            p.reachable(&[code]).iter().zip(&p.items).filter(|(k, it)| **k && it.name.is_some()).map(|(_, it)| it.name.unwrap()).collect()
        };
        // Prefixes name nothing: `lut2d_lookup_x` is no use of `lut2d_lookup`.
        assert_eq!(kept("fn f() -> f32 { return lut2d_lookup_x + window01x; }"), Vec::<&str>::new());
        assert_eq!(kept("let w = window01(v, c, w);"), vec!["window01"]);
        assert_eq!(kept("let c = lut2d_lookup(0u, 0.5, 0.5);"), vec!["LUT_WIDTH", "lut_lookup", "LUT2D_ROWS", "lut2d_lookup"]);
        // Comments and members name nothing.
        assert_eq!(kept("// lut_lookup\n/* ray_box */ let n = s.normal_floor + x.ray_box;"), Vec::<&str>::new());
        // Through struct members' types.
        assert_eq!(kept("var c: SampleCtx;"), vec!["SampleCtx", "ObjectHit"]);
        assert_eq!(kept("var n = intervals_union(a, b);"), vec!["MAX_INTERVALS", "Intervals", "intervals_empty", "intervals_union"]);
    }

    #[test]
    fn a_left_out_group_head_passes_its_blank_line_on() {
        let src: &'static str = "// head\n\nconst A: u32 = 1u;\nconst B: u32 = 2u;\n\n// c, from B\nfn c() -> u32 { return B + A; }\n\n";
        let p = Prelude::split(src);
        let names: Vec<Option<&str>> = p.items.iter().map(|it| it.name).collect();
        assert_eq!(names, vec![None, Some("A"), Some("B"), Some("c")]);
        assert_eq!(p.items[3].text, "\n// c, from B\nfn c() -> u32 { return B + A; }\n\n");
        assert_eq!(p.select(&["x = c();"]).concat(), src);
        assert_eq!(p.select(&["x = B;"]).concat(), "// head\n\nconst B: u32 = 2u;\n");
        assert_eq!(p.select(&["x = A;"]).concat(), "// head\n\nconst A: u32 = 1u;\n");
        assert_eq!(p.select(&["x = 1;"]).concat(), "// head\n");
    }
}
