use hilgate::gateway::GatewayEvent;
use hilgate::harness::lockstep::{self, Observer};
use hilgate::run::{RunPlan, Target};
use canopen::{Duration, Instant};
struct P(u64);
impl Observer for P {
    fn event(&mut self, ev: &GatewayEvent, truth: Option<[f64; 3]>) {
        if let GatewayEvent::Cycle(c) = ev {
            if let Some(k) = c.motion_cycle {
                self.0 += 1;
                if k % 25 == 0 && k < 1200 {
                    let t = truth.unwrap();
                    println!("k {k:4} des [{:8.3} {:8.3}] truth [{:8.3} {:8.3} {:6.3}] meas [{:8.3} {:8.3}] th_d {:?} th {:?} v {:?} tq {:.1} fe {:?}",
                        c.output.desired_pose[0]*1e3, c.output.desired_pose[1]*1e3, t[0]*1e3, t[1]*1e3, t[2].to_degrees(),
                        c.output.measured_pose[0]*1e3, c.output.measured_pose[1]*1e3,
                        c.output.chains.iter().map(|x| (x.theta_d*100.0).round()/100.0).collect::<Vec<_>>(),
                        c.input.drives.iter().map(|x| (x.position_rad*100.0).round()/100.0).collect::<Vec<_>>(),
                        c.input.drives.iter().map(|x| (x.velocity_rad_s*10.0).round()/10.0).collect::<Vec<_>>(),
                        c.output.torque_nm, c.output.following_error_rad.iter().map(|x| (x*1000.0).round()/1000.0).collect::<Vec<_>>());
                }
            }
        }
        if let GatewayEvent::Finished { outcome, .. } = ev { println!("{outcome:?}"); }
    }
}
fn main() {
    let config = hilgate_config::load_default().unwrap();
    let plan = RunPlan { config: config.clone(), target: Target::InProcess, pacing: hilgate::gateway::Pacing::Lockstep, duration_s: None, steady_after_s: 2.0, folder: "/tmp/x".into(), mcap: false, quiet: false, trajectory_name: "circle".into() };
    let mut gw = hilgate::run::gateway(&plan).unwrap();
    let mut sim = hil_sim::sim::Simulator::new(&config, Instant::ZERO).unwrap();
    let r = lockstep::run(&mut gw, &mut sim, Instant::ZERO + Duration::from_secs(100), &mut P(0));
    println!("{r:?}");
}
