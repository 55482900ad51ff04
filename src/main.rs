//! The `spacepack` command: a thin layer over the library (argument parsing, logging, exit codes).
//!
//! Exit codes: 0 success; 1 a run that failed (RSA jammed, I/O during the run); 2 bad usage or bad input (a
//! scene, an override, a packing or sieve file, an output folder that is a file or cannot be written, a
//! checkpoint that is corrupt or of another scene); 130 interrupted by Ctrl-C or SIGTERM (the run's manifest
//! then says "interrupted"; a compaction first writes its checkpoint, which `--resume` continues).

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use spacepack::base::progress;
use spacepack::batch::bench_pack;
use spacepack::stages::{self as pipeline, pack};

#[derive(Parser)]
#[command(
    name = "spacepack",
    version = concat!(env!("CARGO_PKG_VERSION"), " (commit ", env!("SPACEPACK_GIT_COMMIT"), ")"),
    about = "Pack, hydrate and section cement pastes near an interface (the ITZ)"
)]
struct Cli {
    /// Only warnings and errors; no progress bars.
    #[arg(short, long, global = true)]
    quiet: bool,
    /// More detail in the log (repeat for more).
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    verbose: u8,
    /// Worker threads (default: all cores). Results are the same for any number.
    #[arg(long, global = true)]
    threads: Option<usize>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Args)]
struct SceneArgs {
    /// Override a scene key, e.g. --set mix.particles=500 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
}

/// The arguments of the commands that run stages.
#[derive(Args)]
struct StageArgs {
    /// Output folder (default: out/<scene name>). The run owns it: outputs of an earlier run there are
    /// replaced, other files left alone; an existing file is refused.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    #[command(flatten)]
    scene: SceneArgs,
    /// Run even when the up-front estimate says the machine cannot hold the run (memory) or it would
    /// take days.
    #[arg(long)]
    force: bool,
    /// Continue the packing from the checkpoint in the output folder (a compaction or settle interrupted
    /// by SIGTERM or Ctrl-C, or one with pack.checkpoint_every_steps); without one, start from the
    /// beginning. The scene and its --set overrides must be those of the interrupted run.
    #[arg(long)]
    resume: bool,
}

