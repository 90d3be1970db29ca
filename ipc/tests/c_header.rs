//! `ipc/include/prophet_ipc.h`, the header for C and C++ clients, is the wire layout of the Rust
//! structs: a program generated from `messages::layout()` prints every struct's size and every
//! field's offset and size as the C compiler lays them out, and every constant's value; each
//! must equal the Rust one. Compiled as C99 and as C++17, warnings as errors (`CC` / `CXX`, or
//! `cc` / `c++`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use prophet_ipc::messages::{self, layout, sizes, GoalFailureKind, RequestKind, Status};

fn include_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("include")
}

/// `("PROPHET_<NAME>", messages::<NAME>)` for each Rust constant named: the header's macro
/// names are the Rust names with the prefix.
macro_rules! wire_constants {
    ($($name:ident),* $(,)?) => {
        vec![$((concat!("PROPHET_", stringify!($name)).to_string(), messages::$name as u64)),*]
    };
}

/// (macro, value) of every constant the header defines, from the Rust side.
fn constants() -> Vec<(String, u64)> {
    let mut c = wire_constants![
        PROTOCOL_VERSION,
        MAX_DOF,
        MAX_GOALS,
        MAX_UPDATES,
        NAME_LEN,
        KIND_LEN,
        DETAIL_LEN,
        SOURCE_LEN,
        POINTS_PER_CHUNK,
        MAX_CHUNKS,
        GOAL_POSE,
        GOAL_JOINTS,
        OP_ADD,
        OP_MOVE,
        OP_REMOVE,
        SHAPE_BOX,
        SHAPE_SPHERE,
        SHAPE_CYLINDER,
        SHAPE_CAPSULE,
        FLAG_CLEARANCE,
    ];
    c.push(("PROPHET_GOAL_FAILURE_NONE".into(), 0));
    for k in [RequestKind::Plan, RequestKind::Update, RequestKind::Stats] {
        let name = format!("{k:?}").to_ascii_uppercase();
        c.push((format!("PROPHET_REQUEST_{name}"), k as u64));
    }
    for s in Status::ALL {
        c.push((
            format!("PROPHET_STATUS_{}", s.kind().to_ascii_uppercase()),
            s as u64,
        ));
    }
    for k in [
        GoalFailureKind::Unreachable,
        GoalFailureKind::InCollision,
        GoalFailureKind::Invalid,
    ] {
        c.push((
            format!("PROPHET_GOAL_FAILURE_{}", k.kind().to_ascii_uppercase()),
            k as u64,
        ));
    }
    c
}

/// The program: one line per struct size, field and constant, in the order of `expected`.
fn program() -> String {
    let mut p =
        String::from("#include <stddef.h>\n#include <stdio.h>\n#include \"prophet_ipc.h\"\n");
    p.push_str("int main(void) {\n");
    for (s, _) in sizes() {
        writeln!(p, "  printf(\"size {s} %zu\\n\", sizeof(prophet_{s}));").unwrap();
    }
    for (s, f, _, _) in layout() {
        writeln!(
            p,
            "  printf(\"field {s}.{f} %zu %zu\\n\", offsetof(prophet_{s}, {f}), sizeof(((prophet_{s} *)0)->{f}));"
        )
        .unwrap();
    }
    for (name, _) in constants() {
        writeln!(
            p,
            "  printf(\"const {name} %llu\\n\", (unsigned long long)({name}));"
        )
        .unwrap();
    }
    p.push_str("  return 0;\n}\n");
    p
}

fn expected() -> Vec<String> {
    let mut e: Vec<String> = sizes()
        .into_iter()
        .map(|(s, n)| format!("size {s} {n}"))
        .collect();
    e.extend(
        layout()
            .into_iter()
            .map(|(s, f, o, n)| format!("field {s}.{f} {o} {n}")),
    );
    e.extend(
        constants()
            .into_iter()
            .map(|(name, v)| format!("const {name} {v}")),
    );
    e
}

/// Compiles `source` with `compiler` and `flags`, runs it, returns its lines.
fn compile_and_run(compiler: &str, flags: &[&str], source: &str, name: &str) -> Vec<String> {
    let dir = std::env::temp_dir().join(format!("prophet-c-header-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = dir.join(if name == "c" {
        "layout.c"
    } else {
        "layout.cpp"
    });
    let exe = dir.join("layout");
    std::fs::write(&src, source).unwrap();
    let out = Command::new(compiler)
        .args(flags)
        .arg("-I")
        .arg(include_dir())
        .arg(&src)
        .arg("-o")
        .arg(&exe)
        .output()
        .unwrap_or_else(|e| panic!("{compiler}: {e} (set CC / CXX to a C / C++ compiler)"));
    assert!(
        out.status.success(),
        "{compiler} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let run = Command::new(&exe).output().unwrap();
    assert!(run.status.success());
    let _ = std::fs::remove_dir_all(&dir);
    String::from_utf8(run.stdout)
        .unwrap()
        .lines()
        .map(str::to_string)
        .collect()
}

fn check(compiler: &str, flags: &[&str], name: &str) {
    let got = compile_and_run(compiler, flags, &program(), name);
    let want = expected();
    for (g, w) in got.iter().zip(&want) {
        assert_eq!(
            g, w,
            "{name}: the header's layout or constant differs from the Rust one"
        );
    }
    assert_eq!(got.len(), want.len(), "{name}: lines printed");
}

#[test]
fn the_c_header_lays_out_every_struct_as_the_rust_wire_structs_and_defines_the_same_constants() {
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    check(&cc, &["-std=c99", "-Wall", "-Wextra", "-Werror"], "c");
}

#[test]
fn the_c_header_compiles_as_cpp_with_the_same_layout() {
    let cxx = std::env::var("CXX").unwrap_or_else(|_| "c++".into());
    check(&cxx, &["-std=c++17", "-Wall", "-Wextra", "-Werror"], "cpp");
}
