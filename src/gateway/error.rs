//! Why a gateway could not be built from a configuration: each error names the chain, node or
//! PDO, and what the configuration lacks.

use canopen::nmt::NmtMasterError;
use canopen::pdo::{ConfigError, MappingError, PdoId};
use mechanism::KinematicsError;

/// Why [`Gateway::new`](super::Gateway::new) refused a configuration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SetupError {
    /// The configuration has no drive for a chain.
    #[error("no drive for chain {chain}")]
    NoDrive { chain: u8 },
    /// A node ID outside 1..=127.
    #[error("node ID {node_id} is not a CANopen node ID (1..=127)")]
    NodeId { node_id: u8 },
    /// A PDO's mapping does not compile (too long, an object of unknown size).
    #[error("node {node} PDO {pdo}: {error}")]
    PdoMapping {
        node: u8,
        pdo: u8,
        error: MappingError,
    },
    /// No RPDO of a drive carries both the controlword and its target.
    #[error("chain {chain}: no RPDO maps the controlword and 0x{target:04X} together")]
    NoCommandRpdo { chain: u8, target: u16 },
    /// A PDO's configuration by SDO would be refused (CiA 301 reconfiguration rules).
    #[error("node {node} {pdo:?}: {error}")]
    PdoSetup {
        node: u8,
        pdo: PdoId,
        error: ConfigError,
    },
    /// The NMT master cannot track one more node.
    #[error("node {node}: {error}")]
    Track { node: u8, error: NmtMasterError },
    /// The configured home pose has no motor angles.
    #[error("home pose: {0}")]
    HomePose(KinematicsError),
    /// A drive's EDS (`canopen.drive.eds`) could not be read or parsed.
    #[error("{0}")]
    Eds(#[from] hilgate_config::DriveEdsError),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn setup_errors_name_the_chain_node_and_object() {
        assert_eq!(
            SetupError::NoDrive { chain: 4 }.to_string(),
            "no drive for chain 4"
        );
        assert_eq!(
            SetupError::NodeId { node_id: 0 }.to_string(),
            "node ID 0 is not a CANopen node ID (1..=127)"
        );
        assert_eq!(
            SetupError::NoCommandRpdo {
                chain: 2,
                target: 0x60FF
            }
            .to_string(),
            "chain 2: no RPDO maps the controlword and 0x60FF together"
        );
    }
}
