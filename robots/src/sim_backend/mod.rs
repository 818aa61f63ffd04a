//! The simulated backend: robots as kinematic bodies on rapier2d, moved each step by the arc
//! their limited wheel motion drives; rapier's collision pipeline reports contacts with the coast
//! and between robots. A robot whose step would press into an obstacle is held at its last pose
//! and its drive stopped (a bumper stop), so robots never pass through the coast or each other.

mod sensors;

pub use sensors::{MocapConfig, OdometryNoise};

use crate::backend::{BackendError, Health, Odometry, Pose2, PoseSample, RobotBackend, Twist};
use crate::base_ctrl::BaseCtrl;
use crate::profile::RobotProfile;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rapier2d::prelude::*;
use sensors::{Mocap, WheelOdometry};
use serde::{Deserialize, Serialize};
use std::sync::Mutex;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum WorldError {
    #[error("robot id `{0}` is used twice")]
    DuplicateId(String),
    #[error("robot `{robot}`: start pose is not finite ({pose:?})")]
    BadStart { robot: String, pose: Pose2 },
    #[error("world step must be finite and > 0, got {0}")]
    BadStep(f64),
    #[error("robot `{robot}` starts overlapping {other}")]
    StartsInContact { robot: String, other: String },
    #[error("robot `{robot}`: {source}")]
    Profile {
        robot: String,
        #[source]
        source: crate::profile::ProfileError,
    },
    #[error(transparent)]
    Backend(#[from] BackendError),
}

/// World-wide settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimWorldConfig {
    /// Step of base_ctrl and the rigid-body world (s).
    pub dt: f64,
    /// Penetration (m) beyond which a step is refused and the robot stopped.
    pub penetration_tolerance: f64,
    /// Contacts of the same pair closer in time than this (s) count as one collision.
    pub contact_debounce: f64,
}

impl Default for SimWorldConfig {
    fn default() -> Self {
        Self {
            dt: 0.01,
            penetration_tolerance: 0.001,
            contact_debounce: 0.5,
        }
    }
}

/// One robot as the simulator builds it.
#[derive(Debug, Clone, PartialEq)]
pub struct SimRobotConfig {
    pub id: String,
    pub profile: RobotProfile,
    pub start: Pose2,
    pub odometry: OdometryNoise,
    pub mocap: MocapConfig,
}

/// What a robot touched.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", content = "id", rename_all = "snake_case")]
pub enum ContactKind {
    Coast,
    Robot(String),
}

impl std::fmt::Display for ContactKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ContactKind::Coast => write!(f, "the coast"),
            ContactKind::Robot(id) => write!(f, "robot `{id}`"),
        }
    }
}

/// A contact that started, as reported by rapier's collision events.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContactEvent {
    pub t: f64,
    pub robot: String,
    pub other: ContactKind,
    /// Whether this start counts as a new collision (not within the debounce of the last one).
    pub counted: bool,
    /// Speed of the robot just before it was stopped (m/s).
    pub speed: f64,
}

/// Fractions of a step this near its ends are its ends: above the clock's rounding (about 1e-10
/// of a 10 ms step after 10⁴ s; beyond ten times that an end is merely within rounding of the
/// next start, as before) and far below anything physical (1e-9 of a step is picometres).
const END_SNAP: f64 = 1e-9;

/// The motion of a robot during one step: speed and turn rate change linearly from `v0` to `v1`
/// (base_ctrl's acceleration is constant within its step), so pose and velocity are continuous
/// across steps (to the bit: the end is the next start); heading is exact, position second-order
/// in the step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepMotion {
    pub t0: f64,
    pub dt: f64,
    pub start: Pose2,
    pub v0: Twist,
    pub v1: Twist,
    /// sin and cos of the start's heading: every pose within the step starts from them (the bead
    /// asks for some fifty a step).
    start_sin_cos: (f64, f64),
}

