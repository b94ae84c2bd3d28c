//! What a record field is, for the tables the core declares once (the observation, a step's
//! info row, an episode's statistics) and everything derived from them: the info row written by
//! name, the binding's exports to Python, the documentation tables. And what a configuration
//! field is ([`Setting`]: kind, bound, unit, doc), for the one declaration of `EnvConfig`
//! (`env/task.rs`) from which its checks, the binding's `CONFIG_FIELDS` and the docs follow.

use crate::error::{Error, Result};

/// How a field reaches Python (every record is stored as float64, the observation as float32).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dtype {
    Float32,
    Float64,
    Bool,
    Int64,
}

impl Dtype {
    /// numpy's name of the dtype.
    pub const fn name(self) -> &'static str {
        match self {
            Dtype::Float32 => "float32",
            Dtype::Float64 => "float64",
            Dtype::Bool => "bool",
            Dtype::Int64 => "int64",
        }
    }
}

/// One field of a record: name, dtype, unit ("–" where it has none) and a line of doc.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Field {
    pub name: &'static str,
    pub dtype: Dtype,
    pub unit: &'static str,
    pub doc: &'static str,
}

/// The position of `name` in `fields`, at compile time where it is used in a constant (a name
/// that is not there fails the build).
pub const fn index_of(fields: &[Field], name: &str) -> usize {
    let mut i = 0;
    while i < fields.len() {
        if str_eq(fields[i].name, name) {
            return i;
        }
        i += 1;
    }
    panic!("no field of that name")
}

const fn str_eq(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    if a.len() != b.len() {
        return false;
    }
    let mut i = 0;
    while i < a.len() {
        if a[i] != b[i] {
            return false;
        }
        i += 1;
    }
    true
}

/// A value that a record stores as f64.
pub trait RecordValue: Copy {
    const DTYPE: Dtype;
    fn to_f64(self) -> f64;
}

impl RecordValue for f64 {
    const DTYPE: Dtype = Dtype::Float64;
    fn to_f64(self) -> f64 {
        self
    }
}

impl RecordValue for bool {
    const DTYPE: Dtype = Dtype::Bool;
    fn to_f64(self) -> f64 {
        self as u8 as f64
    }
}

impl RecordValue for u32 {
    const DTYPE: Dtype = Dtype::Int64;
    fn to_f64(self) -> f64 {
        self as f64
    }
}

