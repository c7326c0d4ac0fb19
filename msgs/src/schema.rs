//! The ROS 2 field layout of a serde type, read off its `Serialize` impl.
//!
//! [`fields`] serializes a value through a recording serializer and returns the
//! `(ros_type, field_name)` list in wire order, e.g. `("float64[6]", "x")` or
//! `("GradientTerm[]", "terms")`. Nested messages appear under their Rust struct name
//! (which is the ROS message name). The interface-package test compares this list with the
//! `msg/*.msg` files, so the Rust types and the `.msg` files cannot drift apart.
//!
//! A sequence field needs at least one element in the value given, so that its element type
//! can be seen.

use serde::ser::{self, Impossible, Serialize};
use std::fmt;

/// Why a value could not be described.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SchemaError(pub String);

impl fmt::Display for SchemaError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for SchemaError {}
impl ser::Error for SchemaError {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        SchemaError(msg.to_string())
    }
}

fn unsupported<T>(what: &str) -> Result<T, SchemaError> {
    Err(SchemaError(format!(
        "{what} has no ROS 2 message equivalent"
    )))
}

/// The `(ros_type, field_name)` list of a `.msg` text, the form [`fields`] gives: comments
/// and constants skipped, package prefixes removed (`std_msgs/Header` -> `Header`), `byte`
/// read as `uint8` (one octet on the wire, a u8 in Rust). Lines that are not a field are
/// skipped, so a malformed text gives a short list, which the comparison then shows.
pub fn msg_fields(text: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for raw in text.lines() {
        let line = raw.split('#').next().unwrap_or("").trim();
        let mut parts = line.split_whitespace();
        let (Some(ty), Some(name)) = (parts.next(), parts.next()) else {
            continue;
        };
        if line.contains('=') {
            continue; // a constant
        }
        let base = ty.rsplit('/').next().unwrap_or(ty);
        let ty = match base.strip_prefix("byte") {
            Some(rest) if rest.is_empty() || rest.starts_with('[') => format!("uint8{rest}"),
            _ => base.to_string(),
        };
        out.push((ty, name.to_string()));
    }
    out
}

/// The `(ros_type, field_name)` list of a struct value, in wire order.
pub fn fields<T: Serialize>(value: &T) -> Result<Vec<(String, String)>, SchemaError> {
    value.serialize(FieldLister)
}

/// The ROS type of any value (`float64`, `string`, `Header`, `float64[6]`, `GradientTerm[]`).
pub fn type_of<T: Serialize + ?Sized>(value: &T) -> Result<String, SchemaError> {
    value.serialize(TypeNamer)
}

struct FieldLister;

struct FieldCollector {
    fields: Vec<(String, String)>,
}

impl ser::SerializeStruct for FieldCollector {
    type Ok = Vec<(String, String)>;
    type Error = SchemaError;
    fn serialize_field<T: Serialize + ?Sized>(
        &mut self,
        key: &'static str,
        value: &T,
    ) -> Result<(), SchemaError> {
        self.fields.push((type_of(value)?, key.to_string()));
        Ok(())
    }
    fn end(self) -> Result<Self::Ok, SchemaError> {
        Ok(self.fields)
    }
}

macro_rules! not_a_struct {
    ($($f:ident: $t:ty),* $(,)?) => {
        $(fn $f(self, _v: $t) -> Result<Self::Ok, SchemaError> { unsupported("a top-level non-struct value") })*
    };
}

impl ser::Serializer for FieldLister {
    type Ok = Vec<(String, String)>;
    type Error = SchemaError;
    type SerializeSeq = Impossible<Self::Ok, SchemaError>;
    type SerializeTuple = Impossible<Self::Ok, SchemaError>;
    type SerializeTupleStruct = Impossible<Self::Ok, SchemaError>;
    type SerializeTupleVariant = Impossible<Self::Ok, SchemaError>;
    type SerializeMap = Impossible<Self::Ok, SchemaError>;
    type SerializeStruct = FieldCollector;
    type SerializeStructVariant = Impossible<Self::Ok, SchemaError>;

