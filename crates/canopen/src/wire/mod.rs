//! Wire formats of the CiA 301 services, one module per service (after smoltcp's `wire`).
//!
//! Each module offers two levels:
//!
//! - a zero-copy `Packet<T: AsRef<[u8]>>` view over a frame's data bytes, with `new_unchecked`,
//!   `new_checked`/`check_len`, field getters, and setters when `T: AsMut<[u8]>`;
//! - a validated `…Repr` with `parse(&Frame)` and `emit() -> Frame`.
//!
//! Protocol code enums keep the raw value of codes they do not know in an `Unknown(raw)`
//! variant and convert both ways (`From`, `from_raw`, `raw`). Parse errors are typed enums that
//! say why a frame was rejected; there is no unit error.

/// Defines a protocol code enum with an `Unknown(raw)` catch-all and conversions both ways.
///
/// Construct values with `from_raw` (or `From`) so that a known code never ends up inside
/// `Unknown`. The modules below see it by textual scope; modules elsewhere in the crate
/// `use crate::wire::enum_with_unknown`.
macro_rules! enum_with_unknown {
    (
        $(#[$enum_attr:meta])*
        pub enum $name:ident($ty:ty) {
            $( $(#[$variant_attr:meta])* $variant:ident = $value:literal ),+ $(,)?
        }
    ) => {
        $(#[$enum_attr])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $name {
            $( $(#[$variant_attr])* $variant, )+
            /// A value this crate has no name for, kept as received.
            Unknown($ty),
        }

        impl $name {
            /// The variant for a raw value (`Unknown(raw)` when it has no name).
            pub const fn from_raw(raw: $ty) -> Self {
                match raw {
                    $( $value => $name::$variant, )+
                    other => $name::Unknown(other),
                }
            }

            /// The raw value on the wire.
            pub const fn raw(self) -> $ty {
                match self {
                    $( $name::$variant => $value, )+
                    $name::Unknown(other) => other,
                }
            }
        }

        impl ::core::convert::From<$ty> for $name {
            fn from(raw: $ty) -> Self {
                $name::from_raw(raw)
            }
        }

        impl ::core::convert::From<$name> for $ty {
            fn from(value: $name) -> Self {
                value.raw()
            }
        }
    };
}

pub(crate) use enum_with_unknown;

pub mod emcy;
pub mod heartbeat;
pub mod nmt;
pub mod sdo;
pub mod sync;
