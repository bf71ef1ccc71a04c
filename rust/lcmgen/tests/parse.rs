//! The parser's grammar and errors, and the fingerprint rules.

use std::collections::BTreeMap;

use lcmgen::ast::{Dim, Prim, TypeRef};
use lcmgen::hash::{base_hash, fingerprint};
use lcmgen::parse::parse;
use lcmgen::rust::{generate, type_name};

fn err(src: &str) -> String {
    match parse(src, "t.lcm") {
        Err(e) => e.to_string(),
        Ok(s) => match generate(&s, "crate") {
            Err(e) => e.to_string(),
            Ok(_) => panic!("accepted: {src}"),
        },
    }
}

#[test]
fn grammar() {
    let s = parse(
        "package a.b; /* doc */ struct x_t { const int8_t A = 1, B = -2; // c\n int32_t n, m; double d[n][3]; a.b.y_t y; string s[2]; } struct y_t { byte q; }",
        "t.lcm",
    )
    .unwrap();
    assert_eq!(s.len(), 2);
    let x = &s[0];
    assert_eq!(x.full_name(), "a.b.x_t");
    assert_eq!(x.doc, "doc");
    assert_eq!(x.consts.len(), 2);
    assert_eq!(x.consts[1].value, "-2");
    assert_eq!(x.members.len(), 5);
    assert_eq!(
        x.members[2].dims,
        vec![Dim::Var("n".into()), Dim::Const("3".into(), 3)]
    );
    assert_eq!(x.members[3].ty, TypeRef::User("a.b.y_t".into()));
    assert_eq!(x.members[4].ty, TypeRef::Prim(Prim::Str));
    assert!(generate(&s, "crate").unwrap().contains("pub mod a {"));
    assert_eq!(type_name("wheel_cmd_t"), "WheelCmdT");
}

#[test]
fn errors_name_file_and_line() {
    assert_eq!(
        err("struct a {\n int32_t x[y];\n}"),
        "t.lcm:2: array size `y` must be an earlier integer member"
    );
    assert_eq!(
        err("struct a { double d; int8_t v[d]; }"),
        "t.lcm:1: array size `d` must be an earlier integer member"
    );
    assert_eq!(
        err("struct a { int8_t x; int8_t x; }"),
        "t.lcm:1: duplicate member `x`"
    );
    assert_eq!(
        err("struct a { const int8_t X = 300; }"),
        "t.lcm:1: `300` is not a valid int8_t"
    );
    assert_eq!(
        err("struct a { const string S = 1; }"),
        "t.lcm:1: bad const type `string`"
    );
    assert_eq!(
        err("struct a { int8_t x }"),
        "t.lcm:1: expected `;`, found Sym('}')"
    );
    assert_eq!(
        err("struct a { int8_t x; /* open"),
        "t.lcm:1: unterminated /* comment"
    );
    assert_eq!(
        err("enum e { A }"),
        "t.lcm:1: LCM enums are not supported; use consts"
    );
    assert_eq!(
        err("struct a { missing_t m; }"),
        "unknown type missing_t (in a)"
    );
    assert_eq!(
        err("struct a { int8_t x; } struct a { int8_t y; }"),
        "type a is defined twice"
    );
}

#[test]
fn fingerprint_rules() {
    let s = parse(
        "package p; struct a { int32_t x; } struct b { int32_t x; }",
        "t",
    )
    .unwrap();
    // The struct's name is not hashed: same members, same hash.
    assert_eq!(base_hash(&s[0]), base_hash(&s[1]));
    let s2 = parse("package p; struct a { int32_t y; }", "t").unwrap();
    assert_ne!(
        base_hash(&s[0]),
        base_hash(&s2[0]),
        "member names are hashed"
    );
    let s3 = parse("package p; struct a { int64_t x; }", "t").unwrap();
    assert_ne!(
        base_hash(&s[0]),
        base_hash(&s3[0]),
        "primitive types are hashed"
    );
    // A nested type adds its own fingerprint; a cycle adds 0 instead of
    // recursing forever.
    let n = parse(
        "package p; struct o { p.i v; } struct i { p.o back; int8_t z; }",
        "t",
    )
    .unwrap();
    let all: BTreeMap<_, _> = n.iter().map(|s| (s.full_name(), s.clone())).collect();
    let fo = fingerprint("p.o", &all).unwrap();
    let inner_seen_from_o = (base_hash(&n[1]).wrapping_add(0)).rotate_left(1);
    assert_eq!(
        fo,
        base_hash(&n[0])
            .wrapping_add(inner_seen_from_o)
            .rotate_left(1)
    );
}