    not_a_struct!(serialize_bool: bool, serialize_i8: i8, serialize_i16: i16, serialize_i32: i32,
        serialize_i64: i64, serialize_u8: u8, serialize_u16: u16, serialize_u32: u32,
        serialize_u64: u64, serialize_f32: f32, serialize_f64: f64, serialize_char: char,
        serialize_str: &str, serialize_bytes: &[u8]);
    fn serialize_none(self) -> Result<Self::Ok, SchemaError> {
        unsupported("Option")
    }
    fn serialize_some<T: Serialize + ?Sized>(self, _v: &T) -> Result<Self::Ok, SchemaError> {
        unsupported("Option")
    }
    fn serialize_unit(self) -> Result<Self::Ok, SchemaError> {
        unsupported("()")
    }
    fn serialize_unit_struct(self, _n: &'static str) -> Result<Self::Ok, SchemaError> {
        Ok(Vec::new())
    }
    fn serialize_unit_variant(
        self,
        _n: &'static str,
        _i: u32,
        _v: &'static str,
    ) -> Result<Self::Ok, SchemaError> {
        unsupported("an enum")
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        _n: &'static str,
        v: &T,
    ) -> Result<Self::Ok, SchemaError> {
        v.serialize(self)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _n: &'static str,
        _i: u32,
        _v: &'static str,
        _x: &T,
    ) -> Result<Self::Ok, SchemaError> {
        unsupported("an enum")
    }
    fn serialize_seq(self, _l: Option<usize>) -> Result<Self::SerializeSeq, SchemaError> {
        unsupported("a top-level sequence")
    }
    fn serialize_tuple(self, _l: usize) -> Result<Self::SerializeTuple, SchemaError> {
        unsupported("a top-level tuple")
    }
    fn serialize_tuple_struct(
        self,
        _n: &'static str,
        _l: usize,
    ) -> Result<Self::SerializeTupleStruct, SchemaError> {
        unsupported("a tuple struct")
    }
    fn serialize_tuple_variant(
        self,
        _n: &'static str,
        _i: u32,
        _v: &'static str,
        _l: usize,
    ) -> Result<Self::SerializeTupleVariant, SchemaError> {
        unsupported("an enum")
    }
    fn serialize_map(self, _l: Option<usize>) -> Result<Self::SerializeMap, SchemaError> {
        unsupported("a map")
    }
    fn serialize_struct(
        self,
        _n: &'static str,
        len: usize,
    ) -> Result<Self::SerializeStruct, SchemaError> {
        Ok(FieldCollector {
            fields: Vec::with_capacity(len),
        })
    }
    fn serialize_struct_variant(
        self,
        _n: &'static str,
        _i: u32,
        _v: &'static str,
        _l: usize,
    ) -> Result<Self::SerializeStructVariant, SchemaError> {
        unsupported("an enum")
    }
}

struct TypeNamer;

/// Collects the element types of an array (`fixed` = its length) or a sequence.
struct ElementTypes {
    fixed: Option<usize>,
    types: Vec<String>,
}

impl ElementTypes {
    fn push<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), SchemaError> {
        self.types.push(type_of(v)?);
        Ok(())
    }
    fn finish(self) -> Result<String, SchemaError> {
        let Some(first) = self.types.first() else {
            return Err(SchemaError(
                "an empty sequence: give the value at least one element to describe it".into(),
            ));
        };
        if self.types.iter().any(|t| t != first) {
            return Err(SchemaError(format!("mixed element types {:?}", self.types)));
        }
        Ok(match self.fixed {
            Some(n) => format!("{first}[{n}]"),
            None => format!("{first}[]"),
        })
    }
}

impl ser::SerializeSeq for ElementTypes {
    type Ok = String;
    type Error = SchemaError;
    fn serialize_element<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), SchemaError> {
        self.push(v)
    }
    fn end(self) -> Result<String, SchemaError> {
        self.finish()
    }
}

impl ser::SerializeTuple for ElementTypes {
    type Ok = String;
    type Error = SchemaError;
    fn serialize_element<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), SchemaError> {
        self.push(v)
    }
    fn end(self) -> Result<String, SchemaError> {
        self.finish()
    }
}