impl StepMotion {
    /// The step from `start` at `t0`, its twist going linearly from `v0` to `v1` over `dt`.
    pub fn new(t0: f64, dt: f64, start: Pose2, v0: Twist, v1: Twist) -> Self {
        Self {
            t0,
            dt,
            start,
            v0,
            v1,
            start_sin_cos: start.theta.sin_cos(),
        }
    }
    fn at_rest(t0: f64, dt: f64, start: Pose2) -> Self {
        Self::new(t0, dt, start, Twist::default(), Twist::default())
    }
    fn fraction(&self, t: f64) -> f64 {
        if self.dt > 0.0 {
            let u = ((t - self.t0) / self.dt).clamp(0.0, 1.0);
            // The step's ends exactly, whichever way the clock rounded t (a step of the world's
            // clock is not t0 + dt to the bit): the pose at the end is then the next step's
            // start to the bit, and a neighbour's board placed there is recognised as the same.
            if u >= 1.0 - END_SNAP {
                1.0
            } else if u <= END_SNAP {
                0.0
            } else {
                u
            }
        } else {
            1.0
        }
    }
    /// Pose at time `t` within the step (clamped to it).
    pub fn pose_at(&self, t: f64) -> Pose2 {
        let u = self.fraction(t);
        // The mean twist over [t0, t] of a linearly changing twist.
        let mean = Twist {
            v: self.v0.v + 0.5 * u * (self.v1.v - self.v0.v),
            w: self.v0.w + 0.5 * u * (self.v1.w - self.v0.w),
        };
        self.start
            .advanced_from(self.start_sin_cos, mean, u * self.dt)
    }
    /// Body velocity at time `t` within the step.
    pub fn velocity_at(&self, t: f64) -> Twist {
        let u = self.fraction(t);
        Twist {
            v: self.v0.v + u * (self.v1.v - self.v0.v),
            w: self.v0.w + u * (self.v1.w - self.v0.w),
        }
    }
    /// Body acceleration during the step (constant).
    pub fn acceleration(&self) -> Twist {
        if self.dt > 0.0 {
            Twist {
                v: (self.v1.v - self.v0.v) / self.dt,
                w: (self.v1.w - self.v0.w) / self.dt,
            }
        } else {
            Twist::default()
        }
    }
    fn end(&self) -> Pose2 {
        self.pose_at(self.t0 + self.dt)
    }
}

struct SimRobot {
    cfg: SimRobotConfig,
    base: BaseCtrl,
    body: RigidBodyHandle,
    collider: ColliderHandle,
    pose: Pose2,
    /// Body velocity at the end of the last step (zero if the step was refused).
    vel: Twist,
    /// The last step's motion.
    motion: StepMotion,
    blocked: bool,
    /// Speed of the refused step, if the last step was refused (m/s).
    hit_speed: f64,
    contacts: u32,
    odometry: WheelOdometry,
    mocap: Mocap,
}

/// Collision events gathered during one rapier step.
#[derive(Default)]
struct EventSink(Mutex<Vec<CollisionEvent>>);

impl EventHandler for EventSink {
    fn handle_collision_event(
        &self,
        _bodies: &RigidBodySet,
        _colliders: &ColliderSet,
        event: CollisionEvent,
        _contact_pair: Option<&ContactPair>,
    ) {
        if let Ok(mut v) = self.0.lock() {
            v.push(event);
        }
    }

    fn handle_contact_force_event(
        &self,
        _dt: Real,
        _bodies: &RigidBodySet,
        _colliders: &ColliderSet,
        _contact_pair: &ContactPair,
        _total_force_magnitude: Real,
    ) {
    }

    fn handle_soft_body_tear_event(&self, _bodies: &SoftBodySet, _event: &SoftBodyTearEvent) {}
}

/// Collider user data: 0 for the coast, robot index + 1 for robots.
const COAST: u128 = 0;

pub struct SimWorld {
    cfg: SimWorldConfig,
    physics: PhysicsWorld,
    robots: Vec<SimRobot>,
    t: f64,
    steps: u64,
    /// Last time each (robot, other) pair started a contact: other is 0 for coast, j+1 for robot j.
    last_contact: Vec<Vec<f64>>,
    events: Vec<ContactEvent>,
}

