//! Fingerprints, computed exactly as lcm-gen computes them (`lcmgen.c`:
//! `lcm_struct_hash`, and the generated `_hash_recursive`).

use std::collections::BTreeMap;

use crate::ast::{Dim, Struct, TypeRef};
use crate::GenError;

/// `hash_update`: the C code works on a signed `int64_t` (so `>> 55` is
/// arithmetic) and adds a signed `char`.
fn hash_update(v: i64, c: i8) -> i64 {
    (v.wrapping_shl(8) ^ (v >> 55)).wrapping_add(i64::from(c))
}

/// `hash_string_update`: the length (as a `char`), then each byte.
fn hash_string_update(mut v: i64, s: &str) -> i64 {
    v = hash_update(v, s.len() as i8);
    for b in s.bytes() {
        v = hash_update(v, b as i8);
    }
    v
}

/// The struct's own hash (`lcm_struct_hash`): member names, primitive type
/// names and dimensions; not the struct's name, nor nested types' names.
pub fn base_hash(s: &Struct) -> u64 {
    let mut v: i64 = 0x1234_5678;
    for m in &s.members {
        v = hash_string_update(v, &m.name);
        if let TypeRef::Prim(p) = m.ty {
            v = hash_string_update(v, p.lcm_name());
        }
        v = hash_update(v, m.dims.len() as i8);
        for d in &m.dims {
            let (mode, size) = match d {
                Dim::Const(text, _) => (0, text.as_str()),
                Dim::Var(name) => (1, name.as_str()),
            };
            v = hash_update(v, mode);
            v = hash_string_update(v, size);
        }
    }
    v as u64
}

/// The full fingerprint: the base hash plus every nested member's
/// fingerprint, rotated left by one; a type met again inside itself adds 0.
pub fn fingerprint(name: &str, all: &BTreeMap<String, Struct>) -> Result<u64, GenError> {
    fn rec(
        name: &str,
        all: &BTreeMap<String, Struct>,
        parents: &mut Vec<String>,
    ) -> Result<u64, GenError> {
        if parents.iter().any(|p| p == name) {
            return Ok(0);
        }
        let s = all
            .get(name)
            .ok_or_else(|| GenError::UnknownType(name.to_string()))?;
        parents.push(name.to_string());
        let mut h = base_hash(s);
        for m in &s.members {
            if let TypeRef::User(t) = &m.ty {
                h = h.wrapping_add(rec(t, all, parents)?);
            }
        }
        parents.pop();
        Ok(h.rotate_left(1))
    }
    rec(name, all, &mut Vec::new())
}
