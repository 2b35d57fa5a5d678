//! Parameter values as ROS 2 carries them (`rcl_interfaces/ParameterValue`), and how YAML text
//! becomes one.

use std::fmt;

use serde_yaml::Value as Yaml;
use thiserror::Error;

/// The type of a parameter value, one per `rcl_interfaces/ParameterType` constant (less NOT_SET).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ParamType {
    /// `PARAMETER_BOOL`.
    Bool,
    /// `PARAMETER_INTEGER` (i64).
    Integer,
    /// `PARAMETER_DOUBLE` (f64).
    Double,
    /// `PARAMETER_STRING`.
    String,
    /// `PARAMETER_BYTE_ARRAY`.
    ByteArray,
    /// `PARAMETER_BOOL_ARRAY`.
    BoolArray,
    /// `PARAMETER_INTEGER_ARRAY`.
    IntegerArray,
    /// `PARAMETER_DOUBLE_ARRAY`.
    DoubleArray,
    /// `PARAMETER_STRING_ARRAY`.
    StringArray,
}

impl ParamType {
    /// The `rcl_interfaces/ParameterType` constant for this type.
    pub fn ros_type_id(self) -> u8 {
        match self {
            ParamType::Bool => 1,
            ParamType::Integer => 2,
            ParamType::Double => 3,
            ParamType::String => 4,
            ParamType::ByteArray => 5,
            ParamType::BoolArray => 6,
            ParamType::IntegerArray => 7,
            ParamType::DoubleArray => 8,
            ParamType::StringArray => 9,
        }
    }

    /// The name used in documentation and errors (`double[]`, `string`, …).
    pub fn name(self) -> &'static str {
        match self {
            ParamType::Bool => "bool",
            ParamType::Integer => "integer",
            ParamType::Double => "double",
            ParamType::String => "string",
            ParamType::ByteArray => "byte[]",
            ParamType::BoolArray => "bool[]",
            ParamType::IntegerArray => "integer[]",
            ParamType::DoubleArray => "double[]",
            ParamType::StringArray => "string[]",
        }
    }

    /// Whether values of this type are arrays.
    pub fn is_array(self) -> bool {
        matches!(
            self,
            ParamType::ByteArray
                | ParamType::BoolArray
                | ParamType::IntegerArray
                | ParamType::DoubleArray
                | ParamType::StringArray
        )
    }
}

impl fmt::Display for ParamType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A parameter value, mirroring `rcl_interfaces/ParameterValue`.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamValue {
    /// A boolean.
    Bool(bool),
    /// A 64-bit signed integer.
    Integer(i64),
    /// A 64-bit float.
    Double(f64),
    /// A UTF-8 string.
    String(String),
    /// Raw bytes.
    ByteArray(Vec<u8>),
    /// Booleans.
    BoolArray(Vec<bool>),
    /// Integers.
    IntegerArray(Vec<i64>),
    /// Doubles.
    DoubleArray(Vec<f64>),
    /// Strings.
    StringArray(Vec<String>),
}

impl ParamValue {
    /// The type of this value.
    pub fn param_type(&self) -> ParamType {
        match self {
            ParamValue::Bool(_) => ParamType::Bool,
            ParamValue::Integer(_) => ParamType::Integer,
            ParamValue::Double(_) => ParamType::Double,
            ParamValue::String(_) => ParamType::String,
            ParamValue::ByteArray(_) => ParamType::ByteArray,
            ParamValue::BoolArray(_) => ParamType::BoolArray,
            ParamValue::IntegerArray(_) => ParamType::IntegerArray,
            ParamValue::DoubleArray(_) => ParamType::DoubleArray,
            ParamValue::StringArray(_) => ParamType::StringArray,
        }
    }

    /// Whether this is an array with no elements (its element type is then meaningless).
    pub fn is_empty_array(&self) -> bool {
        match self {
            ParamValue::ByteArray(v) => v.is_empty(),
            ParamValue::BoolArray(v) => v.is_empty(),
            ParamValue::IntegerArray(v) => v.is_empty(),
            ParamValue::DoubleArray(v) => v.is_empty(),
            ParamValue::StringArray(v) => v.is_empty(),
            _ => false,
        }
    }
}

