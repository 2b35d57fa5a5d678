//! A serde `Serializer` that records the shape of a value instead of encoding it: struct field
//! names in order, and each field's type in `.msg` spelling (`uint32`, `float64[9]`, `Point[]`).
//!
//! Serializing a value of a message type through it gives the Rust side of the `.msg` ↔ Rust
//! comparison, exactly as serde (and so the CDR encoder) sees the type.

use serde::ser::{self, Serialize};

/// The recorded shape of one serialized value.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A primitive, string, sequence or array, by its `.msg` type spelling.
    Leaf(String),
    /// A struct: its Rust name and its fields in serialization order.
    Struct {
        /// The Rust struct name (equal to the ROS message name for message types).
        name: &'static str,
        /// Field names and shapes, in order.
        fields: Vec<(&'static str, Shape)>,
    },
}

impl Shape {
    /// The type as a `.msg` field would spell it, without the package (`Header`, `uint8[]`).
    pub fn type_text(&self) -> String {
        match self {
            Shape::Leaf(t) => t.clone(),
            Shape::Struct { name, .. } => (*name).to_string(),
        }
    }

    /// The fields of a struct as `(name, type)` pairs; empty for a leaf.
    pub fn field_list(&self) -> Vec<(String, String)> {
        match self {
            Shape::Leaf(_) => Vec::new(),
            Shape::Struct { fields, .. } => fields
                .iter()
                .map(|(n, s)| ((*n).to_string(), s.type_text()))
                .collect(),
        }
    }
}

/// Why a value's shape could not be recorded (a serde construct that ROS messages do not use).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct SchemaError(String);

impl ser::Error for SchemaError {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        SchemaError(msg.to_string())
    }
}

/// Records the shape of `value`.
pub fn describe<T: Serialize + ?Sized>(value: &T) -> Result<Shape, SchemaError> {
    value.serialize(ShapeSerializer)
}

/// The recording serializer; stateless, each compound collects its own parts.
pub struct ShapeSerializer;

/// Collects the element shapes of a sequence (`fixed = None`) or a fixed-size array.
pub struct ElementCollector {
    fixed: Option<usize>,
    elements: Vec<Shape>,
}

impl ElementCollector {
    fn finish(self) -> Result<Shape, SchemaError> {
        let mut types = self.elements.iter().map(Shape::type_text);
        let element = match types.next() {
            // An empty sequence says nothing about its element type: describe non-empty values.
            None => "<empty>".to_string(),
            Some(first) => {
                if let Some(other) = types.find(|t| *t != first) {
                    return Err(SchemaError(format!(
                        "sequence mixes element types {first} and {other}"
                    )));
                }
                first
            }
        };
        Ok(Shape::Leaf(match self.fixed {
            Some(n) => format!("{element}[{n}]"),
            // A Vec<u8> that serde walks element by element is wire-identical but 2–10× slower
            // than serde_bytes; spell it differently so the field check flags it.
            None if element == "uint8" => "uint8[] as a plain sequence (use serde_bytes)".into(),
            None => format!("{element}[]"),
        }))
    }
}

/// Collects the fields of a struct.
pub struct FieldCollector {
    name: &'static str,
    fields: Vec<(&'static str, Shape)>,
}

fn leaf(t: &str) -> Result<Shape, SchemaError> {
    Ok(Shape::Leaf(t.to_string()))
}

fn unsupported(what: &str) -> SchemaError {
    SchemaError(format!("{what} does not occur in ROS 2 messages"))
}

impl ser::Serializer for ShapeSerializer {
    type Ok = Shape;
    type Error = SchemaError;
    type SerializeSeq = ElementCollector;
    type SerializeTuple = ElementCollector;
    type SerializeTupleStruct = ser::Impossible<Shape, SchemaError>;
    type SerializeTupleVariant = ser::Impossible<Shape, SchemaError>;
    type SerializeMap = ser::Impossible<Shape, SchemaError>;
    type SerializeStruct = FieldCollector;
    type SerializeStructVariant = ser::Impossible<Shape, SchemaError>;

