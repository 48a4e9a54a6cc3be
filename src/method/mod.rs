//! The method on a rig: one move and its residual (`moves`), the survey of the joint grid
//! (`survey`), the paper's experiment (`experiment`) and refining one move from IMU data
//! (`refine`). Each drives any [`crate::rig::Rig`] and measures from its samples.

pub mod benchmark;
pub mod experiment;
pub mod learn;
pub mod motion;
pub mod moves;
pub mod plan;
pub mod refine;
pub mod rig_loop;
pub mod survey;
pub mod trajectory;