#[derive(Subcommand)]
enum Command {
    /// Run every stage the scene asks for (default: the built-in quickstart scene).
    Run {
        /// Scene file (TOML, see the guide, "Scenes"); omitted: the built-in scenes/quickstart.toml.
        scene: Option<PathBuf>,
        #[command(flatten)]
        args: StageArgs,
    },
    /// Run the packing stage alone.
    Pack {
        /// Scene file (TOML, see the guide, "Scenes"), e.g. scenes/pca-wc030.toml.
        scene: PathBuf,
        #[command(flatten)]
        args: StageArgs,
    },
    /// Run the packing stage and the configuration measures (nearest neighbours, g(r), contacts).
    Configuration {
        /// Scene file (TOML); its [configuration] table, or the defaults without one.
        scene: PathBuf,
        #[command(flatten)]
        args: StageArgs,
    },
    /// Pack and section: the packing stage, then the serial sections ([sections]; defaults when absent).
    Sections {
        /// Scene file (TOML); its [sections] table, or the defaults without one.
        scene: PathBuf,
        #[command(flatten)]
        args: StageArgs,
    },
    /// Pack (or read) the scene's packing and hydrate it ([hydration] table; defaults when absent).
    Hydrate {
        /// Scene file (TOML); its [hydration] table, or the defaults without one.
        scene: PathBuf,
        #[command(flatten)]
        args: StageArgs,
    },
    /// Measure speed against accuracy: run the scene at quality draft, standard, fine and a far finer
    /// reference, and write tradeoff.csv and tradeoff.png (see the guide, "Speed and accuracy").
    Tradeoff {
        /// Scene file (TOML); omitted: the built-in scenes/quickstart.toml.
        scene: Option<PathBuf>,
        /// Output folder (default: out/<scene name>-tradeoff); each preset runs in <out>/<quality>.
        #[arg(long)]
        out: Option<PathBuf>,
        #[command(flatten)]
        args: SceneArgs,
    },
    /// Write a finished run's packing (RUN_DIR/packing.csv, box from packing.json) for other tools:
    /// packing.dump (LAMMPS, OVITO), packing.img and packing.pimg (VCCTL/CEMHYD3D).
    Export {
        /// A run's output folder.
        run_dir: PathBuf,
        /// lammps-dump and/or vcctl (repeatable).
        #[arg(long = "format", value_enum, required = true)]
        formats: Vec<spacepack::stages::export::ExportFormat>,
        /// VCCTL voxel edge, µm (a multiple of 0.01).
        #[arg(long, default_value_t = 1.0)]
        vcctl_voxel_um: f64,
        /// VCCTL phase id of the spheres (1 C3S, 13 inert aggregate; 1–38).
        #[arg(long, default_value_t = 1)]
        vcctl_phase: u8,
        /// Layers of inert aggregate (phase 13) after x = max: the interface walls.
        #[arg(long, default_value_t = 1)]
        vcctl_aggregate_voxels: usize,
        /// Voxel line order: x-slowest (VCCTL since 2025-08) or x-fastest (older VCCTL, CEMHYD3D).
        #[arg(long, value_enum, default_value = "x-slowest")]
        vcctl_order: spacepack::models::vcctl::VoxelOrder,
        /// Size-fraction edges for the dump's atom types, µm (default: doubling from d_min to d_max).
        #[arg(long, value_delimiter = ',')]
        fractions_um: Option<Vec<f64>>,
        /// Output folder (default: RUN_DIR).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Batch studies: a base scene swept over keys, with replicates.
    #[command(subcommand)]
    Sweep(SweepCommand),
    /// Print the size distribution: d10/d50/d90, particles, container edge, specific surface.
    Psd {
        scene: PathBuf,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        args: SceneArgs,
    },
    /// Print every scene key: its type, default (and quality presets), allowed values, unit and meaning,
    /// generated from the code; TABLE (e.g. pack, mix, sections, study) lists one table.
    Keys {
        /// A table (pack, pack.attraction, cement, …), a top-level key (seed) or "study" (study files).
        table: Option<String>,
        /// Print markdown tables (docs/src/reference/keys.md) instead of text.
        #[arg(long)]
        markdown: bool,
    },
    /// Write the JSON Schema of a scene file, for editors that complete and check TOML keys.
    Schema {
        /// Write it to FILE instead of standard output.
        #[arg(long, value_name = "FILE")]
        out: Option<PathBuf>,
    },
    /// Benchmark the jamming density against friction (use a --release build): equal spheres and the two
    /// cements compacted to mix.volume_fraction = "jammed"; writes jamming.csv and jamming.png.
    BenchJamming {
        #[arg(long, default_value = "out/bench-jamming")]
        out: PathBuf,
        /// Equal spheres per run.
        #[arg(long, default_value = "4000")]
        particles: usize,
        /// Cement particles per run.
        #[arg(long, default_value = "10000")]
        cement_particles: usize,
        /// Seeds (replicates), e.g. --seeds 1,2,3.
        #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
        seeds: Vec<u64>,
        /// Friction coefficients of the equal-sphere runs.
        #[arg(long, value_delimiter = ',', default_value = "0,0.01,0.1,0.3,0.5,1")]
        frictions: Vec<f64>,
        /// Skip the PCA and PCC runs.
        #[arg(long)]
        no_cements: bool,
    },
    /// Benchmark the dynamic packer (use a --release build): sweep pack keys one at a time and write
    /// bench.csv (see the guide, "Performance").
    BenchPack {
        scene: PathBuf,
        #[arg(long, default_value = "out/bench-pack")]
        out: PathBuf,
        /// Particle counts, e.g. --particles 1000,10000.
        #[arg(long, value_delimiter = ',', default_value = "10000")]
        particles: Vec<usize>,
        /// A swept key of [pack] with its values, e.g. --sweep dt=0.0333,0.0083 (repeatable).
        #[arg(long)]
        sweep: Vec<String>,
        #[command(flatten)]
        args: SceneArgs,
    },
}

#[derive(Args)]
struct StudyArgs {
    /// Study file (TOML).
    study: PathBuf,
    /// Output folder (default: beside the study file, <study dir>/<study name>).
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Subcommand)]
enum SweepCommand {
    /// Write tasks.csv: task index, case, replicate, seed and the swept values.
    Plan {
        #[command(flatten)]
        study: StudyArgs,
    },
    /// Run every unfinished task (--all) or one task (--task I, what a Slurm array element runs).
    Run {
        #[command(flatten)]
        study: StudyArgs,
        /// Run every task that is not done yet (those with a done.json are skipped).
        #[arg(long, conflicts_with = "task", required_unless_present = "task")]
        all: bool,
        /// Run the one task of this index, 0 to N − 1 as in tasks.csv (what a Slurm array element runs).
        #[arg(long, value_name = "I")]
        task: Option<usize>,
        /// Tasks run side by side (default: all cores); each task is single-threaded.
        #[arg(short = 'j', long)]
        jobs: Option<usize>,
    },
    /// Print a bash script that submits the study as a Slurm job array plus a dependent collect job.
    Slurm {
        #[command(flatten)]
        study: StudyArgs,
        #[command(flatten)]
        options: spacepack::batch::slurm::SlurmOptions,
    },
    /// Aggregate finished tasks: replicate mean, standard deviation and count; the paper's figures.
    Collect {
        #[command(flatten)]
        study: StudyArgs,
    },
}

