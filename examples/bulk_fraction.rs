//! The volume fraction in the bulk of a finished packing, away from its walls (a validation tool, not a
//! test): `cargo run --release --example bulk_fraction -- RUN_DIR [INSET ...]`.
//!
//! Reads `RUN_DIR/packing.csv` (with `packing.json` and, for grains, `shapes.json` beside it) and prints,
//! for each inset t (in units of the largest equivalent-volume diameter d_max; default 1, 2 and 3), the
//! exact volume fraction in the central box t·d_max inside every wall: the volume of every particle inside
//! that box over its volume, spheres and convex grains alike
//! ([`spacepack::geometry::contacts::volume_fraction_in_box`]). The first line gives the particle count,
//! the box's edges in d_max and the box's own φ (the walls' looser layers included). Used by the guide's
//! validation chapter, "Jamming densities of shaped grains", on the scenes `scenes/validation-jam-*.toml`.

use std::path::Path;

use spacepack::geometry::contacts::volume_fraction_in_box;
use spacepack::geometry::packing::read_packing;

fn main() {
    let mut args = std::env::args().skip(1);
    let Some(dir) = args.next() else {
        eprintln!("usage: bulk_fraction RUN_DIR [INSET ...] (insets in d_max, default 1 2 3)");
        std::process::exit(2);
    };
    let mut insets: Vec<f64> = Vec::new();
    for a in args {
        match a.parse::<f64>() {
            Ok(t) if t >= 0.0 => insets.push(t),
            _ => {
                eprintln!("bulk_fraction: an inset is a number of d_max ≥ 0, got {a:?}");
                std::process::exit(2);
            }
        }
    }
    if insets.is_empty() {
        insets = vec![1.0, 2.0, 3.0];
    }
    let packing = match read_packing(&Path::new(&dir).join("packing.csv"), None) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("bulk_fraction: {e}");
            std::process::exit(e.exit_code().into());
        }
    };
    let d = packing.max_diameter();
    let size = packing.box_size();
    println!(
        "{} particles, box {:.2} × {:.2} × {:.2} d_max (d_max = {d} µm), box φ = {:.4}",
        packing.spheres.len(),
        size[0] / d,
        size[1] / d,
        size[2] / d,
        packing.volume_fraction()
    );
    println!("inset_d_max,edge_d_max,volume_fraction");
    for t in insets {
        let lo = packing.box_min.map(|x| x + t * d);
        let hi = packing.box_max.map(|x| x - t * d);
        let edge = (0..3).map(|k| hi[k] - lo[k]).fold(f64::INFINITY, f64::min);
        if edge <= 0.0 {
            println!("{t},0,");
            continue;
        }
        println!(
            "{t},{:.3},{:.5}",
            edge / d,
            volume_fraction_in_box(&packing, lo, hi)
        );
    }
}
