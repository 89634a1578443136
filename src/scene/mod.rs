//! The 3D scene of the mechanism for Foxglove (docs/live.md): `foxglove.FrameTransforms` on
//! `/tf` and `foxglove.SceneUpdate` on `/scene`, JSON, derived from a run's records.
//!
//! Static geometry lives in frames that move by transforms: every moving part (the four
//! sliders, the three legs, the platform at the measured and at the desired pose) is a frame
//! under `base`, and its shape is an entity drawn once in its own frame. Each scene tick
//! sends one `/tf` message with every moving frame, and one `/scene` message with the
//! internal-force arrow (chain 4's force `f4`, docs/control.md section 7, drawn on slider 4);
//! the static entities go out again every [`STATIC_PERIOD_US`], so a client that connects
//! late, or a file opened in the middle, draws the whole mechanism within a second.
//!
//! Frames (paper section 2.1, eq. 1-5, the base frame `O-XYZ`, metres): slider `i` at its
//! joint `B_i` (`B1 = (0, -R, z1)`, `B2 = (0, R, z2)`, `B3 = (-R3, y, z3)`); slider 4 on its
//! horizontal screw at `y = -z4` (eq. 8); leg `i` at `B_i` with its `+x` axis towards the
//! platform joint `P_i` (eq. 3-5); the platform at `(0, y, z)` turned by `beta` about `+Y`,
//! so that `P3' = (-r3, 0, 0)` lands on `(-r3 cos(beta), y, z + r3 sin(beta))`. The sliders
//! sit where the inverse kinematics (eq. 7-8) puts them for the measured pose, so the legs
//! always close on the drawn platform.
//!
//! A tick is taken on the first pose record at least [`SCENE_PERIOD_US`] after the last
//! tick (decimation to 50 Hz whatever the cycle), stamped with that record's time.

use mechanism::nalgebra::Vector3;
use mechanism::{Geometry, Pose};
use runlog::{ChainRecord, PoseRecord, PoseSource, Record, Tap};
use serde_json::{Value, json};

/// Time between two scene ticks (us): 50 Hz.
pub const SCENE_PERIOD_US: u64 = 20_000;
/// Time between two sends of the static entities (us).
pub const STATIC_PERIOD_US: u64 = 1_000_000;

/// The fixed frame every other frame hangs from.
pub const BASE_FRAME: &str = "base";

/// Arrow length per newton of internal force (m/N), and its bounds (m).
const ARROW_M_PER_N: f64 = 0.002;
const ARROW_MIN_M: f64 = 0.01;
const ARROW_MAX_M: f64 = 0.15;
/// The force at which the arrow turns fully red (N): about the largest `f4` of the
/// distribution on the prototype (docs/control.md, 38.9 N).
const FORCE_FULL_SCALE_N: f64 = 40.0;

/// Slider 4's screw: along `Y`, this far in front of the `Y-Z` plane (m), at the height of
/// the platform's home pose.
const SCREW4_X_M: f64 = 0.15;
/// Travel drawn for each screw (m).
const SCREW_LENGTH_M: f64 = 0.4;

/// Builds the scene's messages from records; see the module doc.
#[derive(Debug, Clone)]
pub struct Scene {
    geometry: Geometry,
    measured: Option<Pose>,
    desired: Option<Pose>,
    force_n: f64,
    next_tick_us: u64,
    next_static_us: u64,
}

/// `time` in foxglove's JSON form.
fn stamp(t_us: u64) -> Value {
    json!({ "sec": t_us / 1_000_000, "nsec": (t_us % 1_000_000) * 1000 })
}

fn vec3(v: [f64; 3]) -> Value {
    json!({ "x": v[0], "y": v[1], "z": v[2] })
}

fn quat(q: [f64; 4]) -> Value {
    json!({ "x": q[0], "y": q[1], "z": q[2], "w": q[3] })
}

const IDENTITY: [f64; 4] = [0.0, 0.0, 0.0, 1.0];

fn rgba(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({ "r": r, "g": g, "b": b, "a": a })
}

fn pose_at(p: [f64; 3], q: [f64; 4]) -> Value {
    json!({ "position": vec3(p), "orientation": quat(q) })
}

/// The quaternion (x, y, z, w) that turns `+x` onto the unit vector `d` (`d != -x`).
fn x_onto(d: Vector3<f64>) -> [f64; 4] {
    let (w, y, z) = (1.0 + d.x, -d.z, d.y);
    let n = (w * w + y * y + z * z).sqrt();
    if n > 1e-12 {
        [0.0, y / n, z / n, w / n]
    } else {
        [0.0, 0.0, 1.0, 0.0]
    }
}