/// Writes a double so that it reads back as a double in YAML (`1.0`, not `1`).
fn fmt_double(f: &mut fmt::Formatter<'_>, x: f64) -> fmt::Result {
    if x.is_nan() {
        f.write_str(".nan")
    } else if x.is_infinite() {
        f.write_str(if x > 0.0 { ".inf" } else { "-.inf" })
    } else if x.fract() == 0.0 && x.abs() < 1e15 {
        write!(f, "{x:.1}")
    } else {
        write!(f, "{x}")
    }
}

/// Writes a string quoted only where YAML would otherwise read it as something else.
fn fmt_string(f: &mut fmt::Formatter<'_>, s: &str) -> fmt::Result {
    // Flow indicators would end or nest a list item, so strings holding them are quoted too.
    let plain = !s.is_empty()
        && !s.contains([',', '[', ']', '{', '}', '#'])
        && matches!(serde_yaml::from_str::<Yaml>(s), Ok(Yaml::String(back)) if back == s);
    if plain {
        f.write_str(s)
    } else {
        write!(f, "{s:?}")
    }
}

impl fmt::Display for ParamValue {
    /// YAML flow form: `true`, `3`, `0.15`, `/gps/fix`, `[-30.0, 30.0]`, `""`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fn list<T>(
            f: &mut fmt::Formatter<'_>,
            items: &[T],
            each: impl Fn(&mut fmt::Formatter<'_>, &T) -> fmt::Result,
        ) -> fmt::Result {
            f.write_str("[")?;
            for (i, item) in items.iter().enumerate() {
                if i > 0 {
                    f.write_str(", ")?;
                }
                each(f, item)?;
            }
            f.write_str("]")
        }
        match self {
            ParamValue::Bool(b) => write!(f, "{b}"),
            ParamValue::Integer(i) => write!(f, "{i}"),
            ParamValue::Double(x) => fmt_double(f, *x),
            ParamValue::String(s) => fmt_string(f, s),
            ParamValue::ByteArray(v) => list(f, v, |f, b| write!(f, "{b}")),
            ParamValue::BoolArray(v) => list(f, v, |f, b| write!(f, "{b}")),
            ParamValue::IntegerArray(v) => list(f, v, |f, i| write!(f, "{i}")),
            ParamValue::DoubleArray(v) => list(f, v, |f, x| fmt_double(f, *x)),
            ParamValue::StringArray(v) => list(f, v, |f, s| fmt_string(f, s)),
        }
    }
}

/// Why a YAML value cannot be a parameter value.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ValueError {
    /// `null`, `~` or nothing after the colon.
    #[error("no value (write \"\" for an empty string)")]
    Null,
    /// An integer outside i64.
    #[error("integer {0} does not fit in 64 bits")]
    IntegerRange(String),
    /// A list whose items are not all of one type.
    #[error("list mixes {first} and {other} items; parameter arrays hold one type")]
    MixedList {
        /// Type of the first item.
        first: &'static str,
        /// Type of the first item that differs.
        other: &'static str,
    },
    /// A list inside a list, a map inside a list, or a YAML tag.
    #[error("{0} cannot be a parameter value")]
    Unsupported(&'static str),
    /// The text is not YAML at all.
    #[error("not valid YAML: {0}")]
    Syntax(String),
}

/// One scalar of a list, before the list's type is settled.
enum Item {
    Bool(bool),
    Int(i64),
    Double(f64),
    Str(String),
}

impl Item {
    fn kind(&self) -> &'static str {
        match self {
            Item::Bool(_) => "bool",
            Item::Int(_) => "integer",
            Item::Double(_) => "double",
            Item::Str(_) => "string",
        }
    }
}