fn rapier_pose(p: Pose2) -> Pose {
    Pose::new(Vector::new(p.x as Real, p.y as Real), p.theta as Real)
}

fn kinematic_collisions() -> ActiveCollisionTypes {
    ActiveCollisionTypes::default()
        | ActiveCollisionTypes::KINEMATIC_FIXED
        | ActiveCollisionTypes::KINEMATIC_KINEMATIC
}

impl SimWorld {
    /// A world with static box obstacles (centre x, y and half extents, m) and the given robots.
    /// `seed` drives every noise source; each robot's streams are derived from it and its index.
    pub fn new(
        cfg: SimWorldConfig,
        obstacles: &[([f64; 2], [f64; 2])],
        robots: Vec<SimRobotConfig>,
        seed: u64,
    ) -> Result<Self, WorldError> {
        if !(cfg.dt.is_finite() && cfg.dt > 0.0) {
            return Err(WorldError::BadStep(cfg.dt));
        }
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::ZERO;
        for (c, h) in obstacles {
            let col = ColliderBuilder::cuboid(h[0] as Real, h[1] as Real)
                .translation(Vector::new(c[0] as Real, c[1] as Real))
                .active_collision_types(kinematic_collisions())
                .user_data(COAST);
            physics.colliders.insert(col);
        }
        let mut sim = Vec::with_capacity(robots.len());
        for (i, rc) in robots.into_iter().enumerate() {
            if sim.iter().any(|r: &SimRobot| r.cfg.id == rc.id) {
                return Err(WorldError::DuplicateId(rc.id));
            }
            let s = rc.start;
            if !(s.x.is_finite() && s.y.is_finite() && s.theta.is_finite()) {
                return Err(WorldError::BadStart {
                    robot: rc.id,
                    pose: s,
                });
            }
            rc.profile
                .validate()
                .map_err(|source| WorldError::Profile {
                    robot: rc.id.clone(),
                    source,
                })?;
            let body = physics
                .bodies
                .insert(RigidBodyBuilder::kinematic_position_based().pose(rapier_pose(s)));
            let col = ColliderBuilder::ball(rc.profile.footprint_radius as Real)
                .active_collision_types(kinematic_collisions())
                .active_events(ActiveEvents::COLLISION_EVENTS)
                .user_data(i as u128 + 1);
            let collider = physics
                .colliders
                .insert_with_parent(col, body, &mut physics.bodies);
            let stream = |k: u64| ChaCha8Rng::seed_from_u64(seed ^ ((i as u64 + 1) << 32) ^ k);
            sim.push(SimRobot {
                base: BaseCtrl::new(&rc.profile),
                body,
                collider,
                pose: s,
                vel: Twist::default(),
                motion: StepMotion::at_rest(0.0, cfg.dt, s),
                blocked: false,
                hit_speed: 0.0,
                contacts: 0,
                odometry: WheelOdometry::new(s, rc.odometry, stream(1)),
                mocap: Mocap::new(rc.mocap, stream(2)),
                cfg: rc,
            });
        }
        let n = sim.len();
        let mut world = Self {
            cfg,
            physics,
            robots: sim,
            t: 0.0,
            steps: 0,
            last_contact: vec![vec![f64::NEG_INFINITY; n + 1]; n],
            events: Vec::new(),
        };
        world.detect();
        for i in 0..n {
            if let Some(other) = world.penetration(i) {
                return Err(WorldError::StartsInContact {
                    robot: world.robots[i].cfg.id.clone(),
                    other: world.describe(other).to_string(),
                });
            }
        }
        world.events.clear();
        // The first mocap sample is at t = 0.
        for r in &mut world.robots {
            r.mocap.sample_step(0.0, 0.0, &r.motion);
        }
        Ok(world)
    }

