//! The ROS 2 field layout of a serde type, read off its `Serialize` impl.
//!
//! [`fields`] serializes a value through a recording serializer and returns the
//! `(ros_type, field_name)` list in wire order, e.g. `("float64[6]", "x")` or
//! `("GradientTerm[]", "terms")`. Nested messages appear under their Rust struct name
//! (which is the ROS message name). The interface-package test compares this list with the
//! `msg/*.msg` files, so the Rust types and the `.msg` files cannot drift apart.
//!
//! A sequence field needs at least one element in the value given, so that its element type
//! can be seen. [`layouts`] gives the same lists without a value, read off the type's
//! `Deserialize` impl instead, for the type and every message nested in it (the type hashes of
//! [`crate::type_hash`] need all of them).

use serde::de::{self, DeserializeOwned, DeserializeSeed, Visitor};
use serde::ser::{self, Impossible, Serialize};
use std::cell::RefCell;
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
impl de::Error for SchemaError {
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

/// One struct type's field list, as [`fields`] gives it: `name` is the Rust struct name
/// (the ROS message name; a service part is `<Service>Request` / `<Service>Response`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Layout {
    /// The Rust struct name.
    pub name: &'static str,
    /// `(ros_type, field_name)` in wire order.
    pub fields: Vec<(String, String)>,
}

/// The layout of `T` and of every struct type nested in it, each once, `T` first, then in
/// the order they first appear. Read off `T`'s `Deserialize` impl by deserializing a value
/// from nothing (zeros, empty strings, one element per sequence), so no value is needed and
/// sequences show their element type.
pub fn layouts<T: DeserializeOwned>() -> Result<Vec<Layout>, SchemaError> {
    let found = RefCell::new(Vec::new());
    let ty = RefCell::new(None);
    T::deserialize(Describer {
        found: &found,
        ty: &ty,
    })?;
    if ty.borrow().is_none() {
        return unsupported("a type that deserializes from nothing");
    }
    let found = found.into_inner();
    if found.is_empty() {
        return unsupported("a top-level non-struct value");
    }
    Ok(found)
}

/// Deserializes a zero value of any wire type, writing the ROS type it asked for into `ty`
/// and the layout of every struct it meets into `found`.
#[derive(Clone, Copy)]
struct Describer<'a> {
    found: &'a RefCell<Vec<Layout>>,
    ty: &'a RefCell<Option<String>>,
}

impl Describer<'_> {
    fn set(&self, t: impl Into<String>) {
        *self.ty.borrow_mut() = Some(t.into());
    }
}

/// The elements of a fixed array (`len`) or a one-element sequence: every element is
/// described, the first one's type names the element type.
struct Elements<'a> {
    found: &'a RefCell<Vec<Layout>>,
    left: usize,
    elem: &'a RefCell<Option<String>>,
}

impl<'de> de::SeqAccess<'de> for Elements<'_> {
    type Error = SchemaError;
    fn next_element_seed<S: DeserializeSeed<'de>>(
        &mut self,
        seed: S,
    ) -> Result<Option<S::Value>, SchemaError> {
        if self.left == 0 {
            return Ok(None);
        }
        self.left -= 1;
        let slot = RefCell::new(None);
        let v = seed.deserialize(Describer {
            found: self.found,
            ty: &slot,
        })?;
        let t = slot.into_inner();
        let mut elem = self.elem.borrow_mut();
        match (&*elem, t) {
            (_, None) => return unsupported("an element of no type"),
            (None, Some(t)) => *elem = Some(t),
            (Some(a), Some(b)) if *a != b => {
                return Err(SchemaError(format!("mixed element types {a} and {b}")))
            }
            _ => {}
        }
        Ok(Some(v))
    }
}

/// The fields of a struct, in order, each described into `fields`.
struct StructFields<'a> {
    found: &'a RefCell<Vec<Layout>>,
    names: std::slice::Iter<'static, &'static str>,
    fields: Vec<(String, String)>,
}

impl<'de> de::SeqAccess<'de> for StructFields<'_> {
    type Error = SchemaError;
    fn next_element_seed<S: DeserializeSeed<'de>>(
        &mut self,
        seed: S,
    ) -> Result<Option<S::Value>, SchemaError> {
        let Some(name) = self.names.next() else {
            return Ok(None);
        };
        let slot = RefCell::new(None);
        let v = seed.deserialize(Describer {
            found: self.found,
            ty: &slot,
        })?;
        let Some(t) = slot.into_inner() else {
            return Err(SchemaError(format!("field {name}: no type")));
        };
        self.fields.push((t, name.to_string()));
        Ok(Some(v))
    }
}

macro_rules! zero {
    ($($f:ident => $visit:ident($v:expr), $name:literal;)*) => {
        $(fn $f<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, SchemaError> {
            self.set($name);
            visitor.$visit($v)
        })*
    };
}

macro_rules! refuse {
    ($($f:ident: $what:literal),* $(,)?) => {
        $(fn $f<V: Visitor<'de>>(self, _visitor: V) -> Result<V::Value, SchemaError> {
            unsupported($what)
        })*
    };
}

