//! quell: data-driven input shaping for flexible robot arms.
//!
//! The library holds every step of the method so that the TUI and the headless commands share
//! one implementation. Its core builds on its own (`default-features = false`, without the
//! workbench, the commands, rigs or recordings) for a controller that embeds the shaping:
//! [`shaping`] designs and applies input shapers, [`analysis`] turns a window of IMU samples
//! into vibration modes, [`map`] holds the frequency map over joint space that a survey
//! measured, and [`schedule`] designs a move's chain from it.
//!
//! A controller loads the map the workbench saved, designs the chain for the move (its delays
//! read along the path, [`schedule::chain_for`]), and shapes its goal stream sample by sample,
//! one filter per joint:
//!
//! ```
//! use quell::map::FrequencyMap;
//! use quell::schedule::{Policy, Shaping, chain_for};
//! use quell::shaping::{ShaperKind, StreamingShaper};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! # let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/maps/good.toml");
//! let map = FrequencyMap::load(std::path::Path::new(path))?;
//! // The profile's `[shaping]` table (the measured damping, 10° of margin, read along the
//! // path), here with the paper's ZV.
//! let policy = Policy::from_profile(&Shaping::default()).with_kind(Some(ShaperKind::Zv.into()));
//! let (start, target) = ([0.0, 0.0], [45.0, 45.0]); // degrees
//! let chain = chain_for(&map, &start, &target, &policy)?;
//!
//! let rate_hz = 200.0;
//! let mut joints: Vec<StreamingShaper> = target
//!     .iter()
//!     .map(|_| StreamingShaper::new(&chain.shaper, 1.0 / rate_hz))
//!     .collect::<Result<_, _>>()?;
//! joints.iter_mut().for_each(|j| j.reset(0.0));
//! // Each control tick: the raw goal in, the shaped goal out (here a step to the target; a
//! // servo that would saturate on it wants a ramp at its full speed, `method::motion`).
//! let mut goals = Vec::new();
//! for _ in 0..joints[0].latency_samples() + 1 {
//!     let tick: Vec<f64> = joints
//!         .iter_mut()
//!         .zip(target)
//!         .map(|(j, goal)| j.push(goal.to_radians()))
//!         .collect();
//!     goals.push(tick);
//! }
//! // ZV at the map's 2 Hz, ζ 0.02: a little over half the step at once, the rest half a
//! // damped period (0.25 s) later.
//! let first = chain.shaper.impulses()[0].a;
//! assert!(first > 0.5 && first < 0.52);
//! assert!((goals[0][0] - first * 45f64.to_radians()).abs() < 1e-9);
//! assert!((goals.last().unwrap()[0] - 45f64.to_radians()).abs() < 1e-9);
//! assert!((chain.shaper.duration() - 0.25).abs() < 0.01);
//! # Ok(())
//! # }
//! ```
#![cfg_attr(test, allow(clippy::unwrap_used, clippy::indexing_slicing))]

pub mod analysis;
#[cfg(feature = "app")]
pub mod emulate;
pub mod input;
pub mod map;
#[cfg(feature = "app")]
pub mod method;
#[cfg(feature = "app")]
pub mod models;
#[cfg(feature = "app")]
pub mod profile;
#[cfg(feature = "app")]
pub mod recording;
#[cfg(feature = "app")]
pub mod rig;
pub mod schedule;
pub mod shaping;
#[cfg(feature = "app")]
pub mod sys;
pub mod tomlfile;
#[cfg(feature = "app")]
pub mod vocabulary;
#[cfg(feature = "app")]
pub mod workbench;
mod xdg;

/// What the unit tests share (the binary's too).
#[cfg(test)]
pub(crate) mod testing;
