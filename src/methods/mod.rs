//! The packing methods, `pack.method`: each is one file with its own `[pack]` keys, registered by one
//! line in [`METHODS`]. Static random sequential addition ([`rsa`]), a packing read from a file
//! ([`file`]), and the rapier3d dynamics ([`sim`]) of compaction by shrinking walls ([`compaction`]) and
//! gravity settling ([`settle`]), with the attraction between spheres
//! they can add ([`attraction`]); `pack.engine = "lammps"` runs those two on LAMMPS instead
//! ([`lammps_engine`]); a compaction writes [`checkpoint`]s to resume from.
//!
//! A method names the `[pack]` keys it reads ([`Method::keys`]); a key of another method, or of none, is an
//! error that says which methods take it. It reads and checks its keys ([`Method::check`]) and returns
//! them resolved, every default filled in, for the run's `scene.toml`.

use std::path::Path;

use serde::de::DeserializeOwned;
use serde_json::{Map, Value};

use crate::base::error::Result;
use crate::geometry::packing::Packing;
use crate::scene::quality::Presets;
use crate::scene::{LoadedScene, MixUse};

pub mod attraction;
pub mod checkpoint;
pub mod compaction;
pub mod file;
pub mod grains;
pub mod lammps_engine;
pub mod rsa;
pub mod settle;
pub mod sim;

/// A way to make the packing.
pub trait Method: Sync {
    /// The value of `pack.method`.
    fn name(&self) -> &'static str;
    /// What the method takes from `[mix]`.
    fn mix(&self) -> MixUse;
    /// Whether the method can compress until the packing jams (`mix.volume_fraction = "jammed"`).
    fn jams(&self) -> bool {
        false
    }
    /// The `[pack]` keys the method reads, besides `method`.
    fn keys(&self) -> Vec<&'static str>;
    /// Its quality knobs and the defaults that give their standard values.
    fn presets(&self) -> Presets {
        Presets::default()
    }
    /// The JSON Schema of the method's keys (`[pack]` without `method`), from its parameter struct: the
    /// key reference (`spacepack keys`) and `spacepack schema` are generated from it.
    fn schema(&self, g: &mut schemars::SchemaGenerator) -> schemars::Schema;
    /// Reads and checks the method's keys (`[pack]` without `method`); returns them resolved.
    fn check(&self, params: &toml::Table, l: &LoadedScene) -> Result<toml::Table>;
    /// The diameters of the packing's spheres when they do not come from `[mix]` (a packing file).
    fn diameters(&self, _params: &toml::Table, _l: &LoadedScene) -> Result<Option<Vec<f64>>> {
        Ok(None)
    }
    /// Makes the packing, writing the method's own files into `out`; returns it with the method's key
    /// results for the manifest.
    fn pack(&self, params: &toml::Table, l: &LoadedScene, out: &Path) -> Result<Packed>;
}

/// A packing and what the method reports about it.
pub struct Packed {
    pub packing: Packing,
    /// Key results for `manifest.json` (beside the packing stage's own).
    pub results: Map<String, Value>,
}

/// The registered methods.
pub const METHODS: &[&dyn Method] = &[
    &rsa::Rsa,
    &file::FromFile,
    &compaction::Compaction,
    &settle::Settle,
];

/// The method called `name`.
pub fn find(name: &str) -> Option<&'static dyn Method> {
    METHODS.iter().copied().find(|m| m.name() == name)
}

/// The names of the registered methods, quoted, for errors.
pub fn names() -> String {
    METHODS
        .iter()
        .map(|m| format!("\"{}\"", m.name()))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Reads `params` as the method's parameter struct `T`, after [`refuse_unknown`].
pub fn params<T: DeserializeOwned>(
    method: &dyn Method,
    params: &toml::Table,
    l: &LoadedScene,
) -> Result<T> {
    refuse_unknown(method, params, l)?;
    l.parse_as("pack", params)
}

/// Refuses any key of `params` that `method` does not read, naming the methods that do.
pub fn refuse_unknown(method: &dyn Method, params: &toml::Table, l: &LoadedScene) -> Result<()> {
    let keys = method.keys();
    for k in params.keys() {
        if keys.contains(&k.as_str()) {
            continue;
        }
        let users: Vec<String> = METHODS
            .iter()
            .filter(|m| m.keys().contains(&k.as_str()))
            .map(|m| format!("\"{}\"", m.name()))
            .collect();
        let message = if users.is_empty() {
            // The closest key of this method (or `method`), else of any method.
            let own = keys.iter().copied().chain(["method"]);
            let others = METHODS.iter().flat_map(|m| m.keys());
            let near = match crate::scene::keys::suggest(k, own) {
                Some(_) => crate::scene::keys::unknown_key(
                    "pack",
                    k,
                    keys.iter().copied().chain(["method"]),
                ),
                None => crate::scene::keys::unknown_key("pack", k, others),
            };
            format!(
                "{near}; pack.method = \"{}\" takes {}",
                method.name(),
                keys.join(", ")
            )
        } else {
            format!(
                "is only used with pack.method = {}, not \"{}\"",
                users.join(" or "),
                method.name()
            )
        };
        return Err(l.value_error(&format!("pack.{k}"), message));
    }
    Ok(())
}

pub use crate::scene::to_table;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_method_reads_exactly_the_keys_it_names() {
        let l = crate::scene::read(None, &[]).unwrap();
        for m in METHODS {
            // The keys of its resolved defaults are keys it names.
            let defaults = m.presets().defaults;
            for k in defaults.keys() {
                assert!(m.keys().contains(&k.as_str()), "{}: {k}", m.name());
            }
            // A key it does not name is refused with the methods that take it.
            let mut t = toml::Table::new();
            t.insert("bogus_key".into(), toml::Value::Integer(1));
            let e = m.check(&t, &l).unwrap_err().to_string();
            assert!(
                e.contains("pack.bogus_key") && e.contains("unknown key"),
                "{e}"
            );
        }
        let e = rsa::Rsa
            .check(&toml::from_str("friction = 0.5").unwrap(), &l)
            .unwrap_err()
            .to_string();
        assert!(e.contains("\"compaction\" or \"settle\""), "{e}");
    }
}
