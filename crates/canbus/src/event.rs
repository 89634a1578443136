//! Bus-state events: what SocketCAN error frames (`CAN_ERR_FLAG`) say, decoded.
//!
//! The kernel delivers an error frame to a `CAN_RAW` socket when one of the socket's error
//! mask classes (`CAN_RAW_ERR_FILTER`) is set in its id. The class bits and data bytes are the
//! uapi header `linux/can/error.h`; the constants below repeat the ones this crate decodes.
//! Each error frame becomes one [`BusEvent`], queued by the bus and returned by
//! [`Bus::poll_event`](crate::Bus::poll_event). The in-memory bus, the fault injector and replay
//! produce the same events, so the gateway's bus-off handling can be tested without hardware.

use core::fmt;

use canopen::Instant;

/// TX timeout (by netdevice driver).
pub const CAN_ERR_TX_TIMEOUT: u32 = 0x0001;
/// Lost arbitration; `data[0]` = bit number.
pub const CAN_ERR_LOSTARB: u32 = 0x0002;
/// Controller problems; `data[1]` = [`CAN_ERR_CRTL_RX_WARNING`] and friends.
pub const CAN_ERR_CRTL: u32 = 0x0004;
/// Protocol violations; `data[2]` = type, `data[3]` = location.
pub const CAN_ERR_PROT: u32 = 0x0008;
/// Transceiver status; `data[4]`.
pub const CAN_ERR_TRX: u32 = 0x0010;
/// No acknowledge on transmission.
pub const CAN_ERR_ACK: u32 = 0x0020;
/// Bus off.
pub const CAN_ERR_BUSOFF: u32 = 0x0040;
/// Bus error (may flood).
pub const CAN_ERR_BUSERROR: u32 = 0x0080;
/// Controller restarted (after bus-off).
pub const CAN_ERR_RESTARTED: u32 = 0x0100;
/// Error counters in `data[6]` (TX) and `data[7]` (RX).
pub const CAN_ERR_CNT: u32 = 0x0200;

/// `data[1]` of a [`CAN_ERR_CRTL`] frame: RX buffer overflow.
pub const CAN_ERR_CRTL_RX_OVERFLOW: u8 = 0x01;
/// TX buffer overflow.
pub const CAN_ERR_CRTL_TX_OVERFLOW: u8 = 0x02;
/// Reached warning level for RX errors.
pub const CAN_ERR_CRTL_RX_WARNING: u8 = 0x04;
/// Reached warning level for TX errors.
pub const CAN_ERR_CRTL_TX_WARNING: u8 = 0x08;
/// Reached error-passive status RX.
pub const CAN_ERR_CRTL_RX_PASSIVE: u8 = 0x10;
/// Reached error-passive status TX.
pub const CAN_ERR_CRTL_TX_PASSIVE: u8 = 0x20;
/// Recovered to error-active state.
pub const CAN_ERR_CRTL_ACTIVE: u8 = 0x40;
/// `data[2]` of a [`CAN_ERR_PROT`] frame: active error announcement.
pub const CAN_ERR_PROT_ACTIVE: u8 = 0x40;

/// The classes every bus in this crate asks for by default (issue 11 item 4): controller
/// state changes (warning, passive, active again, overflows: [`CAN_ERR_CRTL`]), bus-off,
/// restart, TX timeout, lost arbitration, protocol violations, transceiver status, and the
/// error counters where the driver reports them.
///
/// [`CAN_ERR_ACK`] and [`CAN_ERR_BUSERROR`] are left out: on a bus without a second node
/// every transmission attempt ends in an ACK error, so they would arrive thousands of times
/// a second and say nothing the state changes do not. Some drivers mark such an attempt
/// [`CAN_ERR_PROT`] too, so protocol errors can still flood: the SocketCAN shell then merges
/// consecutive plain bus errors into one queued event (its queue is fixed-size, nothing
/// allocates, and a flood never pushes a state change out), and the gateway warns about bus
/// errors at most once a second, with the count (docs/canopen.md, "Bus states").
pub const DEFAULT_ERROR_MASK: u32 = CAN_ERR_TX_TIMEOUT
    | CAN_ERR_LOSTARB
    | CAN_ERR_CRTL
    | CAN_ERR_PROT
    | CAN_ERR_TRX
    | CAN_ERR_BUSOFF
    | CAN_ERR_RESTARTED
    | CAN_ERR_CNT;

/// Every error class.
pub const ALL_ERROR_CLASSES: u32 = 0x1FFF_FFFF;

/// A SocketCAN error frame: the class bits from its id (without `CAN_ERR_FLAG`) and the eight
/// data bytes. candump logs it as `2000XXXX#<16 hex digits>`.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct ErrorFrame {
    class: u32,
    data: [u8; 8],
}

impl ErrorFrame {
    /// An error frame; `class` is masked to the 29 id bits (any `CAN_ERR_FLAG` dropped).
    pub const fn new(class: u32, data: [u8; 8]) -> Self {
        Self {
            class: class & ALL_ERROR_CLASSES,
            data,
        }
    }

    /// The error class bits (`CAN_ERR_*`).
    pub const fn class(&self) -> u32 {
        self.class
    }