/// Declares a record once: a struct with one typed, documented field per entry, its table of
/// [`Field`]s in the same order, and `write`, which stores the struct as an f64 row by name.
///
/// ```ignore
/// record! {
///     /// What the record is.
///     pub struct StepInfo, FIELDS {
///         /// Centre of pressure on the saddle.
///         cp: f64 ["m"],
///     }
/// }
/// ```
#[macro_export]
macro_rules! record {
    (
        $(#[doc = $sdoc:literal])*
        pub struct $name:ident, $fields:ident {
            $( $(#[doc = $doc:literal])* $field:ident : $ty:ty [$unit:literal] ),* $(,)?
        }
    ) => {
        $(#[doc = $sdoc])*
        #[allow(non_snake_case)]
        #[derive(Clone, Copy, Debug, Default, PartialEq)]
        pub struct $name {
            $( $(#[doc = $doc])* pub $field: $ty, )*
        }

        /// The fields of the record, in the order of its row.
        pub const $fields: &[$crate::schema::Field] = &[
            $( $crate::schema::Field {
                name: stringify!($field),
                dtype: <$ty as $crate::schema::RecordValue>::DTYPE,
                unit: $unit,
                doc: concat!($($doc),*),
            }, )*
        ];

        impl $name {
            /// The record as a row of f64, in the order of its fields.
            pub fn write(&self, row: &mut [f64]) {
                let values = [$( $crate::schema::RecordValue::to_f64(self.$field), )*];
                row.copy_from_slice(&values);
            }
        }
    };
}

/// "a", "b" or "c": the names of a list, for error messages.
pub fn quoted_list(names: &[&str]) -> String {
    let quoted: Vec<String> = names.iter().map(|n| format!("{n:?}")).collect();
    match quoted.split_last() {
        Some((last, [])) => last.clone(),
        Some((last, rest)) => format!("{} or {last}", rest.join(", ")),
        None => String::new(),
    }
}

/// What a configuration field holds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Kind {
    /// A finite number (an integer is read as one), within the field's bound.
    Float,
    /// A non-negative integer (below 2**64), within the field's bound.
    Int,
    /// `true` or `false`, and nothing that reads as a number.
    Bool,
    /// One of these names; also null where `nullable`.
    Name {
        names: &'static [&'static str],
        nullable: bool,
    },
    /// A mapping of the field's own options (its type checks them), or null.
    Mapping,
}

impl Kind {
    /// The kind's name for the docs and the binding: "float", "int", "bool", "str", "mapping"
    /// ("… or null" where null is allowed).
    pub const fn name(self) -> &'static str {
        match self {
            Kind::Float => "float",
            Kind::Int => "int",
            Kind::Bool => "bool",
            Kind::Name { nullable: false, .. } => "str",
            Kind::Name { nullable: true, .. } => "str or null",
            Kind::Mapping => "mapping or null",
        }
    }
}

/// The interval a number field must lie in: `[lo, hi]`, either end open where said, the
/// infinite ends always open (the value must be finite).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bound {
    pub lo: f64,
    pub lo_open: bool,
    pub hi: f64,
    pub hi_open: bool,
}

impl Bound {
    /// `[lo, hi]`.
    pub const fn closed(lo: f64, hi: f64) -> Bound {
        Bound {
            lo,
            lo_open: false,
            hi,
            hi_open: false,
        }
    }

    /// `(lo, hi]`.
    pub const fn above(lo: f64, hi: f64) -> Bound {
        Bound {
            lo,
            lo_open: true,
            hi,
            hi_open: false,
        }
    }

    /// `(lo, hi)`.
    pub const fn open(lo: f64, hi: f64) -> Bound {
        Bound {
            lo,
            lo_open: true,
            hi,
            hi_open: true,
        }
    }

    /// Any finite number.
    pub const FINITE: Bound = Bound::open(f64::NEG_INFINITY, f64::INFINITY);
    /// `[0, ∞)`.
    pub const NON_NEGATIVE: Bound = Bound::open(0.0, f64::INFINITY).closed_below();
    /// `(0, ∞)`.
    pub const POSITIVE: Bound = Bound::open(0.0, f64::INFINITY);

    const fn closed_below(self) -> Bound {
        Bound { lo_open: false, ..self }
    }

    pub fn contains(&self, v: f64) -> bool {
        v.is_finite()
            && (if self.lo_open { v > self.lo } else { v >= self.lo })
            && (if self.hi_open { v < self.hi } else { v <= self.hi })
    }

    /// The interval as written in the docs: `(0, 1e6]`, `[0, ∞)`.
    pub fn text(&self) -> String {
        format!(
            "{}{}, {}{}",
            if self.lo_open { "(" } else { "[" },
            number(self.lo),
            number(self.hi),
            if self.hi_open { ")" } else { "]" }
        )
    }
}

/// A bound's end as the docs write it: 0.01, 1e6, 1e-6, ∞.
fn number(v: f64) -> String {
    if v.is_infinite() {
        return if v > 0.0 { "∞" } else { "−∞" }.into();
    }
    if v != 0.0 && !(1e-3..1e5).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// One configuration field: name, kind, bound (number fields), unit ("–" where it has none)
/// and a line of doc.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Setting {
    pub name: &'static str,
    pub kind: Kind,
    pub bound: Option<Bound>,
    pub unit: &'static str,
    pub doc: &'static str,
}

impl Setting {
    /// What a value of the field must be, for messages: "a number in (0, 1e6] s".
    pub fn expected(&self) -> String {
        let unit = match self.unit {
            "–" => String::new(),
            u => format!(" {u}"),
        };
        let within = self.bound.map_or(String::new(), |b| format!(" in {}{unit}", b.text()));
        match self.kind {
            Kind::Float => format!("a finite number{within}"),
            Kind::Int if self.bound.is_none() => "an integer in [0, 2**64)".into(),
            Kind::Int => format!("an integer{within}"),
            Kind::Bool => "true or false".into(),
            Kind::Name { names, nullable } => {
                let names = quoted_list(names);
                if nullable {
                    format!("null (or \"none\") or one of {names}")
                } else {
                    format!("one of {names}")
                }
            }
            Kind::Mapping => "a mapping or null".into(),
        }
    }

    /// The refusal of a value (as the user wrote it): the field, the value and what it must be.
    pub fn refusal(&self, value: &str) -> Error {
        Error::Input(format!("{} = {value} must be {}", self.name, self.expected()))
    }

    /// Checks a value of the field given as JSON, before serde reads it: its type (a boolean is
    /// never a number, a float never an integer) and, for numbers, its bound.
    pub fn check_json(&self, value: &serde_json::Value) -> Result<()> {
        use serde_json::Value;
        let ok = match (self.kind, value) {
            (Kind::Float, Value::Number(n)) => n.as_f64().is_some_and(|v| self.within(v)),
            (Kind::Int, Value::Number(n)) => n.as_u64().is_some_and(|v| self.within(v as f64)),
            (Kind::Bool, Value::Bool(_)) => true,
            (Kind::Name { nullable, .. }, Value::Null) => nullable,
            // "none" is the old spelling of null.
            (Kind::Name { names, nullable }, Value::String(name)) => {
                names.contains(&name.as_str()) || (nullable && name == "none")
            }
            (Kind::Mapping, Value::Null | Value::Object(_)) => true,
            _ => false,
        };
        if ok {
            Ok(())
        } else {
            Err(self.refusal(&value.to_string()))
        }
    }

    /// Checks a field's value as the configuration holds it.
    pub fn check<T: SettingValue>(&self, value: &T) -> Result<()> {
        if let Some(v) = value.number() {
            if !self.within(v) {
                return Err(self.refusal(&format!("{v:?}")));
            }
        }
        value.check()
    }

    fn within(&self, v: f64) -> bool {
        self.bound.is_none_or(|b| b.contains(v)) && v.is_finite()
    }
}

/// A type a configuration field can have: its [`Kind`], its value as a number (number kinds)
/// and any checks of its own (a mapping's options).
pub trait SettingValue {
    const KIND: Kind;

    fn number(&self) -> Option<f64> {
        None
    }

    fn check(&self) -> Result<()> {
        Ok(())
    }
}

impl SettingValue for f64 {
    const KIND: Kind = Kind::Float;
    fn number(&self) -> Option<f64> {
        Some(*self)
    }
}

impl SettingValue for usize {
    const KIND: Kind = Kind::Int;
    fn number(&self) -> Option<f64> {
        Some(*self as f64)
    }
}

impl SettingValue for u64 {
    const KIND: Kind = Kind::Int;
    fn number(&self) -> Option<f64> {
        Some(*self as f64)
    }
}

impl SettingValue for bool {
    const KIND: Kind = Kind::Bool;
}

#[cfg(test)]
mod tests {
    use super::*;

    crate::record! {
        /// A record for the test.
        pub struct Sample, SAMPLE_FIELDS {
            /// A length.
            length: f64 ["m"],
            /// A flag.
            flag: bool ["–"],
            /// A count.
            count: u32 ["count"],
        }
    }

    #[test]
    fn a_record_writes_its_fields_by_name_in_table_order() {
        let s = Sample {
            length: 1.5,
            flag: true,
            count: 7,
        };
        let mut row = [0.0; 3];
        s.write(&mut row);
        assert_eq!(row, [1.5, 1.0, 7.0]);
        assert_eq!(SAMPLE_FIELDS[1].name, "flag");
        assert_eq!(SAMPLE_FIELDS[2].dtype, Dtype::Int64);
        assert_eq!(SAMPLE_FIELDS[0].doc.trim(), "A length.");
        const COUNT: usize = index_of(SAMPLE_FIELDS, "count");
        assert_eq!(COUNT, 2);
    }
}