/// How long a signal waits for the compaction in progress to write its checkpoint, s (a step of 10⁶
/// particles takes about 3 s, its checkpoint ten more; Slurm's `--signal=B:TERM@120` leaves 120).
const CHECKPOINT_GRACE_S: u64 = 100;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let level = match (cli.quiet, cli.verbose) {
        (true, _) => tracing::Level::WARN,
        (false, 0) => tracing::Level::INFO,
        (false, 1) => tracing::Level::DEBUG,
        _ => tracing::Level::TRACE,
    };
    tracing_subscriber::fmt()
        .with_max_level(level)
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_ansi(std::io::stderr().is_terminal())
        .init();
    progress::set_quiet(cli.quiet);
    // Ctrl-C or SIGTERM: a compaction in progress writes its checkpoint at the end of its step and its run
    // ends "interrupted" (exit code 130); the handler gives it CHECKPOINT_GRACE_S. Otherwise, or on a second
    // signal, the manifests of the runs in progress say "interrupted", then the process ends (130, as a
    // shell reports SIGINT) without their final write.
    if let Err(e) = ctrlc::set_handler(|| {
        if spacepack::methods::checkpoint::request_stop() {
            eprintln!("interrupted: writing a checkpoint at the end of the step in progress");
            std::thread::sleep(std::time::Duration::from_secs(CHECKPOINT_GRACE_S));
        }
        let _runs = pipeline::mark_interrupted("Ctrl-C or SIGTERM");
        eprintln!("interrupted: the run's manifest.json says \"interrupted\"");
        std::process::exit(130);
    }) {
        tracing::warn!(
            "no signal handler: an interrupted run's manifest will still say \"running\" ({e})"
        );
    }
    if let Some(n) = cli.threads
        && let Err(e) = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
    {
        eprintln!("error: --threads {n}: {e}");
        return ExitCode::from(2);
    }
    match execute(cli.command, cli.threads, cli.quiet) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => match e.downcast_ref::<spacepack::Error>() {
            // The library's messages already name their cause (an I/O error its OS reason).
            Some(e) => {
                eprintln!("error: {e}");
                ExitCode::from(e.exit_code())
            }
            None => {
                eprintln!("error: {e:#}");
                ExitCode::from(1)
            }
        },
    }
}