    pub const fn data(&self) -> &[u8; 8] {
        &self.data
    }

    /// TX and RX error counters, when the frame carries them (`CAN_ERR_CNT`, or non-zero
    /// `data[6..8]` as older drivers send without the class bit).
    pub const fn counters(&self) -> Option<ErrorCounters> {
        if self.class & CAN_ERR_CNT != 0 || self.data[6] != 0 || self.data[7] != 0 {
            Some(ErrorCounters {
                tx: self.data[6],
                rx: self.data[7],
            })
        } else {
            None
        }
    }

    /// What this frame means for the bus, most significant first: bus-off, restart, a
    /// controller state change (passive before warning before active), a controller overflow,
    /// else a plain bus error.
    pub const fn kind(&self) -> BusEventKind {
        let c = self.class;
        if c & CAN_ERR_BUSOFF != 0 {
            return BusEventKind::State(BusState::BusOff);
        }
        if c & CAN_ERR_RESTARTED != 0 {
            return BusEventKind::Restarted;
        }
        if c & CAN_ERR_CRTL != 0 {
            let d = self.data[1];
            if d & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE) != 0 {
                return BusEventKind::State(BusState::ErrorPassive);
            }
            if d & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING) != 0 {
                return BusEventKind::State(BusState::ErrorWarning);
            }
            if d & CAN_ERR_CRTL_ACTIVE != 0 {
                return BusEventKind::State(BusState::ErrorActive);
            }
            if d & (CAN_ERR_CRTL_RX_OVERFLOW | CAN_ERR_CRTL_TX_OVERFLOW) != 0 {
                return BusEventKind::Overflow {
                    rx: d & CAN_ERR_CRTL_RX_OVERFLOW != 0,
                    tx: d & CAN_ERR_CRTL_TX_OVERFLOW != 0,
                };
            }
        }
        if c & CAN_ERR_PROT != 0 && self.data[2] & CAN_ERR_PROT_ACTIVE != 0 {
            return BusEventKind::State(BusState::ErrorActive);
        }
        BusEventKind::BusError { classes: c }
    }

    /// The error frame a controller would send for a state change, for simulations and tests.
    pub const fn for_state(state: BusState) -> Self {
        match state {
            BusState::BusOff => Self::new(CAN_ERR_BUSOFF, [0; 8]),
            BusState::ErrorPassive => Self::new(
                CAN_ERR_CRTL,
                [
                    0,
                    CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE,
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                ],
            ),
            BusState::ErrorWarning => Self::new(
                CAN_ERR_CRTL,
                [
                    0,
                    CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING,
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                ],
            ),
            BusState::ErrorActive => {
                Self::new(CAN_ERR_CRTL, [0, CAN_ERR_CRTL_ACTIVE, 0, 0, 0, 0, 0, 0])
            }
        }
    }

    /// An error frame that decodes to `kind` (without counters), for events a simulation
    /// queued by kind alone; link events have none and give a plain bus error.
    pub const fn equivalent(kind: BusEventKind) -> Self {
        match kind {
            BusEventKind::State(s) => Self::for_state(s),
            BusEventKind::Restarted => Self::restarted(),
            BusEventKind::Overflow { rx, tx } => {
                let mut d = 0;
                if rx {
                    d |= CAN_ERR_CRTL_RX_OVERFLOW;
                }
                if tx {
                    d |= CAN_ERR_CRTL_TX_OVERFLOW;
                }
                Self::new(CAN_ERR_CRTL, [0, d, 0, 0, 0, 0, 0, 0])
            }
            BusEventKind::BusError { classes } => Self::new(classes, [0; 8]),
            BusEventKind::LinkDown | BusEventKind::LinkUp => Self::new(0, [0; 8]),
        }
    }

    /// The error frame a controller sends when it restarts after bus-off.
    pub const fn restarted() -> Self {
        Self::new(CAN_ERR_RESTARTED, [0; 8])
    }
}

impl fmt::Debug for ErrorFrame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:08X}#", self.class | crate::filter::ERR_FLAG)?;
        for b in self.data {
            write!(f, "{b:02X}")?;
        }
        Ok(())
    }
}

/// Transmit and receive error counters of the CAN controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ErrorCounters {
    pub tx: u8,
    pub rx: u8,
}

/// The CAN fault-confinement state of the local controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum BusState {
    /// Normal operation (error counters below 96).
    #[default]
    ErrorActive,
    /// An error counter reached 96.
    ErrorWarning,
    /// An error counter reached 128: the controller may only send passive error flags.
    ErrorPassive,
    /// TX error counter reached 256: the controller takes no part in bus traffic until it is
    /// restarted (by the driver's `restart-ms`, or `ip link set ... type can restart`).
    BusOff,
}