fn scalar(value: &Yaml) -> Result<Item, ValueError> {
    match value {
        Yaml::Null => Err(ValueError::Null),
        Yaml::Bool(b) => Ok(Item::Bool(*b)),
        Yaml::Number(n) => {
            if let Some(i) = n.as_i64() {
                Ok(Item::Int(i))
            } else if n.is_f64() {
                Ok(Item::Double(n.as_f64().unwrap_or(f64::NAN)))
            } else {
                // A u64 above i64::MAX: the only number serde_yaml keeps that is neither.
                Err(ValueError::IntegerRange(n.to_string()))
            }
        }
        Yaml::String(s) => Ok(Item::Str(s.clone())),
        Yaml::Sequence(_) => Err(ValueError::Unsupported("a nested list")),
        Yaml::Mapping(_) => Err(ValueError::Unsupported("a map inside a list")),
        Yaml::Tagged(_) => Err(ValueError::Unsupported("a tagged YAML value")),
    }
}

/// Converts one YAML value (a scalar or a flat list) into a parameter value.
///
/// Lists must be homogeneous, as in rcl, with one leniency: a list of integers and doubles
/// becomes a double array, because `[-40, 40.5]` is what people write. `[]` becomes an empty
/// string array; [`super::NodeParams`] accepts an empty array for any array-typed key.
pub fn from_yaml(value: &Yaml) -> Result<ParamValue, ValueError> {
    let Yaml::Sequence(items) = value else {
        return match value {
            Yaml::Mapping(_) => Err(ValueError::Unsupported("a map")),
            _ => Ok(match scalar(value)? {
                Item::Bool(b) => ParamValue::Bool(b),
                Item::Int(i) => ParamValue::Integer(i),
                Item::Double(x) => ParamValue::Double(x),
                Item::Str(s) => ParamValue::String(s),
            }),
        };
    };
    let items = items.iter().map(scalar).collect::<Result<Vec<_>, _>>()?;
    let Some(first) = items.first() else {
        return Ok(ParamValue::StringArray(Vec::new()));
    };
    let numeric = |i: &Item| matches!(i, Item::Int(_) | Item::Double(_));
    let mixed = |ok: &dyn Fn(&Item) -> bool| {
        items
            .iter()
            .find(|i| !ok(i))
            .map(|other| ValueError::MixedList {
                first: first.kind(),
                other: other.kind(),
            })
    };
    match first {
        Item::Bool(_) => match mixed(&|i| matches!(i, Item::Bool(_))) {
            Some(e) => Err(e),
            None => Ok(ParamValue::BoolArray(
                items
                    .iter()
                    .filter_map(|i| {
                        if let Item::Bool(b) = i {
                            Some(*b)
                        } else {
                            None
                        }
                    })
                    .collect(),
            )),
        },
        Item::Str(_) => match mixed(&|i| matches!(i, Item::Str(_))) {
            Some(e) => Err(e),
            None => Ok(ParamValue::StringArray(
                items
                    .into_iter()
                    .filter_map(|i| if let Item::Str(s) = i { Some(s) } else { None })
                    .collect(),
            )),
        },
        Item::Int(_) | Item::Double(_) => {
            if let Some(e) = mixed(&numeric) {
                return Err(e);
            }
            if items.iter().all(|i| matches!(i, Item::Int(_))) {
                Ok(ParamValue::IntegerArray(
                    items
                        .iter()
                        .filter_map(|i| if let Item::Int(v) = i { Some(*v) } else { None })
                        .collect(),
                ))
            } else {
                Ok(ParamValue::DoubleArray(
                    items
                        .iter()
                        .filter_map(|i| match i {
                            Item::Int(v) => Some(*v as f64),
                            Item::Double(x) => Some(*x),
                            _ => None,
                        })
                        .collect(),
                ))
            }
        }
    }
}

