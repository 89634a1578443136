//! `hilgate doctor --probe`: the configured nodes found on their bus and their identity
//! (0x1018:01 vendor-ID, :02 product code) against the configuration. Nothing is enabled: the
//! scan listens and reads 0x1000 by SDO, the identity is two SDO uploads; no NMT command, no
//! controlword. The CLI does the bus I/O (`src/cli/doctor_cmd.rs`); this is the verdict.

use crate::commission::NodeSeen;

use super::report::Check;

/// A configured node: who it is meant to be, and on which interface.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExpectedNode {
    /// `drive chain 1`, `vision node`.
    pub role: String,
    pub node_id: u8,
    pub vendor_id: u32,
    pub product_code: u32,
    pub interface: String,
}

/// The configured nodes (drives in `[[canopen.drive]]` order, then the vision node) with the
/// interface of their bus (`ifaces`, in bus order).
#[must_use]
pub fn expected_nodes(config: &hilgate_config::Config, ifaces: &[String]) -> Vec<ExpectedNode> {
    let co = &config.canopen;
    let iface = |bus: Option<&str>| {
        let i = co.bus_index(bus).unwrap_or(0);
        ifaces.get(i).cloned().unwrap_or_default()
    };
    let mut out: Vec<ExpectedNode> = co
        .drive
        .iter()
        .map(|d| ExpectedNode {
            role: format!("drive chain {}", d.chain),
            node_id: d.node_id,
            vendor_id: d.vendor_id,
            product_code: d.product_code,
            interface: iface(d.bus.as_deref()),
        })
        .collect();
    out.push(ExpectedNode {
        role: "vision node".to_string(),
        node_id: co.vision.node_id,
        vendor_id: co.vision.vendor_id,
        product_code: co.vision.product_code,
        interface: iface(co.vision.bus.as_deref()),
    });
    out
}

/// The identity read from a node: (vendor-ID, product code), or why it could not be read.
pub type Identity = Result<(u32, u32), String>;

/// One check per expected node: found on its interface (`seen`: the scan of that interface)
/// and its identity (`identity`, `None` when not read because the node was not found).
#[must_use]
pub fn check(node: &ExpectedNode, seen: &[NodeSeen], identity: Option<&Identity>) -> Check {
    let name = format!("node {} ({})", node.node_id, node.role);
    let found = seen.iter().find(|s| s.node.get() == node.node_id);
    let Some(found) = found else {
        return Check::fail(
            &name,
            format!(
                "not found on {} (no boot-up, heartbeat or SDO answer)",
                node.interface
            ),
            format!(
                "power and wiring of node {}, its node-ID and bit rate; then `hilgate can scan --bus {}`",
                node.node_id, node.interface
            ),
        );
    };
    let how = match (found.seen_by.heartbeat, found.seen_by.sdo) {
        (true, true) => "heartbeat and SDO",
        (true, false) => "heartbeat",
        (false, true) => "SDO",
        (false, false) => "boot-up",
    };
    match identity {
        Some(Ok((vendor, product)))
            if *vendor == node.vendor_id && *product == node.product_code =>
        {
            Check::pass(
                &name,
                format!(
                    "on {} ({how}), vendor 0x{vendor:08X} product 0x{product:08X} as configured",
                    node.interface
                ),
            )
        }
        Some(Ok((vendor, product))) => Check::fail(
            &name,
            format!(
                "identity 0x1018: vendor 0x{vendor:08X} product 0x{product:08X}, configured vendor \
                 0x{:08X} product 0x{:08X}: another device at node-ID {}",
                node.vendor_id, node.product_code, node.node_id
            ),
            "set the node's ID, or vendor_id/product_code in the configuration to this device's",
        ),
        Some(Err(why)) => Check::fail(
            &name,
            format!("on {} ({how}) but 0x1018 unreadable: {why}", node.interface),
            format!(
                "hilgate can sdo read --bus {} {} 1018:01",
                node.interface, node.node_id
            ),
        ),
        None => Check::skip(
            &name,
            format!("on {} ({how}); identity not read", node.interface),
            "",
        ),
    }
}
