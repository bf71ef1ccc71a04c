//! A parser for `.lcm` files.

use crate::ast::*;
use crate::GenError;

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Word(String),
    Num(String),
    Sym(char),
}

struct Lexer<'a> {
    src: &'a str,
    pos: usize,
    line: usize,
    /// The last comment block seen, for doc comments.
    doc: String,
}

impl<'a> Lexer<'a> {
    fn err(&self, file: &str, msg: impl Into<String>) -> GenError {
        GenError::Parse {
            file: file.to_string(),
            line: self.line,
            msg: msg.into(),
        }
    }

    /// The next token with the doc comment right before it.
    fn next(&mut self, file: &str) -> Result<Option<(Tok, String, usize)>, GenError> {
        let b = self.src.as_bytes();
        let mut doc = String::new();
        loop {
            while self.pos < b.len() && b[self.pos].is_ascii_whitespace() {
                if b[self.pos] == b'\n' {
                    self.line += 1;
                }
                self.pos += 1;
            }
            if self.src[self.pos..].starts_with("//") {
                let end = self.src[self.pos..]
                    .find('\n')
                    .map_or(b.len(), |e| self.pos + e);
                let text = self.src[self.pos + 2..end].trim();
                if !doc.is_empty() {
                    doc.push('\n');
                }
                doc.push_str(text);
                self.pos = end;
                continue;
            }
            if self.src[self.pos..].starts_with("/*") {
                let Some(e) = self.src[self.pos + 2..].find("*/") else {
                    return Err(self.err(file, "unterminated /* comment"));
                };
                let text = &self.src[self.pos + 2..self.pos + 2 + e];
                self.line += text.matches('\n').count();
                for l in text.lines() {
                    let l = l.trim().trim_start_matches('*').trim();
                    if !l.is_empty() {
                        if !doc.is_empty() {
                            doc.push('\n');
                        }
                        doc.push_str(l);
                    }
                }
                self.pos += e + 4;
                continue;
            }
            break;
        }
        self.doc = doc.clone();
        if self.pos >= b.len() {
            return Ok(None);
        }
        let line = self.line;
        let c = b[self.pos] as char;
        let start = self.pos;
        if c.is_ascii_alphabetic() || c == '_' {
            while self.pos < b.len()
                && (b[self.pos].is_ascii_alphanumeric()
                    || b[self.pos] == b'_'
                    || b[self.pos] == b'.')
            {
                self.pos += 1;
            }
            return Ok(Some((
                Tok::Word(self.src[start..self.pos].to_string()),
                doc,
                line,
            )));
        }
        if c.is_ascii_digit() || c == '-' || c == '+' {
            self.pos += 1;
            while self.pos < b.len()
                && (b[self.pos].is_ascii_alphanumeric()
                    || b[self.pos] == b'.'
                    || ((b[self.pos] == b'-' || b[self.pos] == b'+')
                        && matches!(b[self.pos - 1], b'e' | b'E')))
            {
                self.pos += 1;
            }
            return Ok(Some((
                Tok::Num(self.src[start..self.pos].to_string()),
                doc,
                line,
            )));
        }
        if "{}[];,=".contains(c) {
            self.pos += 1;
            return Ok(Some((Tok::Sym(c), doc, line)));
        }
        Err(self.err(file, format!("unexpected character `{c}`")))
    }
}

struct Parser<'a> {
    lex: Lexer<'a>,
    file: &'a str,
    peeked: Option<(Tok, String, usize)>,
}

impl<'a> Parser<'a> {
    fn err(&self, msg: impl Into<String>) -> GenError {
        self.lex.err(self.file, msg)
    }

    fn peek(&mut self) -> Result<Option<&(Tok, String, usize)>, GenError> {
        if self.peeked.is_none() {
            self.peeked = self.lex.next(self.file)?;
        }
        Ok(self.peeked.as_ref())
    }

    fn bump(&mut self) -> Result<(Tok, String, usize), GenError> {
        self.peek()?;
        self.peeked
            .take()
            .ok_or_else(|| self.err("unexpected end of file"))
    }

    fn word(&mut self, what: &str) -> Result<(String, String), GenError> {
        match self.bump()? {
            (Tok::Word(w), doc, _) => Ok((w, doc)),
            (t, _, _) => Err(self.err(format!("expected {what}, found {t:?}"))),
        }
    }

    fn sym(&mut self, c: char) -> Result<(), GenError> {
        match self.bump()? {
            (Tok::Sym(s), _, _) if s == c => Ok(()),
            (t, _, _) => Err(self.err(format!("expected `{c}`, found {t:?}"))),
        }
    }

    /// After one name of a declaration list: `,` means another follows
    /// (true), `;` ends the list (false); both are consumed.
    fn list_continues(&mut self) -> Result<bool, GenError> {
        if self.at_sym(',')? {
            self.bump()?;
            return Ok(true);
        }
        self.sym(';')?;
        Ok(false)
    }

    fn at_sym(&mut self, c: char) -> Result<bool, GenError> {
        Ok(matches!(self.peek()?, Some((Tok::Sym(s), _, _)) if *s == c))
    }
}

fn is_ident(s: &str) -> bool {
    let mut c = s.chars();
    matches!(c.next(), Some(ch) if ch.is_ascii_alphabetic() || ch == '_')
        && c.all(|ch| ch.is_ascii_alphanumeric() || ch == '_')
}

