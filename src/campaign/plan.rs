//! Which runs a campaign makes: one lockstep run per controller over the Table 1 path,
//! repeated `reps` times, each in its own folder under the campaign folder.

use std::path::PathBuf;

use hilgate_config::{Config, ControllerKind, TrajectoryKind};

use super::CampaignError;
use crate::gateway::Pacing;
use crate::run::{RunPlan, Target};

/// Settling margin skipped at the start of each dwell (s): see docs/campaign.md for why
/// 0.3 s (the true pose is then within 0.01 mm of where it stays for the rest of the dwell).
pub const DEFAULT_SETTLE_S: f64 = 0.3;

/// A resolved campaign request.
#[derive(Debug, Clone)]
pub struct CampaignPlan {
    /// The base configuration; each run takes it with its controller and the Table 1 path.
    pub config: Config,
    /// The controllers, one run each, in the order given.
    pub controllers: Vec<ControllerKind>,
    /// Repetitions of the path in each run (the paper: 20).
    pub reps: u32,
    /// Settling margin at the start of each dwell (s).
    pub settle_s: f64,
    /// The campaign folder.
    pub folder: PathBuf,
    /// Write each run's `run.mcap`.
    pub mcap: bool,
    /// Where the runs go: the in-process simulator (the default: lockstep, concurrently), or
    /// the rig (`hilgate campaign --bus`: one run after the other, the table from the vision
    /// node's TPDOs).
    pub target: Target,
    /// Pacing of the runs on a bus (in-process runs are always lockstep).
    pub pacing: Pacing,
}

/// Parses `bio,smc`: known controllers, each once, at least one.
///
/// # Errors
/// [`CampaignError::Controller`] naming the offending entry.
pub fn parse_controllers(list: &str) -> Result<Vec<ControllerKind>, CampaignError> {
    let mut out: Vec<ControllerKind> = Vec::new();
    for name in list.split(',').map(str::trim) {
        let kind = name
            .parse::<ControllerKind>()
            .map_err(|e| CampaignError::Controller {
                name: name.to_string(),
                reason: e.to_string(),
            })?;
        if out.contains(&kind) {
            return Err(CampaignError::Controller {
                name: name.to_string(),
                reason: "given twice".to_string(),
            });
        }
        out.push(kind);
    }
    Ok(out)
}

impl CampaignPlan {
    /// A checked plan.
    ///
    /// # Errors
    /// [`CampaignError::Reps`], [`CampaignError::Settle`] or [`CampaignError::Controller`].
    pub fn new(
        config: Config,
        controllers: Vec<ControllerKind>,
        reps: u32,
        settle_s: f64,
        folder: PathBuf,
        mcap: bool,
    ) -> Result<Self, CampaignError> {
        if reps == 0 {
            return Err(CampaignError::Reps);
        }
        if !(settle_s.is_finite() && settle_s >= 0.0) {
            return Err(CampaignError::Settle(settle_s));
        }
        if controllers.is_empty() {
            return Err(CampaignError::Controller {
                name: String::new(),
                reason: "give at least one controller".to_string(),
            });
        }
        Ok(Self {
            config,
            controllers,
            reps,
            settle_s,
            folder,
            mcap,
            target: Target::InProcess,
            pacing: Pacing::Lockstep,
        })
    }

    /// The same campaign on the bus(es) `ifaces` (one per `[[canopen.bus]]`, joined by `,`)
    /// with `pacing`: real time against drives, lockstep against `hil-sim --bus`.
    #[must_use]
    pub fn on_bus(mut self, ifaces: String, pacing: Pacing) -> Self {
        self.target = Target::Bus(ifaces);
        self.pacing = pacing;
        self
    }

    /// The configuration of `kind`'s run: the base with that controller and the Table 1
    /// path repeated `reps` times (its dwell stays the configured one).
    #[must_use]
    pub fn controller_config(&self, kind: ControllerKind) -> Config {
        let mut c = self.config.clone();
        c.controller.kind = kind;
        c.trajectory.kind = TrajectoryKind::Table1;
        c.trajectory.table1.repetitions = self.reps;
        c
    }

    /// The run of `kind`, in `<folder>/<controller>`: in-process in lockstep, or on the
    /// plan's bus at its pacing.
    #[must_use]
    pub fn run_plan(&self, kind: ControllerKind) -> RunPlan {
        let pacing = match self.target {
            Target::InProcess => Pacing::Lockstep,
            Target::Bus(_) => self.pacing,
        };
        RunPlan {
            config: self.controller_config(kind),
            target: self.target.clone(),
            pacing,
            duration_s: None,
            steady_after_s: 2.0,
            folder: self.folder.join(kind.name()),
            mcap: self.mcap,
            quiet: true,
            trajectory_name: "table1".to_string(),
            require_rt: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn controllers_parse_in_order_once_each() {
        let c = parse_controllers("smc, bio").unwrap();
        assert_eq!(c, vec![ControllerKind::Smc, ControllerKind::Bio]);
        let e = parse_controllers("bio,fuzzy").unwrap_err();
        assert!(e.to_string().contains("fuzzy"), "{e}");
        let e = parse_controllers("bio,bio").unwrap_err();
        assert!(e.to_string().contains("twice"), "{e}");
        assert!(parse_controllers("").is_err());
    }

    #[test]
    fn each_run_takes_its_controller_and_the_repeated_table1_path() {
        let config = hilgate_config::load_default().unwrap();
        let dwell = config.trajectory.table1.dwell_s;
        let p = CampaignPlan::new(
            config,
            vec![ControllerKind::Bio, ControllerKind::Smc],
            3,
            DEFAULT_SETTLE_S,
            PathBuf::from("c"),
            false,
        )
        .unwrap();
        let r = p.run_plan(ControllerKind::Smc);
        assert_eq!(r.config.controller.kind, ControllerKind::Smc);
        assert_eq!(r.config.trajectory.kind, TrajectoryKind::Table1);
        assert_eq!(r.config.trajectory.table1.repetitions, 3);
        assert_eq!(r.config.trajectory.table1.dwell_s, dwell);
        assert_eq!(r.folder, PathBuf::from("c/smc"));
        assert_eq!(r.pacing, Pacing::Lockstep);
        assert_eq!(r.target, Target::InProcess);
        let b = p.on_bus("can0,can1".to_string(), Pacing::RealTime);
        let r = b.run_plan(ControllerKind::Bio);
        assert_eq!(r.target, Target::Bus("can0,can1".to_string()));
        assert_eq!(r.pacing, Pacing::RealTime);
        assert_eq!(r.folder, PathBuf::from("c/bio"));
    }

    #[test]
    fn zero_repetitions_and_bad_margins_are_refused() {
        let config = hilgate_config::load_default().unwrap();
        let new = |reps, settle| {
            CampaignPlan::new(
                config.clone(),
                vec![ControllerKind::Bio],
                reps,
                settle,
                PathBuf::new(),
                false,
            )
        };
        assert!(matches!(new(0, 0.3), Err(CampaignError::Reps)));
        assert!(matches!(new(1, -0.1), Err(CampaignError::Settle(_))));
        assert!(matches!(new(1, f64::NAN), Err(CampaignError::Settle(_))));
        assert!(new(1, 0.0).is_ok());
    }
}