    pub fn config(&self) -> &SimWorldConfig {
        &self.cfg
    }
    pub fn time(&self) -> f64 {
        self.t
    }
    pub fn dt(&self) -> f64 {
        self.cfg.dt
    }
    pub fn robot_count(&self) -> usize {
        self.robots.len()
    }
    pub fn robot_index(&self, id: &str) -> Option<usize> {
        self.robots.iter().position(|r| r.cfg.id == id)
    }
    pub fn robot_id(&self, i: usize) -> &str {
        &self.robots[i].cfg.id
    }
    pub fn profile(&self, i: usize) -> &RobotProfile {
        &self.robots[i].cfg.profile
    }
    /// Ground-truth pose after the last step.
    pub fn true_pose(&self, i: usize) -> Pose2 {
        self.robots[i].pose
    }
    /// The motion of robot `i` during the last step: ground-truth pose and velocity at any
    /// time inside it, continuous across steps; what other models (the bead) sample.
    pub fn last_motion(&self, i: usize) -> &StepMotion {
        &self.robots[i].motion
    }
    /// Body velocity at the end of the last step.
    pub fn true_velocity(&self, i: usize) -> Twist {
        self.robots[i].vel
    }
    pub fn base_ctrl(&self, i: usize) -> &BaseCtrl {
        &self.robots[i].base
    }
    pub fn contacts(&self, i: usize) -> u32 {
        self.robots[i].contacts
    }
    /// Contact events since the last call.
    pub fn drain_events(&mut self) -> Vec<ContactEvent> {
        std::mem::take(&mut self.events)
    }

    /// What robot `i` reports of itself: the latest tracker pose, its odometry and health.
    pub fn sensed(&self, i: usize) -> (Option<PoseSample>, Odometry, Health) {
        let r = &self.robots[i];
        let health = Health {
            blocked: r.blocked,
            pose_age: r.mocap.latest.map_or(f64::INFINITY, |s| self.t - s.t),
            contacts: r.contacts,
        };
        (r.mocap.latest, r.odometry.odom, health)
    }

