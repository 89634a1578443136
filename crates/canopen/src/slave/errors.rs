//! Errors of the device: the error register 0x1001 (CiA 301 7.5.2.2), the pre-defined error
//! field 0x1003 and the EMCY messages that report them.

use super::CanopenNode;
use crate::Instant;
use crate::emcy::{ErrorCode, ErrorRegister};
use crate::nmt::NmtState;

/// The error register bits an error code belongs to (CiA 301 7.5.2.2, by error class):
/// always bit 0 (generic), plus current (2xxx), voltage (3xxx), temperature (4xxx),
/// communication (81xx, 82xx), device profile (other 8xxx, motion) or manufacturer (FFxx).
pub const fn register_bits(code: u16) -> u8 {
    let class = match code >> 12 {
        0x2 => ErrorRegister::CURRENT,
        0x3 => ErrorRegister::VOLTAGE,
        0x4 => ErrorRegister::TEMPERATURE,
        0x8 if code >> 8 == 0x81 || code >> 8 == 0x82 => ErrorRegister::COMMUNICATION,
        0x8 => ErrorRegister::DEVICE_PROFILE,
        0xF if code >> 8 == 0xFF => ErrorRegister::MANUFACTURER,
        _ => 0,
    };
    class | ErrorRegister::GENERIC
}

impl CanopenNode {
    /// Signal an error: error register (0x1001) gets the bits of `code`
    /// ([`register_bits`]), the pre-defined error field 0x1003 records it, and an EMCY goes
    /// out (unless NMT stopped or 0x1014 bit 31 is set).
    pub fn signal_emcy(&mut self, now: Instant, code: u16, manufacturer: [u8; 5]) {
        let bits = register_bits(code);
        if !self.active_errors.iter().any(|(c, _)| *c == code) {
            self.active_errors.push((code, bits));
        }
        self.record_error(code);
        let register = self.update_register();
        if self.may_send_emcy()
            && self
                .emcy
                .signal(now, ErrorCode::from_raw(code), register, manufacturer)
                .is_err()
        {
            self.emcy_overflows += 1;
        }
        self.pump(now);
    }

    /// The error `code` is gone: its register bits are cleared and an EMCY "error reset"
    /// (0x0000) with the remaining register goes out. `None` clears every active error.
    pub fn clear_error(&mut self, now: Instant, code: Option<u16>) {
        let before = self.active_errors.len();
        match code {
            Some(c) => self.active_errors.retain(|(e, _)| *e != c),
            None => self.active_errors.clear(),
        }
        if self.active_errors.len() == before {
            return;
        }
        let register = self.update_register();
        if self.may_send_emcy() && self.emcy.reset(now, register).is_err() {
            self.emcy_overflows += 1;
        }
        self.pump(now);
    }

    pub(super) fn may_send_emcy(&self) -> bool {
        self.emcy_enabled
            && self.powered
            && matches!(
                self.nmt.state(),
                NmtState::PreOperational | NmtState::Operational
            )
    }

    fn update_register(&mut self) -> ErrorRegister {
        let bits = self.active_errors.iter().fold(0u8, |acc, (_, b)| acc | b);
        let _ = self.od.set_u8(0x1001, 0, bits);
        ErrorRegister(bits)
    }

    /// Push `code` onto the pre-defined error field 0x1003 (newest at :01).
    fn record_error(&mut self, code: u16) {
        let Some(obj) = self.od.object(0x1003) else {
            return;
        };
        let capacity = obj.subs().filter(|s| s.sub() > 0).count() as u8;
        if capacity == 0 {
            return;
        }
        for sub in (2..=capacity).rev() {
            if let Ok(v) = self.od.get_u32(0x1003, sub - 1) {
                let _ = self.od.set_u32(0x1003, sub, v);
            }
        }
        let _ = self.od.set_u32(0x1003, 1, u32::from(code));
        let n = self.od.get_u8(0x1003, 0).unwrap_or(0);
        let _ = self.od.set_u8(0x1003, 0, n.saturating_add(1).min(capacity));
    }

    /// A communication error that is reported but not held active (CiA 301 leaves the
    /// register to the application; the next valid PDO shows the error is gone).
    pub(super) fn signal_pdo_emcy(&mut self, now: Instant, code: u16) {
        self.record_error(code);
        let register = ErrorRegister(self.error_register() | register_bits(code));
        if self.may_send_emcy()
            && self
                .emcy
                .signal(now, ErrorCode::from_raw(code), register, [0; 5])
                .is_err()
        {
            self.emcy_overflows += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn register_bits_follow_the_error_class() {
        assert_eq!(
            register_bits(0x2310),
            ErrorRegister::GENERIC | ErrorRegister::CURRENT
        );
        assert_eq!(
            register_bits(0x3210),
            ErrorRegister::GENERIC | ErrorRegister::VOLTAGE
        );
        assert_eq!(
            register_bits(0x4210),
            ErrorRegister::GENERIC | ErrorRegister::TEMPERATURE
        );
        assert_eq!(
            register_bits(0x8130),
            ErrorRegister::GENERIC | ErrorRegister::COMMUNICATION
        );
        assert_eq!(
            register_bits(0x8611),
            ErrorRegister::GENERIC | ErrorRegister::DEVICE_PROFILE
        );
        assert_eq!(
            register_bits(0xFF01),
            ErrorRegister::GENERIC | ErrorRegister::MANUFACTURER
        );
        assert_eq!(register_bits(0x1000), ErrorRegister::GENERIC);
    }
}
