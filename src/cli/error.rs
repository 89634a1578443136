//! The CLI's error: what went wrong, and whether it was the user's input (exit 2: arguments,
//! configuration, input files, a named CAN interface that cannot be opened) or the world at
//! run time (exit 1: bus errors once open, drive faults, failed writes of the run folder or
//! its log). The policy is the module doc of [`crate::cli`].

use std::fmt;

/// A command's failure.
#[derive(Debug)]
pub struct CliError {
    kind: Kind,
    message: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    BadInput,
    Failure,
}

impl CliError {
    /// Bad arguments, configuration or input files, or a named CAN interface that cannot be
    /// opened: exit status 2.
    pub fn bad_input(message: impl Into<String>) -> CliError {
        CliError {
            kind: Kind::BadInput,
            message: message.into(),
        }
    }

    /// A failure while running (bus errors once open, drive faults, failed writes of the run
    /// folder or its log): exit status 1.
    pub fn failure(message: impl Into<String>) -> CliError {
        CliError {
            kind: Kind::Failure,
            message: message.into(),
        }
    }

    pub fn exit_status(&self) -> u8 {
        match self.kind {
            Kind::BadInput => 2,
            Kind::Failure => 1,
        }
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl From<hilgate_config::ConfigError> for CliError {
    fn from(e: hilgate_config::ConfigError) -> CliError {
        // A missing or unreadable file is bad input too: the user named it.
        CliError::bad_input(e.to_string())
    }
}
