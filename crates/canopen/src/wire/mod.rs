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

/// The view half of every wire module: `Packet<T: AsRef<[u8]>>` with `new_unchecked`,
/// `new_checked`, `check_len` and `into_inner`. The module writes its getters (and setters)
/// in an `impl` block of its own.
///
/// `exact LEN, Error` accepts buffers of exactly `LEN` bytes and refuses others with
/// `Error::Length { expected, actual }`; `|len| check, Error` runs `check` (a
/// `Result<(), Error>`) on the buffer length `len`.
macro_rules! packet_view {
    ($(#[$attr:meta])* exact $len:expr, $err:ident) => {
        packet_view! {
            $(#[$attr])*
            |actual| if actual == $len {
                Ok(())
            } else {
                Err($err::Length { expected: $len, actual })
            },
            $err
        }
    };
    ($(#[$attr:meta])* |$n:ident| $check:expr, $err:ty) => {
        $(#[$attr])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        pub struct Packet<T: AsRef<[u8]>> {
            buffer: T,
        }

        impl<T: AsRef<[u8]>> Packet<T> {
            /// Wrap a buffer without checking its length; getters panic on a short buffer.
            pub const fn new_unchecked(buffer: T) -> Packet<T> {
                Packet { buffer }
            }

            /// Wrap a buffer after [`Packet::check_len`].
            pub fn new_checked(buffer: T) -> Result<Packet<T>, $err> {
                let packet = Packet::new_unchecked(buffer);
                packet.check_len()?;
                Ok(packet)
            }

            /// Whether the buffer has a length of this service's frames.
            pub fn check_len(&self) -> Result<(), $err> {
                let $n = self.buffer.as_ref().len();
                $check
            }

            /// The buffer.
            pub fn into_inner(self) -> T {
                self.buffer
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