/// Rotation by `angle` (rad) about `+Y`.
fn about_y(angle: f64) -> [f64; 4] {
    let (s, c) = (angle / 2.0).sin_cos();
    [0.0, s, 0.0, c]
}

/// Rotation by `angle` (rad) about `+Z`.
fn about_z(angle: f64) -> [f64; 4] {
    let (s, c) = (angle / 2.0).sin_cos();
    [0.0, 0.0, s, c]
}

fn transform(t_us: u64, child: &str, p: [f64; 3], q: [f64; 4]) -> Value {
    json!({
        "timestamp": stamp(t_us),
        "parent_frame_id": BASE_FRAME,
        "child_frame_id": child,
        "translation": vec3(p),
        "rotation": quat(q),
    })
}

/// One scene entity in `frame` with the given primitives (the other lists empty).
fn entity(t_us: u64, frame: &str, id: &str, primitives: Value) -> Value {
    let mut e = json!({
        "timestamp": stamp(t_us),
        "frame_id": frame,
        "id": id,
        "lifetime": { "sec": 0, "nsec": 0 },
        "frame_locked": true,
        "metadata": [],
        "arrows": [], "cubes": [], "spheres": [], "cylinders": [],
        "lines": [], "triangles": [], "texts": [], "models": [],
    });
    if let (Some(e), Some(p)) = (e.as_object_mut(), primitives.as_object()) {
        for (k, v) in p {
            e.insert(k.clone(), v.clone());
        }
    }
    e
}

fn cube(p: [f64; 3], size: [f64; 3], color: Value) -> Value {
    json!({ "pose": pose_at(p, IDENTITY), "size": vec3(size), "color": color })
}

fn cylinder(p: [f64; 3], q: [f64; 4], size: [f64; 3], color: Value) -> Value {
    json!({
        "pose": pose_at(p, q), "size": vec3(size),
        "bottom_scale": 1.0, "top_scale": 1.0, "color": color,
    })
}

fn line(points: &[[f64; 3]], thickness: f64, color: Value) -> Value {
    json!({
        "type": 0,
        "pose": pose_at([0.0; 3], IDENTITY),
        "thickness": thickness,
        "scale_invariant": false,
        "points": points.iter().map(|p| vec3(*p)).collect::<Vec<_>>(),
        "color": color,
        "colors": [],
        "indices": [],
    })
}

impl Scene {
    /// A scene of the mechanism `geometry` (the configuration's, `geometry_si`).
    pub fn new(geometry: Geometry) -> Scene {
        Scene {
            geometry,
            measured: None,
            desired: None,
            force_n: 0.0,
            next_tick_us: 0,
            next_static_us: 0,
        }
    }

    /// Takes one record; on a scene tick returns the `/tf` and `/scene` messages (JSON).
    pub fn record(&mut self, record: &Record) -> Option<(Vec<u8>, Vec<u8>)> {
        match record {
            Record::Pose(p) => self.pose(p),
            Record::Chain(c) => {
                self.chain(c);
                None
            }
            _ => None,
        }
    }

    fn chain(&mut self, c: &ChainRecord) {
        if c.chain == 4 && c.force_n.is_finite() {
            self.force_n = c.force_n;
        }
    }

    fn pose(&mut self, p: &PoseRecord) -> Option<(Vec<u8>, Vec<u8>)> {
        let pose = Pose::from_mm_deg(p.y_mm, p.z_mm, p.beta_deg);
        if pose.is_finite() {
            match p.which {
                PoseSource::Measured => self.measured = Some(pose),
                PoseSource::Desired => self.desired = Some(pose),
                PoseSource::Actual => {}
            }
        }
        if p.t_us < self.next_tick_us || (self.measured.is_none() && self.desired.is_none()) {
            return None;
        }
        self.next_tick_us = p.t_us.saturating_add(SCENE_PERIOD_US);
        let with_static = p.t_us >= self.next_static_us;
        if with_static {
            self.next_static_us = p.t_us.saturating_add(STATIC_PERIOD_US);
        }
        let tf = serde_json::to_vec(&self.transforms(p.t_us)).ok()?;
        let scene = serde_json::to_vec(&self.update(p.t_us, with_static)).ok()?;
        Some((tf, scene))
    }