    fn serialize_bool(self, _: bool) -> Result<Shape, SchemaError> {
        leaf("bool")
    }
    fn serialize_i8(self, _: i8) -> Result<Shape, SchemaError> {
        leaf("int8")
    }
    fn serialize_i16(self, _: i16) -> Result<Shape, SchemaError> {
        leaf("int16")
    }
    fn serialize_i32(self, _: i32) -> Result<Shape, SchemaError> {
        leaf("int32")
    }
    fn serialize_i64(self, _: i64) -> Result<Shape, SchemaError> {
        leaf("int64")
    }
    fn serialize_u8(self, _: u8) -> Result<Shape, SchemaError> {
        leaf("uint8")
    }
    fn serialize_u16(self, _: u16) -> Result<Shape, SchemaError> {
        leaf("uint16")
    }
    fn serialize_u32(self, _: u32) -> Result<Shape, SchemaError> {
        leaf("uint32")
    }
    fn serialize_u64(self, _: u64) -> Result<Shape, SchemaError> {
        leaf("uint64")
    }
    fn serialize_f32(self, _: f32) -> Result<Shape, SchemaError> {
        leaf("float32")
    }
    fn serialize_f64(self, _: f64) -> Result<Shape, SchemaError> {
        leaf("float64")
    }
    fn serialize_char(self, _: char) -> Result<Shape, SchemaError> {
        Err(unsupported("a Rust char"))
    }
    fn serialize_str(self, _: &str) -> Result<Shape, SchemaError> {
        leaf("string")
    }
    fn serialize_bytes(self, _: &[u8]) -> Result<Shape, SchemaError> {
        leaf("uint8[]")
    }
    fn serialize_none(self) -> Result<Shape, SchemaError> {
        Err(unsupported("Option"))
    }
    fn serialize_some<T: Serialize + ?Sized>(self, _: &T) -> Result<Shape, SchemaError> {
        Err(unsupported("Option"))
    }
    fn serialize_unit(self) -> Result<Shape, SchemaError> {
        Err(unsupported("()"))
    }
    fn serialize_unit_struct(self, name: &'static str) -> Result<Shape, SchemaError> {
        Err(unsupported(&format!("unit struct {name}")))
    }
    fn serialize_unit_variant(
        self,
        name: &'static str,
        _: u32,
        _: &'static str,
    ) -> Result<Shape, SchemaError> {
        Err(unsupported(&format!("enum {name}")))
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        value: &T,
    ) -> Result<Shape, SchemaError> {
        value.serialize(self)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        name: &'static str,
        _: u32,
        _: &'static str,
        _: &T,
    ) -> Result<Shape, SchemaError> {
        Err(unsupported(&format!("enum {name}")))
    }
    fn serialize_seq(self, len: Option<usize>) -> Result<ElementCollector, SchemaError> {
        Ok(ElementCollector {
            fixed: None,
            elements: Vec::with_capacity(len.unwrap_or(0)),
        })
    }
    fn serialize_tuple(self, len: usize) -> Result<ElementCollector, SchemaError> {
        Ok(ElementCollector {
            fixed: Some(len),
            elements: Vec::with_capacity(len),
        })
    }
    fn serialize_tuple_struct(
        self,
        name: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleStruct, SchemaError> {
        Err(unsupported(&format!("tuple struct {name}")))
    }
    fn serialize_tuple_variant(
        self,
        name: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, SchemaError> {
        Err(unsupported(&format!("enum {name}")))
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, SchemaError> {
        Err(unsupported("a map"))
    }
    fn serialize_struct(
        self,
        name: &'static str,
        len: usize,
    ) -> Result<FieldCollector, SchemaError> {
        Ok(FieldCollector {
            name,
            fields: Vec::with_capacity(len),
        })
    }
    fn serialize_struct_variant(
        self,
        name: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, SchemaError> {
        Err(unsupported(&format!("enum {name}")))
    }
}

impl ser::SerializeSeq for ElementCollector {
    type Ok = Shape;
    type Error = SchemaError;
    fn serialize_element<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), SchemaError> {
        self.elements.push(describe(value)?);
        Ok(())
    }
    fn end(self) -> Result<Shape, SchemaError> {
        self.finish()
    }
}

impl ser::SerializeTuple for ElementCollector {
    type Ok = Shape;
    type Error = SchemaError;
    fn serialize_element<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), SchemaError> {
        self.elements.push(describe(value)?);
        Ok(())
    }
    fn end(self) -> Result<Shape, SchemaError> {
        self.finish()
    }
}

impl ser::SerializeStruct for FieldCollector {
    type Ok = Shape;
    type Error = SchemaError;
    fn serialize_field<T: Serialize + ?Sized>(
        &mut self,
        key: &'static str,
        value: &T,
    ) -> Result<(), SchemaError> {
        self.fields.push((key, describe(value)?));
        Ok(())
    }
    fn skip_field(&mut self, key: &'static str) -> Result<(), SchemaError> {
        // A skipped field would silently shift every later field on the wire.
        Err(SchemaError(format!(
            "field {key} of {} is skipped by serde",
            self.name
        )))
    }
    fn end(self) -> Result<Shape, SchemaError> {
        Ok(Shape::Struct {
            name: self.name,
            fields: self.fields,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use genmapping_msgs::sensor_msgs::{CameraInfo, Image};

    #[test]
    fn records_fields_in_order_with_msg_types() {
        let info = CameraInfo {
            d: vec![0.5],
            ..Default::default()
        };
        let fields = describe(&info).unwrap().field_list();
        let got: Vec<(&str, &str)> = fields
            .iter()
            .map(|(n, t)| (n.as_str(), t.as_str()))
            .collect();
        assert_eq!(
            got,
            [
                ("header", "Header"),
                ("height", "uint32"),
                ("width", "uint32"),
                ("distortion_model", "string"),
                ("d", "float64[]"),
                ("k", "float64[9]"),
                ("r", "float64[9]"),
                ("p", "float64[12]"),
                ("binning_x", "uint32"),
                ("binning_y", "uint32"),
                ("roi", "RegionOfInterest"),
            ]
        );
    }

    #[test]
    fn bytes_and_plain_u8_sequences_differ() {
        let image = describe(&Image::default()).unwrap().field_list();
        assert_eq!(image.last().unwrap(), &("data".into(), "uint8[]".into()));
        assert_eq!(
            describe(&vec![1u8, 2]).unwrap().type_text(),
            "uint8[] as a plain sequence (use serde_bytes)"
        );
    }
}