    /// A handle through which a controller drives robot `i` (the [`RobotBackend`] trait).
    pub fn robot(&mut self, i: usize) -> SimRobotHandle<'_> {
        SimRobotHandle {
            world: self,
            index: i,
        }
    }

    fn describe(&self, other: u128) -> ContactKind {
        match other {
            COAST => ContactKind::Coast,
            j => ContactKind::Robot(self.robots[(j - 1) as usize].cfg.id.clone()),
        }
    }

    fn detect(&mut self) -> Vec<CollisionEvent> {
        let sink = EventSink::default();
        self.physics.detect_collisions(&(), &sink);
        sink.0.into_inner().unwrap_or_default()
    }

    /// The user data of something robot `i` presses into deeper than the tolerance.
    fn penetration(&self, i: usize) -> Option<u128> {
        let r = &self.robots[i];
        let tol = -(self.cfg.penetration_tolerance as Real);
        self.physics
            .narrow_phase
            .contact_pairs_with(r.collider)
            .find_map(|pair| {
                let (_, deepest) = pair.find_deepest_contact()?;
                if deepest.dist >= tol {
                    return None;
                }
                let other = if pair.collider1 == r.collider {
                    pair.collider2
                } else {
                    pair.collider1
                };
                self.physics.colliders.get(other).map(|c| c.user_data)
            })
    }

    /// Puts robot `i` at `pose` (a shadow twin re-anchored on the tracker), keeping its drive's
    /// speeds: the next step goes on from there.
    pub fn reanchor(&mut self, i: usize, pose: Pose2) {
        let t = self.t;
        let dt = self.cfg.dt;
        let r = &mut self.robots[i];
        r.pose = pose;
        r.motion = StepMotion::at_rest(t - dt, dt, pose);
        if let Some(b) = self.physics.bodies.get_mut(r.body) {
            b.set_position(rapier_pose(pose), true);
        }
    }

    /// Advances the world by one step of `dt`: base_ctrl, motion, contacts, odometry, mocap.
    pub fn step(&mut self) {
        let dt = self.cfg.dt;
        let t0 = self.t;
        let t1 = (self.steps + 1) as f64 * dt;
        let starts: Vec<Pose2> = self.robots.iter().map(|r| r.pose).collect();
        for r in &mut self.robots {
            let v0 = r.vel;
            r.vel = r.base.update(dt);
            r.motion = StepMotion::new(t0, dt, r.pose, v0, r.vel);
            let next = r.motion.end();
            if let Some(b) = self.physics.bodies.get_mut(r.body) {
                b.set_position(rapier_pose(next), true);
            }
            r.pose = next;
        }
        let events = self.detect();
        // Refuse the step of every robot that pressed into something, then re-check: holding
        // one robot back can never create a new overlap for the others.
        let blocked: Vec<Option<u128>> = (0..self.robots.len())
            .map(|i| self.penetration(i))
            .collect();
        for (i, hit) in blocked.iter().enumerate() {
            let r = &mut self.robots[i];
            r.blocked = hit.is_some();
            r.hit_speed = if hit.is_some() { r.vel.v.abs() } else { 0.0 };
            if hit.is_some() {
                r.pose = starts[i];
                r.vel = Twist::default();
                r.motion = StepMotion::at_rest(t0, dt, starts[i]);
                r.base.halt();
                if let Some(b) = self.physics.bodies.get_mut(r.body) {
                    b.set_position(rapier_pose(starts[i]), true);
                }
            }
        }
        if blocked.iter().any(Option::is_some) {
            self.detect();
        }
        self.record_contacts(&events, t1);
        self.t = t1;
        self.steps += 1;
        for r in self.robots.iter_mut() {
            r.odometry.update(
                t1,
                r.motion.velocity_at(t0 + 0.5 * dt),
                dt,
                r.cfg.profile.wheel_separation,
            );
            r.mocap.sample_step(t0, t1, &r.motion);
        }
    }

    fn record_contacts(&mut self, events: &[CollisionEvent], t: f64) {
        for ev in events {
            let CollisionEvent::Started(a, b, _) = *ev else {
                continue;
            };
            let ud = |h| {
                self.physics
                    .colliders
                    .get(h)
                    .map(|c: &Collider| c.user_data)
            };
            let (Some(ua), Some(ub)) = (ud(a), ud(b)) else {
                continue;
            };
            // One event per robot involved; the coast never starts one.
            for (me, other) in [(ua, ub), (ub, ua)] {
                if me == COAST {
                    continue;
                }
                let i = (me - 1) as usize;
                let slot = &mut self.last_contact[i][other as usize];
                let counted = t - *slot > self.cfg.contact_debounce;
                *slot = t;
                let r = &mut self.robots[i];
                if counted {
                    r.contacts += 1;
                }
                let speed = if r.blocked {
                    r.hit_speed
                } else {
                    r.vel.v.abs()
                };
                self.events.push(ContactEvent {
                    t,
                    robot: r.cfg.id.clone(),
                    other: self.describe(other),
                    counted,
                    speed,
                });
            }
        }
    }
}

/// One robot of a [`SimWorld`] seen through the [`RobotBackend`] trait.
pub struct SimRobotHandle<'a> {
    world: &'a mut SimWorld,
    index: usize,
}

impl RobotBackend for SimRobotHandle<'_> {
    fn id(&self) -> &str {
        &self.world.robots[self.index].cfg.id
    }
    fn now(&self) -> f64 {
        self.world.t
    }
    fn send_cmd(&mut self, cmd: Twist) -> Result<(), BackendError> {
        let r = &mut self.world.robots[self.index];
        r.base.set_command(cmd.checked(&r.cfg.id)?);
        Ok(())
    }
    fn tracked_pose(&self) -> Option<PoseSample> {
        self.world.sensed(self.index).0
    }
    fn odometry(&self) -> Odometry {
        self.world.sensed(self.index).1
    }
    fn health(&self) -> Health {
        self.world.sensed(self.index).2
    }
}