    /// `/tf` at `t_us`: every moving frame whose pose is known.
    fn transforms(&self, t_us: u64) -> Value {
        let g = &self.geometry;
        let mut list = Vec::new();
        if let Some(d) = &self.desired {
            list.push(transform(
                t_us,
                "platform_desired",
                [0.0, d.y, d.z],
                about_y(d.beta),
            ));
        }
        if let Some(m) = &self.measured {
            list.push(transform(
                t_us,
                "platform",
                [0.0, m.y, m.z],
                about_y(m.beta),
            ));
            if let Ok(sliders) = g.inverse_kinematics(m) {
                let b = [
                    Vector3::new(0.0, -g.big_r, sliders[0]),
                    Vector3::new(0.0, g.big_r, sliders[1]),
                    Vector3::new(-g.big_r3, m.y, sliders[2]),
                ];
                let (s, c) = m.beta.sin_cos();
                let p = [
                    Vector3::new(0.0, m.y - g.r, m.z),
                    Vector3::new(0.0, m.y + g.r, m.z),
                    Vector3::new(-g.r3 * c, m.y, m.z + g.r3 * s),
                ];
                for i in 0..3 {
                    let at = [b[i].x, b[i].y, b[i].z];
                    list.push(transform(t_us, SLIDERS[i], at, IDENTITY));
                    let dir = (p[i] - b[i]).normalize();
                    list.push(transform(t_us, LEGS[i], at, x_onto(dir)));
                }
                list.push(transform(
                    t_us,
                    SLIDERS[3],
                    [SCREW4_X_M, -sliders[3], 0.0],
                    IDENTITY,
                ));
            }
        }
        json!({ "transforms": list })
    }

    /// `/scene` at `t_us`: the force arrow, and the static entities when `with_static`.
    fn update(&self, t_us: u64, with_static: bool) -> Value {
        let mut entities = Vec::new();
        if with_static {
            entities = self.static_entities(t_us);
        }
        // f4 > 0 pushes slider 4 along +z4, which is -Y (z4 = -y, eq. 8).
        let f = self.force_n;
        let length = (f.abs() * ARROW_M_PER_N).clamp(ARROW_MIN_M, ARROW_MAX_M);
        let heading = if f >= 0.0 {
            about_z(-std::f64::consts::FRAC_PI_2)
        } else {
            about_z(std::f64::consts::FRAC_PI_2)
        };
        let k = (f.abs() / FORCE_FULL_SCALE_N).min(1.0);
        let arrow = json!({
            "pose": pose_at([0.0, 0.0, 0.04], heading),
            "shaft_length": length * 0.75,
            "shaft_diameter": 0.008,
            "head_length": length * 0.25,
            "head_diameter": 0.02,
            "color": rgba(k, 1.0 - k, 0.1, 1.0),
        });
        let mut e = entity(
            t_us,
            SLIDERS[3],
            "internal_force",
            json!({ "arrows": [arrow] }),
        );
        if let Some(m) = e.get_mut("metadata") {
            *m = json!([{ "key": "f4_n", "value": format!("{f:.3}") }]);
        }
        entities.push(e);
        json!({ "deletions": [], "entities": entities })
    }

