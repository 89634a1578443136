//! hilgate: a hardware-in-the-loop gateway for a redundantly actuated 3-DOF parallel
//! mechanism over CANopen (see README.md and docs/).
//!
//! The modules, in layers from the bottom (docs/architecture.md, "Layers"): a module uses
//! only modules of a lower layer, so nothing points back up. `tests/architecture.rs` checks
//! it, and the crate graph under this one.
//!
//! | layer | module | what it is | may use |
//! |---|---|---|---|
//! | 0 | [`trajectory`] | reference paths (circle, Table 1, waypoints), jerk-limited moves, the pre-motion check | no other module |
//! | 0 | [`diag`] | the CLI's `tracing` subscriber (`-v`/`-q`, `RUST_LOG`, `--log-format`) and the layer that puts a run's diagnostics on its log | no other module |
//! | 0 | [`supervisor`] | the non-real-time side: a tokio runtime watching SIGINT/SIGTERM, for the live view and the tools' bus I/O | no other module |
//! | 0 | [`commission`] | `hilgate can ...`: scan, SDO, NMT, dump over any bus | no other module |
//! | 0 | [`scene`] | the 3D scene of the mechanism (`/tf`, `/scene`) derived from a run's records | no other module |
//! | 1 | [`gateway`] | the sans-IO gateway state machine: start-up, the SYNC cycle, the safety stops; the law behind `CycleLaw` | layer 0 |
//! | 1 | [`doctor`] | `hilgate doctor`: the CAN interfaces and the host checked for the gateway, each check with its fix; `--probe` the nodes' identity | layer 0 |
//! | 2 | [`control`] | the per-chain laws, observers, chain-4 torque, `CycleController`; `ControlLaw` (the gateway's `CycleLaw`) and the vision calibration | layers 0-1 |
//! | 2 | [`harness`] | the two shells: `lockstep` (one thread, virtual clock) and `realtime` (a dedicated RT thread) | layers 0-1 |
//! | 3 | [`run`] | `hilgate run`: plan, transports, the MCAP log, the summary | layers 0-2 |
//! | 4 | [`campaign`] | `hilgate campaign`: the Table 1 experiment and the paper's table | layers 0-3 |
//! | 4 | [`report`] | the SVG figures (Figs. 4-12) of a run from its log | layers 0-3 |
//! | 4 | [`live`] | the live view: a run or a file served over the Foxglove WebSocket protocol | layers 0-3 |
//! | 4 | [`bench`] | `hilgate bench logging`: the RT cycle's timing with and without logging | layers 0-3 |
//! | 5 | [`replay`] | `hilgate replay`: a log's inputs through a fresh gateway, bit for bit; `--report`; playback | layers 0-4 |
//! | 5 | [`soak`] | `hilgate soak`: random faults in short lockstep runs, each checked (drives safe, the MCAP accounts for it); resident memory sampled | layers 0-4 |
//! | 6 | [`cli`] | argument parsing, dispatch, the exit-status policy | every module |

pub mod bench;
pub mod campaign;
pub mod cli;
pub mod commission;
pub mod control;
pub mod diag;
pub mod doctor;
pub mod gateway;
pub mod harness;
pub mod live;
pub mod replay;
pub mod report;
pub mod run;
pub mod scene;
pub mod soak;
pub mod supervisor;
pub mod trajectory;
