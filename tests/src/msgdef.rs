//! A small reader of ROS 2 `.msg` files: constants and fields, in order.
//!
//! Only what message comparisons need: it does not resolve types, and it keeps default
//! values out of the field list.

/// One constant of a message (`uint8 DIVIDER=1`).
#[derive(Debug, Clone, PartialEq)]
pub struct Constant {
    /// Its type as written.
    pub ty: String,
    /// Its name.
    pub name: String,
    /// Its value as written.
    pub value: String,
}

/// One field of a message (`geometry_msgs/Point[] points`).
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    /// Its type as written.
    pub ty: String,
    /// Its name.
    pub name: String,
}

/// The constants and fields of a `.msg` file.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MsgDef {
    /// Constants, in file order.
    pub constants: Vec<Constant>,
    /// Fields, in file order.
    pub fields: Vec<Field>,
}

/// Why a `.msg` line could not be read.
#[derive(Debug, thiserror::Error)]
#[error("line {line}: {message}: {text:?}")]
pub struct MsgDefError {
    /// 1-based line number.
    pub line: usize,
    /// What is wrong.
    pub message: &'static str,
    /// The offending line.
    pub text: String,
}

/// Parses the text of a `.msg` file.
pub fn parse(text: &str) -> Result<MsgDef, MsgDefError> {
    let mut def = MsgDef::default();
    for (i, raw) in text.lines().enumerate() {
        let err = |message| MsgDefError {
            line: i + 1,
            message,
            text: raw.to_string(),
        };
        let trimmed = raw.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let (ty, rest) = trimmed
            .split_once(char::is_whitespace)
            .ok_or_else(|| err("a type without a name"))?;
        let rest = rest.trim_start();
        // A constant is `TYPE NAME=VALUE`; a field's default value never has '=' before it.
        let name_end = rest
            .find(|c: char| c.is_whitespace() || c == '=' || c == '#')
            .unwrap_or(rest.len());
        let name = &rest[..name_end];
        let after = rest[name_end..].trim_start();
        if name.is_empty() {
            return Err(err("a type without a name"));
        }
        if let Some(value) = after.strip_prefix('=') {
            // String constants run to the end of the line ('#' included); others stop at '#'.
            let value = if ty == "string" {
                value.trim()
            } else {
                value.split('#').next().unwrap_or_default().trim()
            };
            def.constants.push(Constant {
                ty: ty.to_string(),
                name: name.to_string(),
                value: value.to_string(),
            });
        } else {
            def.fields.push(Field {
                ty: ty.to_string(),
                name: name.to_string(),
            });
        }
    }
    Ok(def)
}

/// A `.msg` type in the spelling [`crate::schema::Shape::type_text`] uses for the Rust side:
/// packages dropped, `byte`/`char` as `uint8`, bounds dropped (`string<=8` → `string`,
/// `T[<=4]` → `T[]`).
pub fn rust_side_type(ty: &str) -> String {
    if let Some(open) = ty.find('[') {
        let element = rust_side_type(&ty[..open]);
        let inside = ty[open + 1..].trim_end_matches(']');
        return if inside.is_empty() || inside.starts_with("<=") {
            format!("{element}[]")
        } else {
            format!("{element}[{inside}]")
        };
    }
    let base = ty.split("<=").next().unwrap_or(ty);
    let base = base.rsplit('/').next().unwrap_or(base);
    match base {
        // ROS 2 maps both to a single octet; serde sees the u8 that stands for them.
        "byte" | "char" => "uint8".to_string(),
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_constants_fields_and_comments() {
        let def = parse(
            "# a comment\nuint8 A=1 # one\nstring S=a # b\n\nint32 x 5\n  float64[9] k # kk\n",
        )
        .unwrap();
        assert_eq!(
            def.constants,
            [
                Constant {
                    ty: "uint8".into(),
                    name: "A".into(),
                    value: "1".into()
                },
                Constant {
                    ty: "string".into(),
                    name: "S".into(),
                    value: "a # b".into()
                },
            ]
        );
        assert_eq!(
            def.fields,
            [
                Field {
                    ty: "int32".into(),
                    name: "x".into()
                },
                Field {
                    ty: "float64[9]".into(),
                    name: "k".into()
                },
            ]
        );
        assert!(parse("uint8\n").is_err());
    }

    #[test]
    fn maps_types_to_the_rust_side_spelling() {
        assert_eq!(rust_side_type("std_msgs/Header"), "Header");
        assert_eq!(rust_side_type("geometry_msgs/msg/Point[]"), "Point[]");
        assert_eq!(rust_side_type("byte"), "uint8");
        assert_eq!(rust_side_type("string<=8"), "string");
        assert_eq!(rust_side_type("float64[<=3]"), "float64[]");
        assert_eq!(rust_side_type("float64[9]"), "float64[9]");
    }
}
