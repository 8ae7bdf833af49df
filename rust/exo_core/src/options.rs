//! Options given by name: the dynamic [`Value`] a front end (Python's keyword arguments, a
//! configuration file) hands the core, and the [`options_table!`](crate::options_table) macro
//! that declares a configuration struct once — field, type, default, allowed range, unit, doc —
//! and generates the struct, its defaults, its validation, its construction from named values
//! and the [`OptionSpec`] table that front ends read (`exo_env.env_specs()`).
//!
//! Every conversion error names the option and what it allows; nothing is clipped.

use crate::error::{check_integer, check_range, Error, Result};

/// A value as a front end passes it: what a Python object, a YAML or a JSON value can be.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    None,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    List(Vec<Value>),
    Map(Vec<(String, Value)>),
}

impl Value {
    /// The name of the value's type, as Python names it.
    pub fn type_name(&self) -> &'static str {
        match self {
            Value::None => "NoneType",
            Value::Bool(_) => "bool",
            Value::Int(_) => "int",
            Value::Float(_) => "float",
            Value::Str(_) => "str",
            Value::List(_) => "list",
            Value::Map(_) => "dict",
        }
    }

    /// The value as a number (an integer or a float; a bool is not a number).
    pub fn number(&self, name: &str) -> Result<f64> {
        match self {
            Value::Int(i) => Ok(*i as f64),
            Value::Float(x) => Ok(*x),
            other => Err(wrong_type(name, "a number", other)),
        }
    }

    /// The value as a bool.
    pub fn flag(&self, name: &str) -> Result<bool> {
        match self {
            Value::Bool(b) => Ok(*b),
            other => Err(wrong_type(name, "a bool", other)),
        }
    }

    /// The value as a string.
    pub fn string(&self, name: &str) -> Result<&str> {
        match self {
            Value::Str(s) => Ok(s),
            other => Err(wrong_type(name, "a string", other)),
        }
    }

    /// The value as a list of numbers.
    pub fn numbers(&self, name: &str) -> Result<Vec<f64>> {
        match self {
            Value::List(items) => items
                .iter()
                .enumerate()
                .map(|(i, v)| v.number(&format!("{name}[{i}]")))
                .collect(),
            other => Err(wrong_type(name, "a sequence of numbers", other)),
        }
    }

    /// The value as a list.
    pub fn list(&self, name: &str) -> Result<&[Value]> {
        match self {
            Value::List(items) => Ok(items),
            other => Err(wrong_type(name, "a list", other)),
        }
    }

    /// The value as a map of names to values.
    pub fn map(&self, name: &str) -> Result<&[(String, Value)]> {
        match self {
            Value::Map(entries) => Ok(entries),
            other => Err(wrong_type(name, "a dict", other)),
        }
    }

    /// Whether the value is `None`.
    pub fn is_none(&self) -> bool {
        matches!(self, Value::None)
    }
}

/// The error for a value of the wrong type: "`name` must be `what`, got `type`".
pub fn wrong_type(name: &str, what: &str, got: &Value) -> Error {
    Error::WrongType {
        name: name.into(),
        expected: what.into(),
        got: got.type_name(),
    }
}

/// A map's entry `key`, if present.
pub fn entry<'a>(map: &'a [(String, Value)], key: &str) -> Option<&'a Value> {
    map.iter().find(|(k, _)| k == key).map(|(_, v)| v)
}

/// Fails on the first key of `map` that is not in `allowed` ("unknown `kind` `key`; allowed:
/// ...").
pub fn check_keys(map: &[(String, Value)], kind: &'static str, allowed: &[&str]) -> Result<()> {
    for (k, _) in map {
        if !allowed.contains(&k.as_str()) {
            return Err(Error::Unknown {
                kind,
                name: k.clone(),
                allowed: allowed.join(", "),
            });
        }
    }
    Ok(())
}

/// Allowed values of a numeric option (or of each element of a list option).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Smallest allowed value.
    pub min: f64,
    /// Largest allowed value.
    pub max: f64,
    /// Most elements of a list option.
    pub max_len: usize,
}

