//! One SDO upload or download, run to completion over a bus.

use canbus::{Bus, BusError};
use canopen::sdo::{ClientConfig, ClientEvent, RequestOptions, SdoClient, SdoError};
use canopen::{Duration, NodeId};

/// Largest value the commissioning commands transfer.
pub(crate) const MAX_VALUE: usize = 4096;

/// Why an SDO operation from the CLI failed.
#[derive(Debug, thiserror::Error)]
pub enum SdoFailure {
    #[error(transparent)]
    Sdo(#[from] SdoError),
    #[error(transparent)]
    Bus(#[from] BusError),
    #[error("value of {len} bytes is larger than {MAX_VALUE} bytes")]
    TooLarge { len: usize },
    /// The client answered an upload with a download event or the reverse.
    #[error("SDO client reported a {0} event for the other direction")]
    WrongEvent(&'static str),
}

fn client(node: NodeId, timeout: Duration, retries: u8) -> SdoClient<MAX_VALUE, 1> {
    SdoClient::new(
        node,
        ClientConfig {
            timeout,
            retries,
            ..ClientConfig::default()
        },
    )
}

/// Reads `index:sub` of `node`; `block` uses the block protocol.
pub fn sdo_upload<B: Bus>(
    bus: &mut B,
    node: NodeId,
    index: u16,
    sub: u8,
    timeout: Duration,
    block: bool,
) -> Result<Vec<u8>, SdoFailure> {
    let mut c = client(node, timeout, 1);
    let opts = RequestOptions::new().with_block(block);
    c.upload_with(bus.now(), index, sub, opts)
        .map_err(|_| SdoFailure::TooLarge { len: 0 })?;
    match run(bus, &mut c)? {
        ClientEvent::Uploaded { data, .. } => Ok(data.to_vec()),
        ClientEvent::Failed { error, .. } => Err(error.into()),
        ClientEvent::Downloaded { .. } => Err(SdoFailure::WrongEvent("download")),
    }
}

/// Writes `data` to `index:sub` of `node`.
pub fn sdo_download<B: Bus>(
    bus: &mut B,
    node: NodeId,
    index: u16,
    sub: u8,
    data: &[u8],
    timeout: Duration,
    block: bool,
) -> Result<(), SdoFailure> {
    let mut c = client(node, timeout, 1);
    let opts = RequestOptions::new().with_block(block);
    c.download_with(bus.now(), index, sub, data, opts)
        .map_err(|_| SdoFailure::TooLarge { len: data.len() })?;
    match run(bus, &mut c)? {
        ClientEvent::Downloaded { .. } => Ok(()),
        ClientEvent::Failed { error, .. } => Err(error.into()),
        ClientEvent::Uploaded { .. } => Err(SdoFailure::WrongEvent("upload")),
    }
}

/// Pumps frames between the bus and the client until the client reports its event.
pub(crate) fn run<B: Bus>(
    bus: &mut B,
    c: &mut SdoClient<MAX_VALUE, 1>,
) -> Result<ClientEvent<MAX_VALUE>, SdoFailure> {
    loop {
        while let Some(f) = c.poll_transmit() {
            bus.send(&f)?;
        }
        if let Some(ev) = c.poll_event() {
            return Ok(ev);
        }
        let now = bus.now();
        let wait = c.poll_timeout().map(|t| t.saturating_duration_since(now));
        match bus.recv(wait)? {
            Some(r) => {
                c.handle_frame(r.at, &r.frame);
            }
            None => c.handle_timeout(bus.now()),
        }
    }
}
