//! Enums of the configuration that are read and written as their names (`"project"`,
//! `"muscle"`, `"trim_lqr"`, …): [`named_enum!`] declares the enum with its one parser, which
//! serde goes through too, so an unknown name gets the same message from every door.

/// Declares `pub enum $name { Variant = "name", … }` with `ALL`, `NAMES`, `ALIASES`, `name()`,
/// `from_name()` (the error names `$what` and lists the names), `Display`, serde as the name, and
/// its kind as a configuration field ([`crate::schema::SettingValue`]).
///
/// A variant may list older names after its own (`TrimLqr = "trim_lqr" | "lqr"`): `from_name`
/// accepts them, everything written uses the variant's own name.
#[macro_export]
macro_rules! named_enum {
    (
        $(#[$meta:meta])*
        pub enum $ty:ident ($what:literal) {
            $( $(#[doc = $doc:literal])* $variant:ident = $name:literal $(| $alias:literal)* ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
        #[serde(try_from = "String", into = "&'static str")]
        pub enum $ty {
            $( $(#[doc = $doc])* $variant ),+
        }

        impl $ty {
            pub const ALL: [$ty; [$($name),+].len()] = [$($ty::$variant),+];
            /// Every variant's own name, in the order of `ALL`.
            pub const NAMES: [&'static str; [$($name),+].len()] = [$($name),+];
            /// The older names still accepted, each with its variant.
            pub const ALIASES: &'static [(&'static str, $ty)] = &[$($(($alias, $ty::$variant),)*)+];

            pub const fn name(self) -> &'static str {
                match self {
                    $( $ty::$variant => $name ),+
                }
            }

            /// The variant of a name or an alias (the one parser: serde goes through it too).
            pub fn from_name(name: &str) -> $crate::Result<$ty> {
                let own = Self::ALL.into_iter().find(|v| v.name() == name);
                let alias = || Self::ALIASES.iter().find(|(a, _)| *a == name).map(|&(_, v)| v);
                own.or_else(alias).ok_or_else(|| {
                    $crate::Error::Input(format!(
                        "unknown {} {name:?} (use {})",
                        $what,
                        $crate::schema::quoted_list(&Self::NAMES)
                    ))
                })
            }
        }

        impl std::fmt::Display for $ty {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl $crate::schema::SettingValue for $ty {
            const KIND: $crate::schema::Kind = $crate::schema::Kind::Name {
                names: &[$($name),+],
                nullable: false,
            };
        }

        impl TryFrom<String> for $ty {
            type Error = $crate::Error;
            fn try_from(name: String) -> $crate::Result<$ty> {
                $ty::from_name(&name)
            }
        }

        impl From<$ty> for &'static str {
            fn from(v: $ty) -> &'static str {
                v.name()
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use crate::schema::quoted_list;

    crate::named_enum! {
        /// A test enum with an alias.
        pub enum Fruit ("fruit") {
            /// Red.
            Apple = "apple" | "pomme",
            Pear = "pear",
        }
    }

    #[test]
    fn lists_read_as_a_sentence() {
        assert_eq!(quoted_list(&["a"]), "\"a\"");
        assert_eq!(quoted_list(&["a", "b"]), "\"a\" or \"b\"");
        assert_eq!(
            quoted_list(&["project", "clip", "free"]),
            "\"project\", \"clip\" or \"free\""
        );
    }

    #[test]
    fn aliases_parse_to_their_variant_and_are_never_written() {
        assert_eq!(Fruit::from_name("pomme").unwrap(), Fruit::Apple);
        assert_eq!(Fruit::ALIASES, &[("pomme", Fruit::Apple)]);
        assert_eq!(
            serde_json::to_value(Fruit::from_name("pomme").unwrap()).unwrap(),
            "apple"
        );
        let e = Fruit::from_name("Apple").unwrap_err().to_string();
        assert_eq!(
            e, "invalid input: unknown fruit \"Apple\" (use \"apple\" or \"pear\")",
            "{e}"
        );
    }
}