impl Bounds {
    /// Values in `[min, max]`.
    pub const fn range(min: f64, max: f64) -> Self {
        Self {
            min,
            max,
            max_len: usize::MAX,
        }
    }

    /// No numeric bounds (options that are not numbers, or validate themselves).
    pub const NONE: Self = Self::range(f64::NEG_INFINITY, f64::INFINITY);
}

/// One option of a configuration table, as front ends see it.
#[derive(Debug, Clone, PartialEq)]
pub struct OptionSpec {
    /// Name of the keyword.
    pub name: &'static str,
    /// Type, in Python's words (`float`, `int`, `bool`, `float | None`, `list[float]`, ...).
    pub kind: &'static str,
    /// The default, as a front end would pass it.
    pub default: Value,
    /// Allowed values of a number (or of each element of a list).
    pub bounds: Bounds,
    /// SI unit, `-` for dimensionless, empty where none applies.
    pub unit: &'static str,
    /// What the option does.
    pub doc: &'static str,
}

/// A type an option can have: how it is read from a [`Value`], checked against its bounds and
/// shown as a default.
pub trait OptionValue: Sized {
    /// Type in Python's words.
    const KIND: &'static str;
    /// Reads the value (types only; ranges are [`OptionValue::check`]'s).
    fn from_value(name: &str, value: &Value) -> Result<Self>;
    /// Checks the value against its bounds.
    fn check(&self, _name: &str, _bounds: &Bounds) -> Result<()> {
        Ok(())
    }
    /// The value as a front end passes it.
    fn to_value(&self) -> Value;
}

impl OptionValue for f64 {
    const KIND: &'static str = "float";
    fn from_value(name: &str, value: &Value) -> Result<Self> {
        value.number(name)
    }
    fn check(&self, name: &str, b: &Bounds) -> Result<()> {
        check_range(name, *self, b.min, b.max).map(|_| ())
    }
    fn to_value(&self) -> Value {
        Value::Float(*self)
    }
}

impl OptionValue for u32 {
    const KIND: &'static str = "int";
    fn from_value(name: &str, value: &Value) -> Result<Self> {
        match value {
            Value::Int(i) => u32::try_from(*i).map_err(|_| Error::OutOfRange {
                name: name.into(),
                value: *i as f64,
                min: 0.0,
                max: f64::from(u32::MAX),
            }),
            // A whole number beyond 64 bits (the bindings pass such integers as floats).
            Value::Float(x) if x.abs() >= 9.2e18 && (x.is_infinite() || x.fract() == 0.0) => {
                Err(Error::OutOfRange {
                    name: name.into(),
                    value: *x,
                    min: 0.0,
                    max: f64::from(u32::MAX),
                })
            }
            other => Err(wrong_type(name, "an integer", other)),
        }
    }
    fn check(&self, name: &str, b: &Bounds) -> Result<()> {
        check_integer(name, f64::from(*self), b.min, b.max).map(|_| ())
    }
    fn to_value(&self) -> Value {
        Value::Int(i64::from(*self))
    }
}

impl OptionValue for bool {
    const KIND: &'static str = "bool";
    fn from_value(name: &str, value: &Value) -> Result<Self> {
        value.flag(name)
    }
    fn to_value(&self) -> Value {
        Value::Bool(*self)
    }
}

impl OptionValue for String {
    const KIND: &'static str = "str";
    fn from_value(name: &str, value: &Value) -> Result<Self> {
        value.string(name).map(str::to_string)
    }
    fn to_value(&self) -> Value {
        Value::Str(self.clone())
    }
}

impl OptionValue for Option<f64> {
    const KIND: &'static str = "float | None";
    fn from_value(name: &str, value: &Value) -> Result<Self> {
        match value {
            Value::None => Ok(None),
            v => v.number(name).map(Some),
        }
    }
    fn check(&self, name: &str, b: &Bounds) -> Result<()> {
        self.map_or(Ok(()), |v| v.check(name, b))
    }
    fn to_value(&self) -> Value {
        self.map_or(Value::None, Value::Float)
    }
}

