//! Finding non-finite numbers in JSON text that serde_json refused, with their field path.
//!
//! JSON has no NaN or infinity, so serde_json rejects a bare `NaN`, `Infinity`, `-inf`, ... as a
//! syntax error at a line and column but without the field, and rejects a number too large for
//! an f64 (`1e999`) as out of range. [`find_non_finite`] walks the text with a small tokenizer
//! that respects strings and their escapes, keeps the JSON path of the value being read
//! (`obstacles[2].pose.position[1]`, as `serde_path_to_error` spells paths) and returns the first
//! such token. It is only consulted after serde_json has failed, and its answer is used only when
//! the token starts at or before serde_json's error position, so any earlier genuine syntax
//! error is reported as it is.

/// What a JSON syntax error is about.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum SyntaxProblem {
    /// Malformed JSON; the error's message is serde_json's.
    Malformed,
    /// A number that is not finite: a bare non-finite token (`NaN`, `Infinity`, `-inf`, ...) or
    /// a literal too large for an f64 (`1e999`). The error names its field.
    NotFinite {
        /// The token as written.
        token: String,
    },
}

/// A non-finite number found in JSON text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct NonFinite {
    /// JSON path of the value, `.` for the top-level value.
    pub path: String,
    /// 1-based line of the token's first character.
    pub line: usize,
    /// 1-based column (in bytes, as serde_json counts) of the token's first character.
    pub column: usize,
    /// The token as written.
    pub token: String,
    /// Whether the token is a well-formed JSON number that overflows an f64.
    pub overflow: bool,
}

impl NonFinite {
    /// Whether this token explains a serde_json error at `line`, `column`: it starts at or before
    /// that position (serde_json stops at the first thing it cannot read).
    pub fn explains(&self, line: usize, column: usize) -> bool {
        (self.line, self.column) <= (line, column)
    }

    /// The problem in words, naming the field.
    pub fn message(&self) -> String {
        let why = if self.overflow {
            "it overflows a 64-bit float"
        } else {
            "JSON numbers must be finite (no NaN or infinity)"
        };
        format!(
            "field `{}`: value `{}` is not finite: {why}",
            self.path, self.token
        )
    }

    pub fn problem(&self) -> SyntaxProblem {
        SyntaxProblem::NotFinite {
            token: self.token.clone(),
        }
    }
}

/// Where and what a serde_json syntax error is, with the field when a non-finite number is the
/// cause.
pub(crate) struct SyntaxDetail {
    pub line: usize,
    pub column: usize,
    pub field: Option<String>,
    pub message: String,
    pub problem: SyntaxProblem,
}

/// Explains serde_json's error `e` on `text`: a non-finite number at or before its position is
/// reported with its field, line and column; anything else as serde_json reports it.
pub(crate) fn syntax_detail(text: &str, e: &serde_json::Error) -> SyntaxDetail {
    match find_non_finite(text).filter(|n| n.explains(e.line(), e.column())) {
        Some(n) => SyntaxDetail {
            line: n.line,
            column: n.column,
            message: n.message(),
            problem: n.problem(),
            field: Some(n.path),
        },
        None => SyntaxDetail {
            line: e.line(),
            column: e.column(),
            field: None,
            message: e.to_string(),
            problem: SyntaxProblem::Malformed,
        },
    }
}

/// One open container and where the scan is inside it.
enum Frame {
    Object { key: Option<String>, want_key: bool },
    Array { index: usize },
}

fn path_of(stack: &[Frame]) -> String {
    let mut path = String::new();
    for f in stack {
        match f {
            Frame::Object { key: Some(k), .. } => {
                if !path.is_empty() {
                    path.push('.');
                }
                path.push_str(k);
            }
            Frame::Object { key: None, .. } => {}
            Frame::Array { index } => path.push_str(&format!("[{index}]")),
        }
    }
    if path.is_empty() {
        path.push('.');
    }
    path
}

/// Whether a bare token spells a non-finite value: `nan`, `inf`, `infinity` in any case, with an
/// optional sign.
fn is_non_finite_word(token: &str) -> bool {
    let t = token.trim_start_matches(['+', '-']).to_ascii_lowercase();
    token.len() - t.len() <= 1 && matches!(t.as_str(), "nan" | "inf" | "infinity")
}

/// Whether `token` follows JSON's number grammar.
fn is_json_number(token: &str) -> bool {
    let b = token.as_bytes();
    let mut i = 0;
    if b.get(i) == Some(&b'-') {
        i += 1;
    }
    match b.get(i) {
        Some(b'0') => i += 1,
        Some(c) if c.is_ascii_digit() => {
            while b.get(i).is_some_and(u8::is_ascii_digit) {
                i += 1;
            }
        }
        _ => return false,
    }
    if b.get(i) == Some(&b'.') {
        i += 1;
        let s = i;
        while b.get(i).is_some_and(u8::is_ascii_digit) {
            i += 1;
        }
        if i == s {
            return false;
        }
    }
    if matches!(b.get(i), Some(b'e' | b'E')) {
        i += 1;
        if matches!(b.get(i), Some(b'+' | b'-')) {
            i += 1;
        }
        let s = i;
        while b.get(i).is_some_and(u8::is_ascii_digit) {
            i += 1;
        }
        if i == s {
            return false;
        }
    }
    i == b.len()
}

