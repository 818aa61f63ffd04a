//! Acoustics of an ultrasonic phased array and a levitated bead. Knows nothing of robots or maps.
//!
//! - [`board`]: boards as data (presets AcoustoBots 8×8, OpenMPD 16×16), board files.
//! - [`medium`]: every physical constant, with defaults and sources.
//! - [`field`]: the piston field, its analytic gradient and Hessian.
//! - [`gorkov`]: Gor'kov potential, radiation force, stiffness; EPS bead presets.
//! - [`gspat`]: GS-PAT and its one-point solution in closed form; [`gspat_f32`]: GS-PAT in f32 with SIMD chosen at
//!   run time; [`signature`]: twin, vortex, none.
//! - [`frame`]: quantisation and the board's wire frame.
//! - [`trap`]: the trap planner (focus for a height, what can be held).
//! - [`force_cache`]: the lazily filled, interpolated force lattice (the bead's fast path).
//! - [`board_frame`]: where one board sits in another's frame (neighbours' fields taken in their
//!   own frames and turned).
//! - [`bead`]: the bead's dynamics in the world frame, with drop detection.
//! - [`controller`]: the acoustic controller (height command → phases).

pub mod bead;
pub mod board;
pub mod board_frame;
pub mod controller;
pub mod directivity;
pub mod error;
mod expansion;
pub mod field;
mod field_lanes;
pub mod force_cache;
pub mod frame;
pub mod gorkov;
pub mod gspat;
pub mod gspat_f32;
pub mod isa;
pub mod link;
pub mod medium;
mod real;
pub mod sensor;
pub mod signature;
pub mod trap;
pub mod trap_split;
pub mod udp_link;

pub use bead::{
    ArrayMotion, BeadConfig, BeadSim, BeadState, DropCause, Dropped, ForceEval, Integrator,
    NeighbourBoard, NeighbourSpan, PoseState, StaticArray,
    DISTANT_MOVING_NEIGHBOUR_RECENTRE_WAVELENGTHS, DISTANT_NEIGHBOUR_M,
    FAR_MOVING_NEIGHBOUR_RECENTRE_WAVELENGTHS, FAR_NEIGHBOUR_M, FAR_NEIGHBOUR_RECENTRE_WAVELENGTHS,
    MOVING_NEIGHBOUR_BANDS, MOVING_NEIGHBOUR_RECENTRE_WAVELENGTHS, NEIGHBOUR_RECENTRE_WAVELENGTHS,
};
pub use board::{Board, FrameFormat, Transducer};
pub use board_frame::BoardFrame;
pub use controller::{AcousticController, ControllerConfig, ControllerPlan, PhaseUpdate};
pub use error::{AcousticsError, Result};
pub use field::{unit_phasor, Activation, ArrayField, FieldDerivs, C64};
pub use force_cache::{ForceCache, ForceCacheConfig, ForceCacheStats};
pub use frame::{dequantise, off_frame, quantise, wire_frame, QuantiseOptions, Quantised};
pub use gorkov::{Gorkov, Particle};
pub use gspat::{AmplitudeMode, GsPat, GsPatOptions};
pub use gspat_f32::GsPatF32;
pub use isa::Isa;
pub use link::{BoardLink, LinkError, NullLink, Recorded, RecordingLink};
pub use medium::{Acoustic, Medium, TransducerModel};
pub use sensor::HeightSensor;
pub use signature::Signature;
pub use trap::{HeightReport, Trap, TrapModel};
pub use trap_split::LinearTrap;
pub use udp_link::UdpLink;