impl<'de> de::Deserializer<'de> for Describer<'_> {
    type Error = SchemaError;

    zero! {
        deserialize_bool => visit_bool(false), "bool";
        deserialize_i8 => visit_i8(0), "int8";
        deserialize_i16 => visit_i16(0), "int16";
        deserialize_i32 => visit_i32(0), "int32";
        deserialize_i64 => visit_i64(0), "int64";
        deserialize_u8 => visit_u8(0), "uint8";
        deserialize_u16 => visit_u16(0), "uint16";
        deserialize_u32 => visit_u32(0), "uint32";
        deserialize_u64 => visit_u64(0), "uint64";
        deserialize_f32 => visit_f32(0.0), "float32";
        deserialize_f64 => visit_f64(0.0), "float64";
        deserialize_str => visit_str(""), "string";
        deserialize_string => visit_str(""), "string";
        deserialize_bytes => visit_bytes(&[]), "uint8[]";
        deserialize_byte_buf => visit_bytes(&[]), "uint8[]";
    }

    refuse! {
        deserialize_any: "a self-describing value",
        deserialize_char: "char",
        deserialize_option: "Option",
        deserialize_unit: "()",
        deserialize_map: "a map",
        deserialize_identifier: "an identifier",
        deserialize_ignored_any: "an ignored value",
    }

    fn deserialize_unit_struct<V: Visitor<'de>>(
        self,
        name: &'static str,
        visitor: V,
    ) -> Result<V::Value, SchemaError> {
        self.set(name);
        visitor.visit_unit()
    }

    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        visitor: V,
    ) -> Result<V::Value, SchemaError> {
        visitor.visit_newtype_struct(self)
    }

    fn deserialize_seq<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, SchemaError> {
        let elem = RefCell::new(None);
        let v = visitor.visit_seq(Elements {
            found: self.found,
            left: 1,
            elem: &elem,
        })?;
        match elem.into_inner() {
            Some(t) => self.set(format!("{t}[]")),
            None => return unsupported("a sequence that reads no element"),
        }
        Ok(v)
    }

    fn deserialize_tuple<V: Visitor<'de>>(
        self,
        len: usize,
        visitor: V,
    ) -> Result<V::Value, SchemaError> {
        let elem = RefCell::new(None);
        let v = visitor.visit_seq(Elements {
            found: self.found,
            left: len,
            elem: &elem,
        })?;
        match elem.into_inner() {
            Some(t) => self.set(format!("{t}[{len}]")),
            None => return unsupported("an empty array"),
        }
        Ok(v)
    }

    fn deserialize_tuple_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _len: usize,
        _visitor: V,
    ) -> Result<V::Value, SchemaError> {
        unsupported("a tuple struct")
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        name: &'static str,
        names: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, SchemaError> {
        // Parents before children: claim the slot first, fill it after the fields.
        let slot = {
            let mut found = self.found.borrow_mut();
            if found.iter().any(|l| l.name == name) {
                None
            } else {
                found.push(Layout {
                    name,
                    fields: Vec::new(),
                });
                Some(found.len() - 1)
            }
        };
        let mut access = StructFields {
            found: self.found,
            names: names.iter(),
            fields: Vec::new(),
        };
        let v = visitor.visit_seq(&mut access)?;
        if let Some(i) = slot {
            if let Some(l) = self.found.borrow_mut().get_mut(i) {
                l.fields = std::mem::take(&mut access.fields);
            }
        }
        self.set(name);
        Ok(v)
    }

    fn deserialize_enum<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _variants: &'static [&'static str],
        _visitor: V,
    ) -> Result<V::Value, SchemaError> {
        unsupported("an enum")
    }
}

#[cfg(test)]
mod tests {
    use super::msg_fields;

    /// [`super::layouts`] reads the same lists as [`super::fields`], without a value, and
    /// every nested struct, parents first.
    #[test]
    fn layouts_agree_with_fields_and_need_no_value() {
        use crate::formation_msgs::{GradientTerm, GradientTerms};
        use crate::rcl_interfaces::ParameterValue;
        let l = super::layouts::<GradientTerms>().unwrap();
        let names: Vec<&str> = l.iter().map(|l| l.name).collect();
        assert_eq!(names, ["GradientTerms", "Header", "Time", "GradientTerm"]);
        let sample = GradientTerms {
            terms: vec![GradientTerm::default()],
            ..Default::default()
        };
        assert_eq!(l[0].fields, super::fields(&sample).unwrap());
        assert_eq!(
            l[3].fields,
            super::fields(&GradientTerm::default()).unwrap()
        );
        let value = ParameterValue {
            byte_array_value: vec![0],
            bool_array_value: vec![false],
            integer_array_value: vec![0],
            double_array_value: vec![0.0],
            string_array_value: vec![String::new()],
            ..Default::default()
        };
        let l = super::layouts::<ParameterValue>().unwrap();
        assert_eq!(l[0].fields, super::fields(&value).unwrap());
        assert!(super::layouts::<u32>().is_err());
        assert!(super::layouts::<Option<GradientTerm>>().is_err());
    }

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