/// Parses a command-line value (`-p name:=VALUE`) as rcl does: as YAML, so `1` is an integer,
/// `1.0` a double, `true` a bool, `[1, 2]` an integer array, and anything else a string.
///
/// Text that is not a YAML scalar or flat list (`{camera}`, `a: b`, unbalanced quotes) is taken as
/// the literal string, and an empty value is the empty string, so that shells stripping quotes
/// from `-p rig_file:=""` still do what was meant.
pub fn parse_yaml_scalar(text: &str) -> Result<ParamValue, ValueError> {
    if text.trim().is_empty() {
        return Ok(ParamValue::String(text.to_string()));
    }
    match serde_yaml::from_str::<Yaml>(text) {
        Ok(Yaml::Mapping(_)) | Err(_) => Ok(ParamValue::String(text.to_string())),
        Ok(Yaml::Null) => Err(ValueError::Null),
        Ok(Yaml::Tagged(_)) => Err(ValueError::Unsupported("a tagged YAML value")),
        Ok(value) => from_yaml(&value),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(s: &str) -> ParamValue {
        parse_yaml_scalar(s).unwrap()
    }

    #[test]
    fn scalars_follow_yaml_types() {
        assert_eq!(p("1"), ParamValue::Integer(1));
        assert_eq!(p("-7"), ParamValue::Integer(-7));
        assert_eq!(p("1.0"), ParamValue::Double(1.0));
        assert_eq!(p("0.2"), ParamValue::Double(0.2));
        assert_eq!(p("1e3"), ParamValue::Double(1000.0));
        assert_eq!(p("true"), ParamValue::Bool(true));
        assert_eq!(p("False"), ParamValue::Bool(false));
        assert_eq!(p("hello"), ParamValue::String("hello".into()));
        assert_eq!(p("/gps/fix"), ParamValue::String("/gps/fix".into()));
        assert_eq!(p("'1'"), ParamValue::String("1".into()));
        assert_eq!(p("\"true\""), ParamValue::String("true".into()));
        assert_eq!(p(""), ParamValue::String(String::new()));
        assert_eq!(p("{camera}"), ParamValue::String("{camera}".into()));
        assert_eq!(
            p("/{camera}/image_raw"),
            ParamValue::String("/{camera}/image_raw".into())
        );
    }

    #[test]
    fn lists_become_arrays() {
        assert_eq!(p("[1, 2]"), ParamValue::IntegerArray(vec![1, 2]));
        assert_eq!(p("[-40, 40]"), ParamValue::IntegerArray(vec![-40, 40]));
        assert_eq!(p("[-40, 40.5]"), ParamValue::DoubleArray(vec![-40.0, 40.5]));
        assert_eq!(
            p("[a,b]"),
            ParamValue::StringArray(vec!["a".into(), "b".into()])
        );
        assert_eq!(p("[true, false]"), ParamValue::BoolArray(vec![true, false]));
        assert_eq!(p("[]"), ParamValue::StringArray(vec![]));
    }

    #[test]
    fn bad_lists_and_nulls_are_rejected() {
        assert_eq!(
            parse_yaml_scalar("[1, a]"),
            Err(ValueError::MixedList {
                first: "integer",
                other: "string"
            })
        );
        assert_eq!(
            parse_yaml_scalar("[[1], [2]]"),
            Err(ValueError::Unsupported("a nested list"))
        );
        assert_eq!(parse_yaml_scalar("null"), Err(ValueError::Null));
        assert_eq!(parse_yaml_scalar("~"), Err(ValueError::Null));
        assert!(matches!(
            parse_yaml_scalar("18446744073709551615"),
            Err(ValueError::IntegerRange(_))
        ));
    }

    #[test]
    fn display_reads_back_as_the_same_value() {
        let values = [
            ParamValue::Bool(true),
            ParamValue::Integer(-3),
            ParamValue::Double(2.0),
            ParamValue::Double(0.15),
            ParamValue::String("lite".into()),
            ParamValue::String("".into()),
            ParamValue::String("true".into()),
            ParamValue::String("12".into()),
            ParamValue::String("/{camera}/image_raw".into()),
            ParamValue::DoubleArray(vec![-30.0, 30.0]),
            ParamValue::IntegerArray(vec![1, 2]),
            ParamValue::StringArray(vec!["a b".into(), "1".into(), "x".into()]),
        ];
        for v in values {
            assert_eq!(p(&v.to_string()), v, "{v}");
        }
    }
}
