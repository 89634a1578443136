//! The CRC of SDO block transfers (CiA 301, 7.2.4.3.16): CRC-16 with the CCITT polynomial
//! x^16 + x^12 + x^5 + 1 (0x1021), initial value 0, most significant bit first, no final XOR
//! (the parameters catalogues call CRC-16/XMODEM). Check value: "123456789" -> 0x31C3.

/// 256-entry lookup table, built at compile time.
const TABLE: [u16; 256] = build_table();

const POLY: u16 = 0x1021;

const fn build_table() -> [u16; 256] {
    let mut table = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = (i as u16) << 8;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ POLY
            } else {
                crc << 1
            };
            bit += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
}

/// An incremental CRC-16 over the bytes of a block transfer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Crc16 {
    value: u16,
}

impl Crc16 {
    /// A CRC over no bytes yet (initial value 0).
    pub const fn new() -> Crc16 {
        Crc16 { value: 0 }
    }

    /// Feed `data`.
    pub fn update(&mut self, data: &[u8]) {
        for &byte in data {
            let i = ((self.value >> 8) as u8 ^ byte) as usize;
            self.value = (self.value << 8) ^ TABLE[i];
        }
    }

    /// The CRC of all bytes fed so far.
    pub const fn value(self) -> u16 {
        self.value
    }
}

/// The CRC-16 of `data`.
pub fn crc16(data: &[u8]) -> u16 {
    let mut crc = Crc16::new();
    crc.update(data);
    crc.value()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bit-by-bit reference, straight from the polynomial definition.
    fn reference(data: &[u8]) -> u16 {
        let mut crc = 0u16;
        for &b in data {
            crc ^= (b as u16) << 8;
            for _ in 0..8 {
                crc = if crc & 0x8000 != 0 {
                    (crc << 1) ^ 0x1021
                } else {
                    crc << 1
                };
            }
        }
        crc
    }

    #[test]
    fn check_values() {
        assert_eq!(crc16(b"123456789"), 0x31C3);
        assert_eq!(crc16(b""), 0x0000);
        assert_eq!(crc16(&[0x00]), 0x0000);
        assert_eq!(crc16(b"A"), 0x58E5);
    }

    #[test]
    fn table_matches_bitwise_and_is_incremental() {
        let data: Vec<u8> = (0..=255u8).chain(0..100).collect();
        assert_eq!(crc16(&data), reference(&data));
        let mut crc = Crc16::new();
        for chunk in data.chunks(7) {
            crc.update(chunk);
        }
        assert_eq!(crc.value(), reference(&data));
    }
}