fn execute(command: Command, threads: Option<usize>, quiet: bool) -> anyhow::Result<()> {
    match command {
        Command::Run { scene, args } => run_stages(scene.as_deref(), &args, None),
        Command::Pack { scene, args } => run_stages(Some(&scene), &args, Some(&["pack", "export"])),
        Command::Configuration { scene, args } => run_stages(
            Some(&scene),
            &args,
            Some(&["pack", "export", "configuration"]),
        ),
        Command::Sections { scene, args } => {
            run_stages(Some(&scene), &args, Some(&["pack", "export", "sections"]))
        }
        Command::Hydrate { scene, args } => {
            run_stages(Some(&scene), &args, Some(&["pack", "export", "hydration"]))
        }
        Command::Export {
            run_dir,
            formats,
            vcctl_voxel_um,
            vcctl_phase,
            vcctl_aggregate_voxels,
            vcctl_order,
            fractions_um,
            out,
        } => {
            let table = spacepack::stages::export::ExportTable {
                formats,
                vcctl_voxel_um,
                vcctl_phase,
                vcctl_aggregate_voxels,
                vcctl_order,
                fractions_um,
            };
            export(&run_dir, &table, out.as_deref())
        }
        Command::Tradeoff { scene, out, args } => tradeoff(scene, out, &args, threads, quiet),
        Command::Sweep(cmd) => sweep(cmd),
        Command::BenchJamming {
            out,
            particles,
            cement_particles,
            seeds,
            frictions,
            no_cements,
        } => {
            let options = spacepack::batch::bench_jamming::Options {
                particles,
                cement_particles,
                seeds,
                frictions,
                cements: !no_cements,
            };
            spacepack::batch::bench_jamming::run(&options, &out)?;
            Ok(())
        }
        Command::BenchPack {
            scene,
            out,
            particles,
            sweep,
            args,
        } => {
            bench_pack::run(&scene, &args.set, &particles, &sweep, &out)?;
            Ok(())
        }
        Command::Keys { table, markdown } => {
            use clap::CommandFactory;
            use spacepack::scene::keys;
            let selected = keys::select(table.as_deref()).unwrap_or_else(|e| {
                Cli::command()
                    .error(clap::error::ErrorKind::InvalidValue, e)
                    .exit()
            });
            if markdown {
                print!("{}", keys::markdown(&selected));
            } else {
                print!("{}", keys::text(&selected));
            }
            Ok(())
        }
        Command::Schema { out } => {
            let text =
                serde_json::to_string_pretty(&spacepack::scene::keys::scene_schema())? + "\n";
            match out {
                Some(path) => spacepack::base::io::write_string_atomic(&path, &text)?,
                None => print!("{text}"),
            }
            Ok(())
        }
        Command::Psd { scene, json, args } => {
            let loaded = spacepack::stages::load_scene(Some(&scene), &args.set)?;
            let (report, mix) = pack::psd_report(&loaded)?;
            if json {
                let value = serde_json::json!({
                    "scene": loaded.scene.name,
                    "psd": report,
                    "container_edge_um": mix.as_ref().map(spacepack::scene::MixSample::edge),
                    "volume_fraction": mix.as_ref().map(|m| m.target_fraction),
                });
                println!("{}", serde_json::to_string_pretty(&value)?);
            } else {
                print!("{}", pack::psd_text(&loaded, &report, mix.as_ref()));
            }
            Ok(())
        }
    }
}

fn export(
    run_dir: &Path,
    table: &spacepack::stages::export::ExportTable,
    out: Option<&Path>,
) -> anyhow::Result<()> {
    use clap::CommandFactory;
    if let Some((key, message)) = table.problem() {
        Cli::command()
            .error(
                clap::error::ErrorKind::InvalidValue,
                format!("--{}: {message}", key.replace('_', "-")),
            )
            .exit();
    }
    let results = spacepack::stages::export::export_run(run_dir, table, out)?;
    println!("{}", serde_json::to_string_pretty(&results)?);
    Ok(())
}