    fn static_entities(&self, t_us: u64) -> Vec<Value> {
        let g = &self.geometry;
        let grey = || rgba(0.55, 0.57, 0.6, 1.0);
        let steel = || rgba(0.75, 0.75, 0.78, 1.0);
        let slider = || rgba(0.2, 0.45, 0.85, 1.0);
        let vertical = IDENTITY;
        let along_y = [
            std::f64::consts::FRAC_1_SQRT_2,
            0.0,
            0.0,
            std::f64::consts::FRAC_1_SQRT_2,
        ];
        let home = g.home_sliders().map(|s| s[0]).unwrap_or(0.26);
        let screw_mid = home;
        let mut list = vec![entity(
            t_us,
            BASE_FRAME,
            "base",
            json!({
                "cubes": [cube([-g.big_r3 / 2.0, 0.0, screw_mid + SCREW_LENGTH_M / 2.0 + 0.01],
                    [g.big_r3 + 0.1, 2.0 * g.big_r + 0.1, 0.02], grey())],
                "cylinders": [
                    cylinder([0.0, -g.big_r, screw_mid], vertical, [0.012, 0.012, SCREW_LENGTH_M], steel()),
                    cylinder([0.0, g.big_r, screw_mid], vertical, [0.012, 0.012, SCREW_LENGTH_M], steel()),
                    cylinder([SCREW4_X_M, 0.0, 0.0], along_y, [0.012, 0.012, SCREW_LENGTH_M], steel()),
                ],
            }),
        )];
        // Screw 3 rides on the carriage with y (B3 = (-R3, y, z3)): drawn in slider 3's frame.
        for (i, frame) in SLIDERS.iter().enumerate() {
            let mut prims = json!({
                "cubes": [cube([0.0; 3], [0.05, 0.05, 0.03], slider())],
            });
            if i == 2
                && let Some(p) = prims.as_object_mut()
            {
                p.insert(
                    "lines".into(),
                    json!([line(
                        &[
                            [0.0, 0.0, -SCREW_LENGTH_M / 2.0],
                            [0.0, 0.0, SCREW_LENGTH_M / 2.0]
                        ],
                        0.006,
                        steel()
                    )]),
                );
            }
            if i == 3
                && let Some(p) = prims.as_object_mut()
            {
                // The rod from slider 4 to the carriage.
                p.insert(
                    "lines".into(),
                    json!([line(&[[0.0; 3], [-SCREW4_X_M, 0.0, 0.0]], 0.008, steel())]),
                );
            }
            list.push(entity(t_us, frame, frame, prims));
        }
        for (leg, length) in LEGS.iter().zip([g.l1, g.l2, g.l3]) {
            list.push(entity(
                t_us,
                leg,
                leg,
                json!({ "lines": [line(&[[0.0; 3], [length, 0.0, 0.0]], 0.01, rgba(0.9, 0.6, 0.1, 1.0))] }),
            ));
        }
        let plate = |color: Value| {
            json!({
                "cubes": [cube([-g.r3 / 2.0, 0.0, 0.0], [g.r3 + 0.03, 2.0 * g.r + 0.03, 0.012], color)],
            })
        };
        list.push(entity(
            t_us,
            "platform",
            "platform",
            plate(rgba(0.15, 0.7, 0.3, 1.0)),
        ));
        list.push(entity(
            t_us,
            "platform_desired",
            "platform_desired",
            plate(rgba(0.9, 0.9, 0.9, 0.35)),
        ));
        list
    }
}

/// The frames of sliders 1-4.
pub const SLIDERS: [&str; 4] = ["slider_1", "slider_2", "slider_3", "slider_4"];
/// The frames of legs 1-3.
pub const LEGS: [&str; 3] = ["leg_1", "leg_2", "leg_3"];

/// The run log's tap: derives the scene from the records (written to run.mcap on `/tf` and
/// `/scene`) and hands every message on to `live` (the live view), if any.
pub struct SceneTap {
    scene: Scene,
    live: Option<Box<dyn Tap>>,
}

impl std::fmt::Debug for SceneTap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SceneTap")
            .field("scene", &self.scene)
            .field("live", &self.live.is_some())
            .finish()
    }
}

impl SceneTap {
    /// The scene of `geometry`, and the messages on to `live`.
    pub fn new(geometry: Geometry, live: Option<Box<dyn Tap>>) -> SceneTap {
        SceneTap {
            scene: Scene::new(geometry),
            live,
        }
    }
}

impl Tap for SceneTap {
    fn message(&mut self, topic: usize, log_time_ns: u64, json: &[u8]) {
        if let Some(live) = self.live.as_mut() {
            live.message(topic, log_time_ns, json);
        }
    }

