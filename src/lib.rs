//! spacepack: dynamic packing, hydration and stereology of cement pastes near an interface — the
//! Interfacial Transition Zone (ITZ) of concrete — after the SPACE system of Stroeven, Stroeven & Sluys
//! (the seed paper, "Reconstructions by SPACE of the Interfacial Transition Zone").
//!
//! Units throughout: lengths in µm, times in hours, densities in g/cm³.
//!
//! Layers, bottom up: [`error`] and [`io`] (typed errors, crash-safe files); [`psd`] (size
//! distributions); [`packing`] (sphere packings and their files), [`grid`] and [`contacts`] (neighbour
//! search, overlap diagnostics); [`rsa`] (static random sequential addition); [`scene`] (scene files);
//! [`pack`] and [`pipeline`] (the stages of a run and the manifest); [`study`], [`collect`] and
//! [`slurm`] (batch studies); [`quality`] and [`tradeoff`] (speed/accuracy presets and their measured
//! frontier); [`plot`] and [`progress`].

pub mod bench_pack;
pub mod collect;
pub mod compaction;
pub mod configuration;
pub mod contacts;
pub mod error;
pub mod grid;
pub mod hydrate;
pub mod hydration;
pub mod io;
pub mod microstructure;
pub mod pack;
pub mod packing;
pub mod pipeline;
pub mod plot;
pub mod progress;
pub mod psd;
pub mod quality;
pub mod rsa;
pub mod scene;
pub mod section_image;
pub mod sections;
pub mod slurm;
pub mod stereology;
pub mod study;
pub mod tessellation;
pub mod tradeoff;

pub use error::{Error, Result};
