//! The Rust emitter.

use std::collections::BTreeMap;
use std::fmt::Write;

use crate::ast::*;
use crate::hash::fingerprint;
use crate::GenError;

const KEYWORDS: [&str; 39] = [
    "as", "break", "const", "continue", "crate", "else", "enum", "extern", "false", "fn", "for",
    "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub", "ref", "return",
    "self", "Self", "static", "struct", "super", "trait", "true", "type", "unsafe", "use", "where",
    "while", "async", "await", "dyn", "abstract",
];

fn field(name: &str) -> String {
    if KEYWORDS.contains(&name) {
        format!("r#{name}")
    } else {
        name.to_string()
    }
}

/// `wheel_cmd_t` -> `WheelCmdT`.
pub fn type_name(lcm_name: &str) -> String {
    lcm_name
        .split('_')
        .filter(|p| !p.is_empty())
        .map(|p| {
            let mut c = p.chars();
            c.next().map_or(String::new(), |f| {
                f.to_ascii_uppercase().to_string() + c.as_str()
            })
        })
        .collect()
}

fn module_path(package: &str) -> String {
    package.replace('.', "::")
}

fn user_path(root: &str, full: &str) -> String {
    match full.rsplit_once('.') {
        Some((pkg, name)) => format!("{root}::{}::{}", module_path(pkg), type_name(name)),
        None => format!("{root}::{}", type_name(full)),
    }
}

fn prim_rust(p: Prim) -> &'static str {
    match p {
        Prim::I8 => "i8",
        Prim::I16 => "i16",
        Prim::I32 => "i32",
        Prim::I64 => "i64",
        Prim::F32 => "f32",
        Prim::F64 => "f64",
        Prim::Str => "String",
        Prim::Bool => "bool",
        Prim::Byte => "u8",
    }
}

fn prim_size(p: Prim) -> Option<usize> {
    Some(match p {
        Prim::I8 | Prim::Bool | Prim::Byte => 1,
        Prim::I16 => 2,
        Prim::I32 | Prim::F32 => 4,
        Prim::I64 | Prim::F64 => 8,
        Prim::Str => return None,
    })
}

fn elem_type(root: &str, t: &TypeRef) -> String {
    match t {
        TypeRef::Prim(p) => prim_rust(*p).to_string(),
        TypeRef::User(n) => user_path(root, n),
    }
}

/// Fixed arrays up to 32 become Rust arrays (serde and Default cover
/// those); larger or variable ones become `Vec`.
fn is_array(d: &Dim) -> Option<usize> {
    match d {
        Dim::Const(_, n) if *n <= 32 => Some(*n),
        _ => None,
    }
}

fn member_type(root: &str, m: &Member) -> String {
    dims_type(root, &m.ty, &m.dims)
}

/// The Rust type of an element of `ty` nested in `dims`.
fn dims_type(root: &str, ty: &TypeRef, dims: &[Dim]) -> String {
    let mut t = elem_type(root, ty);
    for d in dims.iter().rev() {
        t = match is_array(d) {
            Some(n) => format!("[{t}; {n}]"),
            None => format!("Vec<{t}>"),
        };
    }
    t
}

fn expected_len(d: &Dim) -> String {
    match d {
        Dim::Const(_, n) => format!("{n}i64"),
        Dim::Var(v) => format!("(self.{} as i64)", field(v)),
    }
}

/// Code that encodes the value behind the reference `expr`.
fn enc(m: &Member, expr: &str, dims: &[Dim], depth: usize) -> String {
    let Some((d, rest)) = dims.split_first() else {
        return match &m.ty {
            TypeRef::Prim(Prim::Str) => format!("e.put_str({:?}, {expr})?;", m.name),
            TypeRef::Prim(p) => format!("e.put_{}(*{expr})?;", put_name(*p)),
            TypeRef::User(_) => format!("({expr}).encode_body(e)?;"),
        };
    };
    let mut s = String::new();
    if is_array(d).is_none() {
        let _ = write!(
            s,
            "if ({expr}).len() as i64 != {exp} {{ return Err(::lcm_codec::EncodeError::LengthMismatch {{ member: {name:?}, expected: {exp}, actual: ({expr}).len() }}); }} ",
            exp = expected_len(d),
            name = m.name
        );
    }
    let v = format!("v{depth}");
    let _ = write!(
        s,
        "for {v} in ({expr}).iter() {{ {} }}",
        enc(m, &v, rest, depth + 1)
    );
    s
}

fn put_name(p: Prim) -> &'static str {
    match p {
        Prim::I8 => "i8",
        Prim::I16 => "i16",
        Prim::I32 => "i32",
        Prim::I64 => "i64",
        Prim::F32 => "f32",
        Prim::F64 => "f64",
        Prim::Bool => "bool",
        Prim::Byte => "u8",
        Prim::Str => "str",
    }
}