impl OptionValue for Vec<f64> {
    const KIND: &'static str = "list[float]";
    fn from_value(name: &str, value: &Value) -> Result<Self> {
        value.numbers(name)
    }
    fn check(&self, name: &str, b: &Bounds) -> Result<()> {
        if self.len() > b.max_len {
            return Err(Error::invalid(
                name,
                format!("at most {} entries, got {}", b.max_len, self.len()),
            ));
        }
        for (i, v) in self.iter().enumerate() {
            v.check(&format!("{name}[{i}]"), b)?;
        }
        Ok(())
    }
    fn to_value(&self) -> Value {
        Value::List(self.iter().copied().map(Value::Float).collect())
    }
}

/// Named settings, `name -> number` (a controller's overrides); checked by their owner.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Settings(pub Vec<(String, f64)>);

impl OptionValue for Settings {
    const KIND: &'static str = "dict[str, float]";
    fn from_value(name: &str, value: &Value) -> Result<Self> {
        if value.is_none() {
            return Ok(Self::default());
        }
        value
            .map(name)?
            .iter()
            .map(|(k, v)| Ok((k.clone(), v.number(&format!("{name}['{k}']"))?)))
            .collect::<Result<Vec<_>>>()
            .map(Self)
    }
    fn to_value(&self) -> Value {
        Value::Map(
            self.0
                .iter()
                .map(|(k, v)| (k.clone(), Value::Float(*v)))
                .collect(),
        )
    }
}