fn tradeoff(
    scene: Option<PathBuf>,
    out: Option<PathBuf>,
    args: &SceneArgs,
    threads: Option<usize>,
    quiet: bool,
) -> anyhow::Result<()> {
    let name = spacepack::stages::load_scene(scene.as_deref(), &args.set)?
        .scene
        .name;
    let options = spacepack::batch::tradeoff::Options {
        scene,
        overrides: args.set.clone(),
        out: out.unwrap_or_else(|| Path::new("out").join(format!("{name}-tradeoff"))),
        exe: std::env::current_exe()?,
        threads,
        quiet,
    };
    let t = spacepack::batch::tradeoff::run(&options)?;
    print!("{}", spacepack::batch::tradeoff::markdown(&t));
    println!("{}\n{}", t.csv.display(), t.plot.display());
    Ok(())
}

fn sweep(cmd: SweepCommand) -> anyhow::Result<()> {
    use spacepack::batch::study::Study;
    let load = |a: &StudyArgs| Study::load(&a.study, a.out.as_deref());
    match cmd {
        SweepCommand::Plan { study } => {
            let s = load(&study)?;
            let path = s.plan()?;
            println!(
                "{}: {} cases × {} replicates = {} tasks; {}",
                s.name,
                s.cases(),
                s.replicates,
                s.tasks().len(),
                path.display()
            );
        }
        SweepCommand::Run {
            study, task, jobs, ..
        } => {
            let s = load(&study)?;
            match task {
                Some(i) => {
                    if !s.run_one(i)? {
                        tracing::info!("task {i} was already done");
                    }
                }
                None => {
                    let jobs = jobs.unwrap_or_else(rayon::current_num_threads);
                    let (ran, skipped) = s.run_all(jobs)?;
                    tracing::info!(
                        "{ran} tasks run, {skipped} already done; outputs in {}",
                        s.out.display()
                    );
                }
            }
        }
        SweepCommand::Slurm { study, options } => {
            let s = load(&study)?;
            let binary = std::env::current_exe()?;
            print!("{}", spacepack::batch::slurm::script(&s, &binary, &options));
        }
        SweepCommand::Collect { study } => {
            let s = load(&study)?;
            let c = spacepack::batch::collect::collect(&s)?;
            if !c.missing.is_empty() {
                tracing::warn!(
                    "{} tasks have not finished and are left out: {:?}",
                    c.missing.len(),
                    c.missing
                );
            }
            for t in &c.tables {
                println!("{}", t.display());
            }
            println!(
                "{} plots in {}",
                c.plots.len(),
                s.out.join("collect").join("plots").display()
            );
        }
    }
    Ok(())
}

fn run_stages(
    scene_path: Option<&Path>,
    stage_args: &StageArgs,
    only: Option<&[&str]>,
) -> anyhow::Result<()> {
    let args = &stage_args.scene;
    let mut loaded = spacepack::stages::load_scene(scene_path, &args.set)?;
    // A subcommand named after a stage runs it with its defaults when the scene has no table for it (the
    // packing and its export run in every subcommand, the export when the scene asks).
    if let Some(stage) = only.and_then(|o| o.iter().find(|s| !["pack", "export"].contains(*s)))
        && !loaded.has_table(stage)
    {
        let mut set = args.set.clone();
        set.push(format!("{stage}={{}}"));
        set.push(format!("seed={}", loaded.seed()));
        let seed_generated = loaded.seed_generated;
        loaded = spacepack::stages::load_scene(scene_path, &set)?;
        loaded.seed_generated = seed_generated;
    }
    spacepack::stages::budget::check(&loaded, only, stage_args.force)?;
    let out = stage_args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("out").join(&loaded.scene.name));
    if stage_args.resume {
        use spacepack::methods::checkpoint::{Resume, set_resume};
        set_resume(&out, Resume::Continue);
    }
    let manifest = pipeline::run(&loaded, &out, only)?;
    tracing::info!(
        "done: {} (seed {}); outputs in {}",
        manifest.scene_name,
        manifest.seed,
        out.display()
    );
    Ok(())
}