/// Parse one `.lcm` file's text; `file` names it in errors.
pub fn parse(src: &str, file: &str) -> Result<Vec<Struct>, GenError> {
    let mut p = Parser {
        lex: Lexer {
            src,
            pos: 0,
            line: 1,
            doc: String::new(),
        },
        file,
        peeked: None,
    };
    let mut package = String::new();
    let mut out = Vec::new();
    while let Some((tok, _, _)) = p.peek()?.cloned() {
        match tok {
            Tok::Word(w) if w == "package" => {
                p.bump()?;
                package = p.word("a package name")?.0;
                p.sym(';')?;
            }
            Tok::Word(w) if w == "struct" => {
                let (_, doc, _) = p.bump()?;
                out.push(parse_struct(&mut p, &package, doc)?);
            }
            Tok::Word(w) if w == "enum" => {
                return Err(p.err("LCM enums are not supported; use consts"))
            }
            t => return Err(p.err(format!("expected `package` or `struct`, found {t:?}"))),
        }
    }
    Ok(out)
}

fn parse_struct(p: &mut Parser<'_>, package: &str, doc: String) -> Result<Struct, GenError> {
    let (name, _) = p.word("a struct name")?;
    if !is_ident(&name) {
        return Err(p.err(format!("bad struct name `{name}`")));
    }
    p.sym('{')?;
    let mut s = Struct {
        package: package.to_string(),
        name,
        members: Vec::new(),
        consts: Vec::new(),
        doc,
    };
    loop {
        if p.at_sym('}')? {
            p.bump()?;
            break;
        }
        let (ty, doc) = p.word("a type")?;
        if ty == "const" {
            let (cty, _) = p.word("a const type")?;
            let prim = Prim::from_lcm(&cty)
                .filter(|t| !matches!(t, Prim::Str | Prim::Bool))
                .ok_or_else(|| p.err(format!("bad const type `{cty}`")))?;
            loop {
                let (cname, _) = p.word("a const name")?;
                p.sym('=')?;
                let value = match p.bump()? {
                    (Tok::Num(n), _, _) => n,
                    (t, _, _) => return Err(p.err(format!("expected a number, found {t:?}"))),
                };
                check_literal(p, prim, &value)?;
                s.consts.push(Const {
                    name: cname,
                    ty: prim,
                    value,
                    doc: doc.clone(),
                });
                if !p.list_continues()? {
                    break;
                }
            }
            continue;
        }
        let tref = match Prim::from_lcm(&ty) {
            Some(prim) => TypeRef::Prim(prim),
            None if ty.contains('.') => TypeRef::User(ty.clone()),
            None if is_ident(&ty) => TypeRef::User(if package.is_empty() {
                ty.clone()
            } else {
                format!("{package}.{ty}")
            }),
            None => return Err(p.err(format!("bad type `{ty}`"))),
        };
        loop {
            let (mname, _) = p.word("a member name")?;
            if !is_ident(&mname) {
                return Err(p.err(format!("bad member name `{mname}`")));
            }
            if s.members.iter().any(|m| m.name == mname) {
                return Err(p.err(format!("duplicate member `{mname}`")));
            }
            let mut dims = Vec::new();
            while p.at_sym('[')? {
                p.bump()?;
                let dim = match p.bump()? {
                    (Tok::Num(n), _, _) => {
                        let v: usize = n
                            .parse()
                            .map_err(|_| p.err(format!("bad array size `{n}`")))?;
                        Dim::Const(n, v)
                    }
                    (Tok::Word(w), _, _) => {
                        let sizer = s.members.iter().find(|m| m.name == w);
                        match sizer {
                            Some(m)
                                if m.dims.is_empty()
                                    && matches!(m.ty, TypeRef::Prim(t) if t.is_integer()) =>
                            {
                                Dim::Var(w)
                            }
                            _ => {
                                return Err(p.err(format!(
                                    "array size `{w}` must be an earlier integer member"
                                )))
                            }
                        }
                    }
                    (t, _, _) => return Err(p.err(format!("expected an array size, found {t:?}"))),
                };
                dims.push(dim);
                p.sym(']')?;
            }
            s.members.push(Member {
                name: mname,
                ty: tref.clone(),
                dims,
                doc: doc.clone(),
            });
            if !p.list_continues()? {
                break;
            }
        }
    }
    Ok(s)
}

fn check_literal(p: &Parser<'_>, t: Prim, v: &str) -> Result<(), GenError> {
    let ok = match t {
        Prim::I8 => parse_int(v).is_some_and(|x| i8::try_from(x).is_ok()),
        Prim::I16 => parse_int(v).is_some_and(|x| i16::try_from(x).is_ok()),
        Prim::I32 => parse_int(v).is_some_and(|x| i32::try_from(x).is_ok()),
        Prim::I64 => parse_int(v).is_some(),
        Prim::Byte => parse_int(v).is_some_and(|x| u8::try_from(x).is_ok()),
        Prim::F32 | Prim::F64 => v.parse::<f64>().is_ok(),
        Prim::Str | Prim::Bool => false,
    };
    if ok {
        Ok(())
    } else {
        Err(p.err(format!("`{v}` is not a valid {}", t.lcm_name())))
    }
}

/// Parse a decimal or 0x hex integer literal.
pub fn parse_int(v: &str) -> Option<i128> {
    let (neg, body) = match v.strip_prefix('-') {
        Some(b) => (true, b),
        None => (false, v.strip_prefix('+').unwrap_or(v)),
    };
    let x = if let Some(h) = body.strip_prefix("0x").or_else(|| body.strip_prefix("0X")) {
        i128::from_str_radix(h, 16).ok()?
    } else {
        body.parse::<i128>().ok()?
    };
    Some(if neg { -x } else { x })
}
