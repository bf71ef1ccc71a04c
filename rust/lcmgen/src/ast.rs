//! The parsed LCM type language.

/// A primitive LCM type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Prim {
    /// `int8_t`
    I8,
    /// `int16_t`
    I16,
    /// `int32_t`
    I32,
    /// `int64_t`
    I64,
    /// `float`
    F32,
    /// `double`
    F64,
    /// `string`
    Str,
    /// `boolean`
    Bool,
    /// `byte`
    Byte,
}

impl Prim {
    /// Parse an LCM primitive type name.
    pub fn from_lcm(s: &str) -> Option<Prim> {
        Some(match s {
            "int8_t" => Prim::I8,
            "int16_t" => Prim::I16,
            "int32_t" => Prim::I32,
            "int64_t" => Prim::I64,
            "float" => Prim::F32,
            "double" => Prim::F64,
            "string" => Prim::Str,
            "boolean" => Prim::Bool,
            "byte" => Prim::Byte,
            _ => return None,
        })
    }

    /// The LCM spelling (hashed into fingerprints).
    pub fn lcm_name(self) -> &'static str {
        match self {
            Prim::I8 => "int8_t",
            Prim::I16 => "int16_t",
            Prim::I32 => "int32_t",
            Prim::I64 => "int64_t",
            Prim::F32 => "float",
            Prim::F64 => "double",
            Prim::Str => "string",
            Prim::Bool => "boolean",
            Prim::Byte => "byte",
        }
    }

    /// True for the integer types that may size an array.
    pub fn is_integer(self) -> bool {
        matches!(self, Prim::I8 | Prim::I16 | Prim::I32 | Prim::I64)
    }
}

/// A member's type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TypeRef {
    /// A primitive.
    Prim(Prim),
    /// A struct, fully qualified (`package.name`).
    User(String),
}

/// One array dimension.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Dim {
    /// A fixed size, with the text it was written as.
    Const(String, usize),
    /// Sized by an earlier integer member.
    Var(String),
}

/// A struct member.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Member {
    /// Name.
    pub name: String,
    /// Element type.
    pub ty: TypeRef,
    /// Array dimensions, outermost first.
    pub dims: Vec<Dim>,
    /// The comment above it.
    pub doc: String,
}

/// A constant.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Const {
    /// Name.
    pub name: String,
    /// Type.
    pub ty: Prim,
    /// The literal as written.
    pub value: String,
    /// The comment above it.
    pub doc: String,
}

/// A struct.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Struct {
    /// Package, possibly empty.
    pub package: String,
    /// Name.
    pub name: String,
    /// Members in wire order.
    pub members: Vec<Member>,
    /// Constants.
    pub consts: Vec<Const>,
    /// The comment above it.
    pub doc: String,
}

impl Struct {
    /// `package.name`, or `name` with no package.
    pub fn full_name(&self) -> String {
        if self.package.is_empty() {
            self.name.clone()
        } else {
            format!("{}.{}", self.package, self.name)
        }
    }
}
