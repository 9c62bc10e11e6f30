//! The paper's experiments on the running system, and what they are measured with.
//!
//! - [`reach`]: a reach run ([`reach::ReachRun`]): a system, launched for the run or the one
//!   running, pursues a list of targets, one [`skillfield_client::ReachRow`] per target.
//! - [`demo`]: `skillfield demo`, end to end ([`demo::DemoOptions`]): babbling through the
//!   simulator, training, random targets, Exp. 1, Exp. 2 with and without its joint-limit
//!   skill, Fig. 4 and Fig. 5, the tables as Markdown.
//! - [`tour`]: `skillfield demo --core`, the model core without processes.
//! - [`margins`]: the joint-limit margins of reached and selected postures against the best
//!   margin any posture reaching the target has (an evaluation on the true kinematics), and
//!   the reach's timing against the minimum-time move.
//! - [`fig5`], [`plot`]: the pictures.
//!
//! Statistics over rows (`quantile`, `mean`) are [`skillfield_client`]'s, defined once.

pub mod demo;
pub mod fig5;
pub mod margins;
pub mod plot;
pub mod reach;
mod recorder;
pub mod tour;

pub use recorder::Recorder;
