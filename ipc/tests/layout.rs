//! The byte layout documented in docs/ipc.md is the layout of the Rust wire structs.

use std::collections::BTreeMap;

use prophet_ipc::messages::{layout, sizes};

/// Field, offset, size.
type Row = (String, usize, usize);

/// (struct -> size, rows) as written in docs/ipc.md.
fn documented() -> BTreeMap<String, (usize, Vec<Row>)> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/ipc.md");
    let text = std::fs::read_to_string(path).expect("docs/ipc.md");
    let mut out = BTreeMap::new();
    let mut current: Option<String> = None;
    for line in text.lines() {
        let table = line
            .strip_prefix("### ")
            .and_then(|rest| rest.split_once(" ("))
            .filter(|(_, tail)| tail.contains(" bytes, alignment "));
        if let Some((name, tail)) = table {
            // "### Request (11320 bytes, alignment 8)"
            let size: usize = tail.split_whitespace().next().unwrap().parse().unwrap();
            out.insert(name.to_string(), (size, Vec::new()));
            current = Some(name.to_string());
        } else if line.starts_with('#') {
            current = None;
        } else if let (Some(name), Some(row)) = (&current, line.strip_prefix("| ")) {
            let cells: Vec<&str> = row.split(" | ").collect();
            if let (Ok(offset), Ok(size)) = (cells[0].parse(), cells[1].parse()) {
                let field = cells[3].trim_matches('`').to_string();
                out.get_mut(name).unwrap().1.push((field, offset, size));
            }
        }
    }
    out
}

#[test]
fn every_documented_offset_and_size_matches_the_rust_structs() {
    let doc = documented();
    let mut actual: BTreeMap<String, Vec<Row>> = BTreeMap::new();
    for (s, f, o, n) in layout() {
        actual
            .entry(s.to_string())
            .or_default()
            .push((f.to_string(), o, n));
    }
    for (s, size) in sizes() {
        let (doc_size, doc_rows) = doc
            .get(s)
            .unwrap_or_else(|| panic!("docs/ipc.md has no table for {s}"));
        assert_eq!(*doc_size, size, "size of {s}");
        assert_eq!(doc_rows, &actual[s], "fields of {s}");
    }
    assert_eq!(
        doc.len(),
        sizes().len(),
        "a documented struct that does not exist"
    );
}

#[test]
fn wire_structs_have_no_hidden_padding() {
    let mut by_struct: BTreeMap<&str, Vec<(usize, usize)>> = BTreeMap::new();
    for (s, _, o, n) in layout() {
        by_struct.entry(s).or_default().push((o, n));
    }
    for (s, size) in sizes() {
        let rows = &by_struct[s];
        let mut end = 0;
        for &(o, n) in rows {
            assert_eq!(o, end, "{s}: gap before offset {o}");
            end = o + n;
        }
        assert_eq!(end, size, "{s}: trailing padding");
    }
}