/// Code for an expression that decodes one value.
fn dec(root: &str, m: &Member, dims: &[Dim]) -> String {
    let Some((d, rest)) = dims.split_first() else {
        return match &m.ty {
            TypeRef::Prim(p) => format!("d.get_{}()?", put_name(*p)),
            TypeRef::User(n) => format!(
                "<{} as ::lcm_codec::Message>::decode_body(d)?",
                user_path(root, n)
            ),
        };
    };
    let inner = dec(root, m, rest);
    match (is_array(d), d) {
        (Some(_), _) => format!(
            "{{ let mut a: {t} = ::core::default::Default::default(); for x in a.iter_mut() {{ *x = {inner}; }} a }}",
            t = dims_type(root, &m.ty, dims)
        ),
        (None, Dim::Const(_, n)) => format!(
            "{{ let n = {n}usize; let mut v = Vec::with_capacity(n.min(d.remaining())); for _ in 0..n {{ v.push({inner}); }} v }}"
        ),
        (None, Dim::Var(sz)) => format!(
            "{{ let n = ::lcm_codec::Decoder::array_len({name:?}, {sz} as i64)?; let mut v = Vec::with_capacity(n.min(d.remaining())); for _ in 0..n {{ v.push({inner}); }} v }}",
            name = m.name,
            sz = field(sz)
        ),
    }
}

/// Code that adds the encoded size of the value behind `expr` to `n`.
fn size(m: &Member, expr: &str, dims: &[Dim], depth: usize) -> String {
    if let (TypeRef::Prim(p), true) = (&m.ty, dims.len() == 1) {
        if let Some(sz) = prim_size(*p) {
            return format!("n += {expr}.len() * {sz};");
        }
    }
    let Some((_, rest)) = dims.split_first() else {
        return match &m.ty {
            TypeRef::Prim(Prim::Str) => format!("n += 4 + {expr}.len() + 1;"),
            TypeRef::Prim(p) => format!("n += {};", prim_size(*p).unwrap_or(0)),
            TypeRef::User(_) => format!("n += {expr}.encoded_body_size();"),
        };
    };
    let v = format!("v{depth}");
    format!(
        "for {v} in {expr}.iter() {{ {} }}",
        size(m, v.as_str(), rest, depth + 1)
    )
}

fn doc_lines(out: &mut String, indent: &str, doc: &str) {
    for l in doc.lines() {
        let _ = writeln!(out, "{indent}/// {l}");
    }
}

fn const_value(c: &Const) -> String {
    match c.ty {
        Prim::F32 => format!("{}_f32", c.value),
        Prim::F64 => format!("{}_f64", c.value),
        _ => c.value.clone(),
    }
}

fn emit_struct(out: &mut String, root: &str, s: &Struct, fp: u64) {
    let name = type_name(&s.name);
    let ind = "    ";
    if s.doc.is_empty() {
        let _ = writeln!(out, "{ind}/// LCM type `{}`.", s.full_name());
    } else {
        doc_lines(out, ind, &s.doc);
    }
    let _ = writeln!(out, "{ind}#[derive(Debug, Clone, PartialEq, Default, ::serde::Serialize, ::serde::Deserialize)]");
    let _ = writeln!(out, "{ind}pub struct {name} {{");
    for m in &s.members {
        doc_lines(out, "        ", &m.doc);
        let _ = writeln!(
            out,
            "        pub {}: {},",
            field(&m.name),
            member_type(root, m)
        );
    }
    let _ = writeln!(out, "{ind}}}\n");
    if !s.consts.is_empty() {
        let _ = writeln!(out, "{ind}impl {name} {{");
        for c in &s.consts {
            doc_lines(out, "        ", &c.doc);
            let _ = writeln!(
                out,
                "        pub const {}: {} = {};",
                c.name,
                prim_rust(c.ty),
                const_value(c)
            );
        }
        let _ = writeln!(out, "{ind}}}\n");
    }
    let _ = writeln!(out, "{ind}impl ::lcm_codec::Message for {name} {{");
    let _ = writeln!(
        out,
        "        const TYPE_NAME: &'static str = {:?};",
        s.full_name()
    );
    let _ = writeln!(out, "        const FINGERPRINT: u64 = {fp:#018x};");
    let _ = writeln!(out, "        #[allow(unused_mut)]");
    let _ = writeln!(out, "        fn encoded_body_size(&self) -> usize {{");
    let _ = writeln!(out, "            let mut n = 0usize;");
    for m in &s.members {
        let _ = writeln!(
            out,
            "            {}",
            size(m, &format!("self.{}", field(&m.name)), &m.dims, 0)
        );
    }
    let _ = writeln!(out, "            n\n        }}");
    let _ = writeln!(out, "        fn encode_body(&self, e: &mut ::lcm_codec::Encoder<'_>) -> Result<(), ::lcm_codec::EncodeError> {{");
    let _ = writeln!(
        out,
        "            #[allow(unused_imports)] use ::lcm_codec::Message as _;"
    );
    for m in &s.members {
        let _ = writeln!(
            out,
            "            {}",
            enc(m, &format!("&self.{}", field(&m.name)), &m.dims, 0)
        );
    }
    let _ = writeln!(out, "            Ok(())\n        }}");
    let _ = writeln!(out, "        fn decode_body(d: &mut ::lcm_codec::Decoder<'_>) -> Result<Self, ::lcm_codec::DecodeError> {{");
    for m in &s.members {
        let _ = writeln!(
            out,
            "            let {}: {} = {};",
            field(&m.name),
            member_type(root, m),
            dec(root, m, &m.dims)
        );
    }
    let names: Vec<String> = s.members.iter().map(|m| field(&m.name)).collect();
    let _ = writeln!(
        out,
        "            Ok(Self {{ {} }})\n        }}",
        names.join(", ")
    );
    let _ = writeln!(out, "{ind}}}\n");
}