/// Declares a configuration struct once: after its name, what its options are called in errors
/// and the prefix of their names in messages; then for each field its doc, optional keyword
/// (`as "name"`, else the field's name), type, default, bounds and unit. Generates the struct, its
/// `Default`, `SPECS` (the [`OptionSpec`] table), `set` (one option by name, type-checked),
/// `from_options` (the defaults with named values applied, unknown names rejected) and
/// `check_fields` (every field against its bounds; cross-field rules are the owner's).
#[macro_export]
macro_rules! options_table {
    (
        $(#[$meta:meta])*
        $vis:vis struct $name:ident, $what:literal, $prefix:literal {
            $(
                $(#[doc = $doc:literal])+
                $field:ident $(as $key:literal)? : $ty:ty = $default:expr,
                    $bounds:expr, $unit:literal;
            )*
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, PartialEq)]
        $vis struct $name {
            $( $(#[doc = $doc])+ pub $field: $ty, )*
        }

        impl Default for $name {
            fn default() -> Self {
                Self { $( $field: $default, )* }
            }
        }

        impl $name {
            /// What a front end reads of every option, in declaration order.
            pub fn specs() -> Vec<$crate::options::OptionSpec> {
                let defaults = Self::default();
                vec![$(
                    $crate::options::OptionSpec {
                        name: $crate::options_table!(@key $field $($key)?),
                        kind: <$ty as $crate::options::OptionValue>::KIND,
                        default: $crate::options::OptionValue::to_value(&defaults.$field),
                        bounds: $bounds,
                        unit: $unit,
                        doc: concat!($($doc),+),
                    },
                )*]
            }

            /// Names of the options, in declaration order.
            pub const NAMES: &'static [&'static str] =
                &[$( $crate::options_table!(@key $field $($key)?), )*];

            /// Sets one option by name (types checked here, ranges by `check_fields`).
            pub fn set(&mut self, key: &str, value: &$crate::options::Value) -> $crate::Result<()> {
                match key {
                    $( $crate::options_table!(@key $field $($key)?) => {
                        self.$field = <$ty as $crate::options::OptionValue>::from_value(
                            concat!($prefix, $crate::options_table!(@key $field $($key)?)),
                            value,
                        )?;
                    } )*
                    other => {
                        return Err($crate::Error::Unknown {
                            kind: $what,
                            name: other.to_string(),
                            allowed: Self::NAMES.join(", "),
                        })
                    }
                }
                Ok(())
            }

            /// The defaults with `options` applied, each field checked against its bounds.
            pub fn from_options(options: &[(String, $crate::options::Value)]) -> $crate::Result<Self> {
                let mut out = Self::default();
                for (key, value) in options {
                    out.set(key, value)?;
                }
                out.check_fields()?;
                Ok(out)
            }

            /// Checks every field against its declared bounds.
            pub fn check_fields(&self) -> $crate::Result<()> {
                $(
                    $crate::options::OptionValue::check(
                        &self.$field,
                        concat!($prefix, $crate::options_table!(@key $field $($key)?)),
                        &$bounds,
                    )?;
                )*
                Ok(())
            }
        }
    };
    (@key $field:ident $key:literal) => { $key };
    (@key $field:ident) => { stringify!($field) };
}

#[cfg(test)]
mod tests {
    use super::*;

    options_table! {
        /// A table for the tests.
        pub struct Demo, "demo option", "" {
            /// A length.
            length: f64 = 1.0, Bounds::range(0.0, 2.0), "m";
            /// A count.
            count as "n": u32 = 3, Bounds::range(1.0, 10.0), "-";
            /// Horizons.
            horizons: Vec<f64> = vec![0.5], Bounds { max_len: 2, ..Bounds::range(0.0, 1.0) }, "s";
            /// A switch.
            on: bool = false, Bounds::NONE, "";
        }
    }

    fn opts(pairs: &[(&str, Value)]) -> Vec<(String, Value)> {
        pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect()
    }

    #[test]
    fn the_table_generates_defaults_specs_and_named_construction() {
        let d = Demo::from_options(&[]).unwrap();
        assert_eq!(d, Demo::default());
        let specs = Demo::specs();
        assert_eq!(
            specs.iter().map(|s| s.name).collect::<Vec<_>>(),
            ["length", "n", "horizons", "on"]
        );
        assert_eq!(specs[1].kind, "int");
        assert_eq!(specs[1].default, Value::Int(3));
        let d = Demo::from_options(&opts(&[
            ("n", Value::Int(4)),
            ("length", Value::Int(2)),
            (
                "horizons",
                Value::List(vec![Value::Float(0.1), Value::Int(1)]),
            ),
        ]))
        .unwrap();
        assert_eq!((d.count, d.length, d.horizons), (4, 2.0, vec![0.1, 1.0]));
    }

    #[test]
    fn bad_values_name_the_option_and_what_it_allows() {
        let err =
            |pairs: &[(&str, Value)]| Demo::from_options(&opts(pairs)).unwrap_err().to_string();
        assert_eq!(
            err(&[("length", Value::Float(3.0))]),
            "length = 3 is out of range: allowed 0 <= length <= 2"
        );
        assert_eq!(
            err(&[("n", Value::Int(0))]),
            "n = 0 is out of range: allowed 1 <= n <= 10"
        );
        assert_eq!(
            err(&[("n", Value::Int(-5))]),
            "n = -5 is out of range: allowed 0 <= n <= 4294967295"
        );
        assert_eq!(
            err(&[("n", Value::Float(2.5))]),
            "n must be an integer, got float"
        );
        assert_eq!(
            err(&[("length", Value::Str("big".into()))]),
            "length must be a number, got str"
        );
        assert_eq!(err(&[("on", Value::Int(1))]), "on must be a bool, got int");
        assert_eq!(
            err(&[("horizons", Value::List(vec![Value::Float(0.1); 3]))]),
            "horizons: at most 2 entries, got 3"
        );
        assert_eq!(
            err(&[("horizons", Value::List(vec![Value::Float(f64::NAN)]))]),
            "horizons[0] must be finite, got NaN"
        );
        assert_eq!(
            err(&[("width", Value::Float(1.0))]),
            "unknown demo option `width`; allowed: length, n, horizons, on"
        );
    }
}
