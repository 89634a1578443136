//! The hilgate TOML configuration: schema, defaults, range validation.
