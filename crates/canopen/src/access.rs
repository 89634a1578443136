//! The seam between the SDO server and whatever holds the device's objects.
//!
//! The SDO server knows nothing about object dictionaries; it calls an [`ObjectAccess`] with the
//! index, sub-index and the whole value. The object dictionary (`od`) implements it with access
//! rights, value ranges and the PDO reconfiguration rules; tests implement it with a map.

use crate::abort::AbortCode;

/// Read and write access to a device's objects, one whole value at a time.
pub trait ObjectAccess {
    /// Copy the value of `index:sub` into `buf` and return its length in bytes.
    /// A value longer than `buf` is [`AbortCode::OutOfMemory`].
    fn read(&mut self, index: u16, sub: u8, buf: &mut [u8]) -> Result<usize, AbortCode>;

    /// Write the whole value of `index:sub`.
    fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), AbortCode>;
}