/// The first non-finite number of `text` in a value position, with its path, or `None` when the
/// scan meets something else it cannot read first (or finds none).
pub(crate) fn find_non_finite(text: &str) -> Option<NonFinite> {
    let b = text.as_bytes();
    let (mut i, mut line, mut line_start) = (0usize, 1usize, 0usize);
    let mut stack: Vec<Frame> = Vec::new();
    while i < b.len() {
        let c = b[i];
        match c {
            b'\n' => {
                line += 1;
                line_start = i + 1;
                i += 1;
            }
            b' ' | b'\t' | b'\r' => i += 1,
            b'"' => {
                let start = i;
                i += 1;
                while i < b.len() && b[i] != b'"' {
                    if b[i] == b'\\' {
                        i += 1;
                    }
                    if i < b.len() && b[i] == b'\n' {
                        line += 1;
                        line_start = i + 1;
                    }
                    i += 1;
                }
                if i >= b.len() {
                    return None;
                }
                i += 1;
                if let Some(Frame::Object { key, want_key }) = stack.last_mut() {
                    if *want_key {
                        let raw = &text[start..i];
                        *key = Some(
                            serde_json::from_str::<String>(raw)
                                .unwrap_or_else(|_| raw[1..raw.len() - 1].to_string()),
                        );
                        *want_key = false;
                    }
                }
            }
            b'{' => {
                stack.push(Frame::Object {
                    key: None,
                    want_key: true,
                });
                i += 1;
            }
            b'[' => {
                stack.push(Frame::Array { index: 0 });
                i += 1;
            }
            b'}' | b']' => {
                stack.pop()?;
                i += 1;
            }
            b':' => i += 1,
            b',' => {
                match stack.last_mut()? {
                    Frame::Object { key, want_key } => {
                        *key = None;
                        *want_key = true;
                    }
                    Frame::Array { index } => *index += 1,
                }
                i += 1;
            }
            _ => {
                let start = i;
                while i < b.len()
                    && (b[i].is_ascii_alphanumeric() || matches!(b[i], b'+' | b'-' | b'.'))
                {
                    i += 1;
                }
                if i == start {
                    return None;
                }
                if matches!(stack.last(), Some(Frame::Object { want_key: true, .. })) {
                    return None;
                }
                let token = &text[start..i];
                let overflow =
                    is_json_number(token) && token.parse::<f64>().is_ok_and(|v| !v.is_finite());
                if overflow || is_non_finite_word(token) {
                    return Some(NonFinite {
                        path: path_of(&stack),
                        line,
                        column: start - line_start + 1,
                        token: token.to_string(),
                        overflow,
                    });
                }
                if !(is_json_number(token) || matches!(token, "true" | "false" | "null")) {
                    return None;
                }
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn found(text: &str) -> Option<(String, usize, usize, String)> {
        find_non_finite(text).map(|n| (n.path, n.line, n.column, n.token))
    }

    #[test]
    fn a_bare_nan_is_found_with_its_path_line_and_column() {
        let text = "{\n \"a\": {\"b\": [1, 2,\n  NaN]}}";
        assert_eq!(found(text), Some(("a.b[2]".into(), 3, 3, "NaN".into())));
    }

    #[test]
    fn every_spelling_of_infinity_and_nan_is_found() {
        for t in [
            "NaN",
            "nan",
            "-nan",
            "Infinity",
            "-Infinity",
            "+Infinity",
            "inf",
            "-inf",
            "INF",
        ] {
            let text = format!("{{\"x\": [0.5, {t}]}}");
            assert_eq!(found(&text), Some(("x[1]".into(), 1, 13, t.into())), "{t}");
        }
    }

    #[test]
    fn numbers_too_large_for_f64_are_found_and_finite_ones_are_not() {
        let n = find_non_finite("{\"c\": -1e999}").unwrap();
        assert!(n.overflow);
        assert_eq!((n.path.as_str(), n.token.as_str()), ("c", "-1e999"));
        assert_eq!(find_non_finite("{\"c\": 1.7e308, \"d\": 1e-999}"), None);
    }

    #[test]
    fn tokens_inside_strings_and_escapes_are_not_values() {
        let text = r#"{"name": "NaN \" Infinity", "k\"ey": {"z": inf}}"#;
        assert_eq!(found(text), Some(("k\"ey.z".into(), 1, 44, "inf".into())));
        assert_eq!(found(r#"{"NaN": "inf"}"#), None);
    }

    #[test]
    fn a_top_level_nan_has_the_root_path() {
        assert_eq!(found("  NaN"), Some((".".into(), 1, 3, "NaN".into())));
    }

    #[test]
    fn other_bare_words_stop_the_scan() {
        assert_eq!(found("{\"a\": oops, \"b\": NaN}"), None);
    }

    #[test]
    fn only_a_token_at_or_before_the_error_position_explains_it() {
        let n = find_non_finite("{\"a\": NaN}").unwrap();
        assert!(n.explains(1, 7));
        assert!(n.explains(2, 1));
        assert!(!n.explains(1, 6));
    }
}
