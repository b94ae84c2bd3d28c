//! Enums of the configuration that are read and written as their names (`"project"`,
//! `"muscle"`, …): [`named_enum!`] declares the enum with its one parser, which serde goes
//! through too, so an unknown name gets the same message from every door.

pub use crate::schema::quoted_list;

/// Declares `pub enum $name { Variant = "name", … }` with `ALL`, `name()`, `from_name()` (the
/// error names `$what` and lists the names), serde as the name, and its kind as a
/// configuration field ([`crate::schema::SettingValue`]).
#[macro_export]
macro_rules! named_enum {
    (
        $(#[$meta:meta])*
        pub enum $ty:ident ($what:literal) {
            $( $(#[doc = $doc:literal])* $variant:ident = $name:literal ),+ $(,)?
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

            pub const fn name(self) -> &'static str {
                match self {
                    $( $ty::$variant => $name ),+
                }
            }

            /// The variant of a name (the one parser: serde goes through it too).
            pub fn from_name(name: &str) -> $crate::error::Result<$ty> {
                Self::ALL.into_iter().find(|v| v.name() == name).ok_or_else(|| {
                    $crate::error::Error::Input(format!(
                        "unknown {} {name:?} (use {})",
                        $what,
                        $crate::schema::quoted_list(&[$($name),+])
                    ))
                })
            }
        }

        impl $crate::schema::SettingValue for $ty {
            const KIND: $crate::schema::Kind = $crate::schema::Kind::Name {
                names: &[$($name),+],
                nullable: false,
            };
        }

        impl TryFrom<String> for $ty {
            type Error = $crate::error::Error;
            fn try_from(name: String) -> $crate::error::Result<$ty> {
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
    use super::quoted_list;

    #[test]
    fn lists_read_as_a_sentence() {
        assert_eq!(quoted_list(&["a"]), "\"a\"");
        assert_eq!(quoted_list(&["a", "b"]), "\"a\" or \"b\"");
        assert_eq!(
            quoted_list(&["project", "clip", "free"]),
            "\"project\", \"clip\" or \"free\""
        );
    }
}
