//! CAN bus shells for the sans-IO CANopen core: SocketCAN, in-memory, fault injection, candump logs.