/// What a [`BusEvent`] reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum BusEventKind {
    /// The controller entered this fault-confinement state.
    State(BusState),
    /// The controller restarted after bus-off; it is error-active again.
    Restarted,
    /// The controller lost frames in its RX and/or TX buffer.
    Overflow { rx: bool, tx: bool },
    /// An error without a state change (protocol violation, no ACK, lost arbitration, TX
    /// timeout, transceiver); `classes` are the `CAN_ERR_*` bits.
    BusError { classes: u32 },
    /// The SocketCAN shell lost the interface (`ENETDOWN`, `ENODEV`); it reopens it per its
    /// reopen policy.
    LinkDown,
    /// The SocketCAN shell reopened the interface. Frames sent meanwhile were refused; peers
    /// may have restarted (re-check their state).
    LinkUp,
}

/// A bus-state event, stamped on the bus's clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct BusEvent {
    pub at: Instant,
    pub kind: BusEventKind,
    /// Error counters, when the error frame carried them.
    pub counters: Option<ErrorCounters>,
    /// The error frame this event was decoded from (`None` for link events and other events
    /// that no error frame reported).
    pub error_frame: Option<ErrorFrame>,
}

impl BusEvent {
    /// The event an error frame received at `at` reports.
    pub const fn from_error_frame(at: Instant, frame: ErrorFrame) -> Self {
        BusEvent {
            at,
            kind: frame.kind(),
            counters: frame.counters(),
            error_frame: Some(frame),
        }
    }

    /// An event without an error frame (link down/up).
    pub const fn new(at: Instant, kind: BusEventKind) -> Self {
        BusEvent {
            at,
            kind,
            counters: None,
            error_frame: None,
        }
    }

    /// The fault-confinement state this event puts the controller in, if it changes it.
    pub const fn state(&self) -> Option<BusState> {
        match self.kind {
            BusEventKind::State(s) => Some(s),
            BusEventKind::Restarted | BusEventKind::LinkUp => Some(BusState::ErrorActive),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constants_match_the_kernel_header() {
        assert_eq!(CAN_ERR_TX_TIMEOUT, libc::CAN_ERR_TX_TIMEOUT);
        assert_eq!(CAN_ERR_LOSTARB, libc::CAN_ERR_LOSTARB);
        assert_eq!(CAN_ERR_CRTL, libc::CAN_ERR_CRTL);
        assert_eq!(CAN_ERR_PROT, libc::CAN_ERR_PROT);
        assert_eq!(CAN_ERR_TRX, libc::CAN_ERR_TRX);
        assert_eq!(CAN_ERR_ACK, libc::CAN_ERR_ACK);
        assert_eq!(CAN_ERR_BUSOFF, libc::CAN_ERR_BUSOFF);
        assert_eq!(CAN_ERR_BUSERROR, libc::CAN_ERR_BUSERROR);
        assert_eq!(CAN_ERR_RESTARTED, libc::CAN_ERR_RESTARTED);
        assert_eq!(CAN_ERR_CNT, libc::CAN_ERR_CNT);
        assert_eq!(ALL_ERROR_CLASSES, libc::CAN_ERR_MASK);
    }

    #[test]
    fn decodes_state_changes() {
        let passive = ErrorFrame::new(CAN_ERR_CRTL | CAN_ERR_CNT, [0, 0x30, 0, 0, 0, 0, 130, 5]);
        assert_eq!(passive.kind(), BusEventKind::State(BusState::ErrorPassive));
        assert_eq!(passive.counters(), Some(ErrorCounters { tx: 130, rx: 5 }));
        let warn = ErrorFrame::new(CAN_ERR_CRTL, [0, 0x0C, 0, 0, 0, 0, 0, 0]);
        assert_eq!(warn.kind(), BusEventKind::State(BusState::ErrorWarning));
        assert_eq!(warn.counters(), None);
        assert_eq!(
            ErrorFrame::new(CAN_ERR_BUSOFF | CAN_ERR_CRTL, [0, 0x30, 0, 0, 0, 0, 0, 0]).kind(),
            BusEventKind::State(BusState::BusOff),
            "bus-off wins over the accompanying passive bits"
        );
        assert_eq!(ErrorFrame::restarted().kind(), BusEventKind::Restarted);
        assert_eq!(
            ErrorFrame::new(CAN_ERR_CRTL, [0, 0x01, 0, 0, 0, 0, 0, 0]).kind(),
            BusEventKind::Overflow {
                rx: true,
                tx: false
            }
        );
        assert_eq!(
            ErrorFrame::new(CAN_ERR_ACK, [0; 8]).kind(),
            BusEventKind::BusError {
                classes: CAN_ERR_ACK
            }
        );
        for s in [
            BusState::ErrorActive,
            BusState::ErrorWarning,
            BusState::ErrorPassive,
            BusState::BusOff,
        ] {
            assert_eq!(ErrorFrame::for_state(s).kind(), BusEventKind::State(s));
        }
        for kind in [
            BusEventKind::State(BusState::ErrorPassive),
            BusEventKind::Restarted,
            BusEventKind::Overflow { rx: true, tx: true },
            BusEventKind::BusError {
                classes: CAN_ERR_PROT | CAN_ERR_LOSTARB,
            },
        ] {
            assert_eq!(ErrorFrame::equivalent(kind).kind(), kind);
        }
        assert_eq!(
            format!("{:?}", ErrorFrame::restarted()),
            "20000100#0000000000000000"
        );
    }
}