/// A nested struct: its type is its name; its fields are checked by its own `.msg` file.
struct NamedStruct(&'static str);

impl ser::SerializeStruct for NamedStruct {
    type Ok = String;
    type Error = SchemaError;
    fn serialize_field<T: Serialize + ?Sized>(
        &mut self,
        _k: &'static str,
        _v: &T,
    ) -> Result<(), SchemaError> {
        Ok(())
    }
    fn end(self) -> Result<String, SchemaError> {
        Ok(self.0.to_string())
    }
}

macro_rules! primitive {
    ($($f:ident: $t:ty => $name:literal),* $(,)?) => {
        $(fn $f(self, _v: $t) -> Result<String, SchemaError> { Ok($name.to_string()) })*
    };
}

impl ser::Serializer for TypeNamer {
    type Ok = String;
    type Error = SchemaError;
    type SerializeSeq = ElementTypes;
    type SerializeTuple = ElementTypes;
    type SerializeTupleStruct = Impossible<String, SchemaError>;
    type SerializeTupleVariant = Impossible<String, SchemaError>;
    type SerializeMap = Impossible<String, SchemaError>;
    type SerializeStruct = NamedStruct;
    type SerializeStructVariant = Impossible<String, SchemaError>;

    primitive!(serialize_bool: bool => "bool", serialize_i8: i8 => "int8", serialize_i16: i16 => "int16",
        serialize_i32: i32 => "int32", serialize_i64: i64 => "int64", serialize_u8: u8 => "uint8",
        serialize_u16: u16 => "uint16", serialize_u32: u32 => "uint32", serialize_u64: u64 => "uint64",
        serialize_f32: f32 => "float32", serialize_f64: f64 => "float64", serialize_str: &str => "string");
    fn serialize_char(self, _v: char) -> Result<String, SchemaError> {
        unsupported("char")
    }
    fn serialize_bytes(self, _v: &[u8]) -> Result<String, SchemaError> {
        Ok("uint8[]".into())
    }
    fn serialize_none(self) -> Result<String, SchemaError> {
        unsupported("Option")
    }
    fn serialize_some<T: Serialize + ?Sized>(self, _v: &T) -> Result<String, SchemaError> {
        unsupported("Option")
    }
    fn serialize_unit(self) -> Result<String, SchemaError> {
        unsupported("()")
    }
    fn serialize_unit_struct(self, n: &'static str) -> Result<String, SchemaError> {
        Ok(n.to_string())
    }
    fn serialize_unit_variant(
        self,
        _n: &'static str,
        _i: u32,
        _v: &'static str,
    ) -> Result<String, SchemaError> {
        unsupported("an enum")
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        _n: &'static str,
        v: &T,
    ) -> Result<String, SchemaError> {
        v.serialize(self)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _n: &'static str,
        _i: u32,
        _v: &'static str,
        _x: &T,
    ) -> Result<String, SchemaError> {
        unsupported("an enum")
    }
    fn serialize_seq(self, len: Option<usize>) -> Result<ElementTypes, SchemaError> {
        Ok(ElementTypes {
            fixed: None,
            types: Vec::with_capacity(len.unwrap_or(0)),
        })
    }
    fn serialize_tuple(self, len: usize) -> Result<ElementTypes, SchemaError> {
        Ok(ElementTypes {
            fixed: Some(len),
            types: Vec::with_capacity(len),
        })
    }
    fn serialize_tuple_struct(
        self,
        _n: &'static str,
        _l: usize,
    ) -> Result<Self::SerializeTupleStruct, SchemaError> {
        unsupported("a tuple struct")
    }
    fn serialize_tuple_variant(
        self,
        _n: &'static str,
        _i: u32,
        _v: &'static str,
        _l: usize,
    ) -> Result<Self::SerializeTupleVariant, SchemaError> {
        unsupported("an enum")
    }
    fn serialize_map(self, _l: Option<usize>) -> Result<Self::SerializeMap, SchemaError> {
        unsupported("a map")
    }
    fn serialize_struct(self, n: &'static str, _l: usize) -> Result<NamedStruct, SchemaError> {
        Ok(NamedStruct(n))
    }
    fn serialize_struct_variant(
        self,
        _n: &'static str,
        _i: u32,
        _v: &'static str,
        _l: usize,
    ) -> Result<Self::SerializeStructVariant, SchemaError> {
        unsupported("an enum")
    }
}

#[cfg(test)]
mod tests {
    use super::msg_fields;

    #[test]
    fn msg_text_fields_skip_comments_constants_and_packages() {
        let text = "# a comment\nuint8 READY=1\nstd_msgs/Header header  # stamp\n\nbyte[12] id\nfloat64[6] x\nstring s \"default\"\n";
        let got = msg_fields(text);
        let want = [
            ("Header", "header"),
            ("uint8[12]", "id"),
            ("float64[6]", "x"),
            ("string", "s"),
        ];
        assert_eq!(
            got,
            want.map(|(t, n)| (t.to_string(), n.to_string())).to_vec()
        );
    }
}
