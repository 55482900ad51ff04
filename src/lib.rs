//! spacepack: dynamic packing, hydration and stereology of cement pastes near an interface — the
//! Interfacial Transition Zone (ITZ) of concrete — after the SPACE system of Stroeven, Stroeven & Sluys
//! (the seed paper, "Reconstructions by SPACE of the Interfacial Transition Zone").
//!
//! Units throughout: lengths in µm, times in hours, densities in g/cm³.
//!
//! Layers, bottom up: [`error`] and [`io`] (typed errors, crash-safe files); [`psd`] (size
//! distributions); [`packing`] (sphere packings and their files), [`grid`] and [`contacts`] (neighbour
//! search, overlap diagnostics); [`rsa`] (static random sequential addition); [`scene`] (scene files);
//! [`pack`] and [`pipeline`] (the stages of a run and the manifest); [`progress`].

pub mod bench_pack;
pub mod compaction;
pub mod contacts;
pub mod error;
pub mod grid;
pub mod io;
pub mod pack;
pub mod packing;
pub mod pipeline;
pub mod plot;
pub mod progress;
pub mod psd;
pub mod rsa;
pub mod scene;

pub use error::{Error, Result};