/// Generate Rust for every struct. Types refer to each other through
/// `root` (the module path where the output is included, e.g. `crate`).
pub fn generate(structs: &[Struct], root: &str) -> Result<String, GenError> {
    let mut all = BTreeMap::new();
    for s in structs {
        if all.insert(s.full_name(), s.clone()).is_some() {
            return Err(GenError::Duplicate(s.full_name()));
        }
    }
    for s in structs {
        for m in &s.members {
            if let TypeRef::User(t) = &m.ty {
                if !all.contains_key(t) {
                    return Err(GenError::UnknownType(format!("{t} (in {})", s.full_name())));
                }
            }
        }
    }
    let mut by_pkg: BTreeMap<&str, Vec<&Struct>> = BTreeMap::new();
    for s in structs {
        by_pkg.entry(s.package.as_str()).or_default().push(s);
    }
    let mut out = String::from("// @generated by lcmgen from the .lcm files. Do not edit.\n\n");
    let mut registry = Vec::new();
    for (pkg, list) in &by_pkg {
        let parts: Vec<&str> = if pkg.is_empty() {
            vec![]
        } else {
            pkg.split('.').collect()
        };
        for p in &parts {
            let _ = writeln!(
                out,
                "/// LCM package `{pkg}`.\n#[allow(clippy::all)]\npub mod {p} {{"
            );
        }
        for s in list {
            let fp = fingerprint(&s.full_name(), &all)?;
            emit_struct(&mut out, root, s, fp);
            registry.push((
                s.full_name(),
                user_path(root, &s.full_name()),
                type_name(&s.package.replace('.', "_")) + &type_name(&s.name),
            ));
        }
        for _ in &parts {
            let _ = writeln!(out, "}}\n");
        }
    }
    // Any message of this set, decoded by its fingerprint.
    let _ = writeln!(
        out,
        "/// Any message of this set, told apart by its fingerprint."
    );
    let _ = writeln!(out, "#[allow(clippy::large_enum_variant)]\n#[derive(Debug, Clone, PartialEq, ::serde::Serialize)]\n#[serde(untagged)]\npub enum AnyMessage {{");
    for (full, path, variant) in &registry {
        let _ = writeln!(out, "    /// `{full}`\n    {variant}({path}),");
    }
    let _ = writeln!(out, "}}\n\nimpl AnyMessage {{");
    let _ = writeln!(out, "    /// Every type: LCM name and fingerprint.\n    pub const TYPES: &'static [(&'static str, u64)] = &[");
    for (_, path, _) in &registry {
        let _ = writeln!(out, "        (<{path} as ::lcm_codec::Message>::TYPE_NAME, <{path} as ::lcm_codec::Message>::FINGERPRINT),");
    }
    let _ = writeln!(out, "    ];\n");
    let _ = writeln!(out, "    /// Decode bytes of any type in the set; `Ok(None)` if the fingerprint is not one of them.");
    let _ = writeln!(
        out,
        "    pub fn decode(buf: &[u8]) -> Result<Option<Self>, ::lcm_codec::DecodeError> {{"
    );
    let _ = writeln!(out, "        use ::lcm_codec::Message as _;\n        if buf.len() < 8 {{ return Err(::lcm_codec::DecodeError::Truncated {{ needed: 8 - buf.len(), at: 0, len: buf.len() }}); }}");
    let _ = writeln!(out, "        let mut fp = [0u8; 8]; fp.copy_from_slice(&buf[..8]);\n        match u64::from_be_bytes(fp) {{");
    for (_, path, variant) in &registry {
        let _ = writeln!(out, "            <{path} as ::lcm_codec::Message>::FINGERPRINT => Ok(Some(Self::{variant}(<{path}>::decode(buf)?))),");
    }
    let _ = writeln!(out, "            _ => Ok(None),\n        }}\n    }}\n");
    let _ = writeln!(out, "    /// The LCM type name.\n    pub fn type_name(&self) -> &'static str {{\n        use ::lcm_codec::Message as _;\n        match self {{");
    for (_, path, variant) in &registry {
        let _ = writeln!(
            out,
            "            Self::{variant}(_) => <{path}>::TYPE_NAME,"
        );
    }
    let _ = writeln!(out, "        }}\n    }}\n}}");
    Ok(out)
}