    fn derive(&mut self, record: &Record, out: &mut Vec<(usize, Vec<u8>)>) {
        if let Some((tf, scene)) = self.scene.record(record) {
            out.push((runlog::TF, tf));
            out.push((runlog::SCENE, scene));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(t_us: u64, which: PoseSource, y_mm: f64, z_mm: f64, beta_deg: f64) -> Record {
        Record::Pose(PoseRecord {
            t_us,
            which,
            y_mm,
            z_mm,
            beta_deg,
        })
    }

    #[test]
    fn ticks_are_decimated_to_the_scene_period_and_static_entities_come_each_second() {
        let mut s = Scene::new(Geometry::default_prototype());
        let mut ticks = Vec::new();
        for k in 0..1000u64 {
            let t = k * 2000;
            if let Some((_, scene)) = s.record(&pose(t, PoseSource::Measured, 10.0, 5.0, 2.0)) {
                let v: Value = serde_json::from_slice(&scene).unwrap();
                ticks.push((t, v["entities"].as_array().unwrap().len()));
            }
        }
        // 2 s of a 2 ms cycle at 50 Hz.
        assert_eq!(ticks.len(), 100);
        assert!(ticks.windows(2).all(|w| w[1].0 - w[0].0 == SCENE_PERIOD_US));
        let full: Vec<_> = ticks
            .iter()
            .filter(|(_, n)| *n > 1)
            .map(|(t, _)| *t)
            .collect();
        assert_eq!(full, vec![0, 1_000_000]);
    }

    #[test]
    fn the_legs_point_from_their_slider_to_the_platform_joint_and_have_their_length() {
        let g = Geometry::default_prototype();
        let mut s = Scene::new(g);
        let (tf, _) = s
            .record(&pose(0, PoseSource::Measured, 20.0, -10.0, 5.0))
            .unwrap();
        let v: Value = serde_json::from_slice(&tf).unwrap();
        let find = |name: &str| {
            v["transforms"]
                .as_array()
                .unwrap()
                .iter()
                .find(|t| t["child_frame_id"] == name)
                .unwrap()
                .clone()
        };
        let m = Pose::from_mm_deg(20.0, -10.0, 5.0);
        let (sb, cb) = m.beta.sin_cos();
        let joints = [
            Vector3::new(0.0, m.y - g.r, m.z),
            Vector3::new(0.0, m.y + g.r, m.z),
            Vector3::new(-g.r3 * cb, m.y, m.z + g.r3 * sb),
        ];
        for (i, (leg, length)) in LEGS.iter().zip([g.l1, g.l2, g.l3]).enumerate() {
            let t = find(leg);
            let o = Vector3::new(
                t["translation"]["x"].as_f64().unwrap(),
                t["translation"]["y"].as_f64().unwrap(),
                t["translation"]["z"].as_f64().unwrap(),
            );
            let q = mechanism::nalgebra::UnitQuaternion::from_quaternion(
                mechanism::nalgebra::Quaternion::new(
                    t["rotation"]["w"].as_f64().unwrap(),
                    t["rotation"]["x"].as_f64().unwrap(),
                    t["rotation"]["y"].as_f64().unwrap(),
                    t["rotation"]["z"].as_f64().unwrap(),
                ),
            );
            let end = o + q * Vector3::new(length, 0.0, 0.0);
            assert!(
                (end - joints[i]).norm() < 1e-9,
                "leg {}: {end} vs {}",
                i + 1,
                joints[i]
            );
        }
        // The platform frame carries P3' = (-r3, 0, 0) onto P3 (eq. 5).
        let t = find("platform");
        let q = mechanism::nalgebra::UnitQuaternion::from_quaternion(
            mechanism::nalgebra::Quaternion::new(
                t["rotation"]["w"].as_f64().unwrap(),
                t["rotation"]["x"].as_f64().unwrap(),
                t["rotation"]["y"].as_f64().unwrap(),
                t["rotation"]["z"].as_f64().unwrap(),
            ),
        );
        let p3 = Vector3::new(0.0, m.y, m.z) + q * Vector3::new(-g.r3, 0.0, 0.0);
        assert!((p3 - joints[2]).norm() < 1e-12);
    }

    #[test]
    fn the_force_arrow_follows_chain_4_in_length_direction_and_metadata() {
        let mut s = Scene::new(Geometry::default_prototype());
        let mut c = ChainRecord {
            t_us: 0,
            chain: 4,
            theta_d_rad: 0.0,
            theta_rad: 0.0,
            theta_dot_rad_s: 0.0,
            theta_ddot_rad_s2: 0.0,
            u: 0.0,
            s: 0.0,
            dhat: 0.0,
            switching: 0.0,
            force_n: -30.0,
            target: 0,
            mode: runlog::DriveMode::Cst,
            following_error_rad: 0.0,
            identification: None,
        };
        assert!(s.record(&Record::Chain(c)).is_none());
        let (_, scene) = s
            .record(&pose(0, PoseSource::Desired, 0.0, 0.0, 0.0))
            .unwrap();
        let v: Value = serde_json::from_slice(&scene).unwrap();
        let force = v["entities"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| e["id"] == "internal_force")
            .unwrap();
        assert_eq!(force["metadata"][0]["value"], "-30.000");
        let a = &force["arrows"][0];
        let len = a["shaft_length"].as_f64().unwrap() + a["head_length"].as_f64().unwrap();
        assert!((len - 0.06).abs() < 1e-12);
        c.force_n = 10.0;
        s.record(&Record::Chain(c));
        let (_, scene) = s
            .record(&pose(SCENE_PERIOD_US, PoseSource::Desired, 0.0, 0.0, 0.0))
            .unwrap();
        let v: Value = serde_json::from_slice(&scene).unwrap();
        assert_eq!(v["entities"].as_array().unwrap().len(), 1);
        assert_eq!(v["entities"][0]["metadata"][0]["value"], "10.000");
    }
}
