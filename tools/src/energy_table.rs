//! `tools energy-table`: builds the stop-stop energy table (paper Section II-E) by flying,
//! with the flight core in closed loop, every integer displacement of the cube `-E..=E` in
//! air and in water and the vertical transition edges, each from rest to the 2 % settling
//! criterion. Writes the format of `shared::energy_table`; entries that did not settle are
//! stored as NaN and counted. `--check N` re-flies N entries of an existing table instead.
//!
//! `--dynamic` builds the three pass-through tables of the dynamic edge cost instead
//! (`firmware::planning::energy`): every displacement of the cube `-E..=E`
//! (default [`DYNAMIC_EXTENT`]) flown as the chain `0 -> d -> 2d -> 3d`, written beside
//! `--out` as `<stem>-rest-pass.bin`, `<stem>-pass-pass.bin` and `<stem>-pass-rest.bin`.

use firmware::flight::{FlightConfig, flight_parameter_hash};
use firmware::params::FlightParams;
use firmware::planning::energy::{
    DYNAMIC_EXTENT, EnergyTable, EnergyTableError, PASS_THROUGH_ENDS, ends_name,
};
use firmware::planning::graph::EdgeCostModel;
use firmware::planning::graph::EdgeEnds;
use firmware::planning::voxel::VOXEL_SIZE_M;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use shared::Medium;
use shared::energy_table::{
    Entry, FormatError, Layout, MAX_EXTENT, PAPER_EXTENT, TableHeader, encode,
};
use sitl::maneuver::{ManeuverError, table_entry_energy};
use sitl::pass_through::chain_energies;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

/// Why `tools energy-table` failed.
#[derive(Debug, thiserror::Error)]
pub enum TableRunError {
    /// A file or directory could not be created, written or read.
    #[error(transparent)]
    File(#[from] tools::error::FileError),
    /// The worker threads did not start.
    #[error("thread pool")]
    ThreadPool(#[source] rayon::ThreadPoolBuildError),
    /// No table layout has this extent.
    #[error("extent")]
    Extent,
    /// An index past the table's entries.
    #[error("entry {0} beyond the table")]
    Beyond(usize),
    /// An entry's maneuver could not be flown.
    #[error("entry {index} ({entry:?})")]
    Maneuver {
        /// The entry's index.
        index: usize,
        /// The entry.
        entry: Entry,
        /// Why.
        source: ManeuverError,
    },
    /// A pass-through chain asked of an entry that is not stop-stop.
    #[error("entry {0} is not a stop-stop entry")]
    NotStopStop(usize),
    /// A pass-through chain could not be flown.
    #[error("chain {} {displacement:?}", medium.name())]
    Chain {
        /// The medium.
        medium: Medium,
        /// The displacement, voxels.
        displacement: [i32; 3],
        /// Why.
        source: ManeuverError,
    },
    /// The entries could not be encoded.
    #[error("{0}")]
    Encode(FormatError),
    /// The encoded table does not parse back.
    #[error("{0}")]
    Parse(EnergyTableError),
    /// A table file does not parse.
    #[error("{}: {error}", path.display())]
    ParseFile {
        /// The file.
        path: PathBuf,
        /// Why.
        error: EnergyTableError,
    },
    /// No pass-through table to check.
    #[error("no pass-through table")]
    NoPassThrough,
    /// `--check --dynamic` found chains that differ.
    #[error(
        "{0} entries differ; rebuild with `cargo run --release -p tools -- energy-table --dynamic`"
    )]
    ChainsDiffer(usize),
    /// `--check` found entries that differ.
    #[error(
        "{mismatches} of {of} entries differ; rebuild with `cargo run --release -p tools -- energy-table`"
    )]
    EntriesDiffer {
        /// Entries that differ.
        mismatches: usize,
        /// Entries checked.
        of: usize,
    },
}

/// A result of this command.
type Result<T> = std::result::Result<T, TableRunError>;
use std::time::Instant;

/// Where the firmware embeds the table from.
pub const DEFAULT_OUT: &str = "firmware/data/energy-table.bin";

/// Relative difference tolerated by `--check` (the maneuvers are deterministic).
pub const CHECK_TOLERANCE: f64 = 1e-3;

/// Arguments of `tools energy-table`.
#[derive(Debug, clap::Args)]
pub struct EnergyTableArgs {
    /// Output file (with --check: the table to check).
    #[arg(long, default_value = DEFAULT_OUT)]
    pub out: PathBuf,
    /// Largest displacement per axis, m: the table spans -E..=E (default: the paper's 8;
    /// with --dynamic 4, the default connection radius).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=i64::from(MAX_EXTENT)))]
    pub extent: Option<u16>,
    /// Build (or check) the pass-through tables of the dynamic edge cost instead.
    #[arg(long)]
    pub dynamic: bool,
    /// Worker threads, 1 to 1024 (default: all cores).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=tools::campaign::MAX_JOBS as i64))]
    pub jobs: Option<u16>,
    /// Instead of building, re-fly N evenly spread entries of the table at --out and
    /// compare them with the stored values.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    pub check: Option<u32>,
}

/// Flies `indices` of `layout` on the current thread pool, in parallel, with a progress bar;
/// the energies come back in the order of `indices` whatever the number of threads.
fn fly_entries(layout: Layout, indices: &[usize], bar: &ProgressBar) -> Result<Vec<f32>> {
    let voxel = f64::from(VOXEL_SIZE_M);
    indices
        .par_iter()
        .map(|&i| {
            let entry = layout.entry(i).ok_or(TableRunError::Beyond(i))?;
            let energy =
                table_entry_energy(entry, voxel).map_err(|source| TableRunError::Maneuver {
                    index: i,
                    entry,
                    source,
                })?;
            bar.inc(1);
            Ok(energy)
        })
        .collect()
}

fn progress_bar(len: usize) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len as u64);
    if let Ok(style) = ProgressStyle::with_template(
        "{elapsed_precise} [{bar:40}] {pos}/{len} maneuvers, ETA {eta}",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

fn describe(entry: &Entry) -> String {
    match entry {
        Entry::StopStop {
            medium,
            displacement: [i, j, k],
        } => format!("{} ({i},{j},{k})", medium.name()),
        Entry::Transition {
            air_layers,
            water_layers,
            direction,
        } => format!("{direction:?} air {air_layers} / water {water_layers}"),
    }
}

/// Runs the command.
pub fn run(args: &EnergyTableArgs) -> Result<()> {
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(jobs) = args.jobs {
        pool = pool.num_threads(usize::from(jobs));
    }
    let pool = pool.build().map_err(TableRunError::ThreadPool)?;
    match (args.check, args.dynamic) {
        (Some(n), false) => pool.install(|| check(args, n as usize)),
        (None, false) => pool.install(|| build(args)),
        (Some(n), true) => pool.install(|| check_dynamic(args, n as usize)),
        (None, true) => pool.install(|| build_dynamic(args)),
    }
}

/// Where the pass-through table of `ends` goes for a stop-stop table at `out`.
pub fn dynamic_path(out: &Path, ends: EdgeEnds) -> PathBuf {
    let stem = out.file_stem().map_or_else(
        || "energy-table".into(),
        |s| s.to_string_lossy().into_owned(),
    );
    let name = ends_name(ends).unwrap_or("stop-stop");
    out.with_file_name(format!("{stem}-{name}.bin"))
}

/// Flies the chains of the stop-stop block entries `indices` of `layout` in parallel; the
/// energies come back in the order of `indices`.
fn fly_chains(layout: Layout, indices: &[usize], bar: &ProgressBar) -> Result<Vec<[f32; 3]>> {
    let voxel = f64::from(VOXEL_SIZE_M);
    indices
        .par_iter()
        .map(|&i| {
            let Some(Entry::StopStop {
                medium,
                displacement,
            }) = layout.entry(i)
            else {
                return Err(TableRunError::NotStopStop(i));
            };
            let energies = chain_energies(displacement, medium, voxel).map_err(|source| {
                TableRunError::Chain {
                    medium,
                    displacement,
                    source,
                }
            })?;
            bar.inc(1);
            Ok(energies)
        })
        .collect()
}

/// The header of a table of `extent` flown with the current flight parameters.
fn table_header(extent: u16) -> TableHeader {
    TableHeader {
        extent,
        voxel_size_m: VOXEL_SIZE_M,
        parameter_hash: flight_parameter_hash(&FlightParams::default(), &FlightConfig::default()),
    }
}

fn build_dynamic(args: &EnergyTableArgs) -> Result<()> {
    let extent = args.extent.unwrap_or(DYNAMIC_EXTENT);
    let layout = Layout::new(extent).ok_or(TableRunError::Extent)?;
    let stop_stop_entries = 2 * layout.stop_stop_per_medium();
    let indices: Vec<usize> = (0..stop_stop_entries).collect();
    eprintln!(
        "flying {} chains (extent {extent}) on {} threads",
        indices.len(),
        rayon::current_num_threads()
    );
    let started = Instant::now();
    let bar = progress_bar(indices.len());
    let chains = fly_chains(layout, &indices, &bar)?;
    bar.finish_and_clear();
    let elapsed = started.elapsed().as_secs_f64();
    let header = table_header(extent);
    for (variant, ends) in PASS_THROUGH_ENDS.into_iter().enumerate() {
        // Transitions are always flown from rest to rest: NaN in the pass-through tables.
        let entries: Vec<f32> = (0..layout.entry_count())
            .map(|i| {
                chains
                    .get(i)
                    .and_then(|c| c.get(variant))
                    .copied()
                    .unwrap_or(f32::NAN)
            })
            .collect();
        let mut bytes = vec![0u8; layout.byte_len()];
        encode(&header, &entries, &mut bytes).map_err(TableRunError::Encode)?;
        let table = EnergyTable::parse(&bytes).map_err(TableRunError::Parse)?;
        let path = dynamic_path(&args.out, ends);
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|source| tools::error::FileError::Create {
                path: dir.to_path_buf(),
                source,
            })?;
        }
        std::fs::write(&path, &bytes).map_err(|source| tools::error::FileError::Write {
            path: path.clone(),
            source,
        })?;
        let unsettled = entries
            .iter()
            .take(stop_stop_entries)
            .filter(|e| e.is_nan())
            .count();
        println!(
            "wrote {} ({} bytes), unsettled {unsettled}, energy per metre {:.2}..{:.2} J/m",
            path.display(),
            bytes.len(),
            table.least_energy_per_metre(),
            table.greatest_energy_per_metre()
        );
    }
    println!(
        "{} chains in {elapsed:.1} s on {} threads",
        indices.len(),
        rayon::current_num_threads()
    );
    Ok(())
}

fn check_dynamic(args: &EnergyTableArgs, n: usize) -> Result<()> {
    let mut tables = Vec::new();
    for ends in PASS_THROUGH_ENDS {
        let path = dynamic_path(&args.out, ends);
        let bytes = std::fs::read(&path).map_err(|source| tools::error::FileError::Read {
            path: path.clone(),
            source,
        })?;
        tables.push((path, bytes));
    }
    let parsed: Vec<EnergyTable> = tables
        .iter()
        .map(|(path, bytes)| {
            EnergyTable::parse(bytes).map_err(|error| TableRunError::ParseFile {
                path: path.clone(),
                error,
            })
        })
        .collect::<Result<_>>()?;
    let Some(layout) = parsed.first().map(|t| t.view().layout()) else {
        return Err(TableRunError::NoPassThrough);
    };
    let indices = spread_indices(2 * layout.stop_stop_per_medium(), n);
    let bar = progress_bar(indices.len());
    let flown = fly_chains(layout, &indices, &bar)?;
    bar.finish_and_clear();
    let mut mismatches = 0;
    for (&i, chain) in indices.iter().zip(&flown) {
        let entry = layout.entry(i).map_or_else(String::new, |e| describe(&e));
        for ((table, &now), ends) in parsed.iter().zip(chain).zip(PASS_THROUGH_ENDS) {
            let stored = table.view().raw(i).unwrap_or(f32::NAN);
            let same = (stored.is_nan() && now.is_nan())
                || (f64::from(now - stored).abs() <= CHECK_TOLERANCE * f64::from(stored.abs()));
            mismatches += usize::from(!same);
            println!(
                "{} {entry} {}: stored {stored:.3} J, flown {now:.3} J",
                if same { "ok  " } else { "DIFF" },
                ends_name(ends).unwrap_or("")
            );
        }
    }
    if mismatches > 0 {
        return Err(TableRunError::ChainsDiffer(mismatches));
    }
    println!("{} chains match", indices.len());
    Ok(())
}

fn build(args: &EnergyTableArgs) -> Result<()> {
    let extent = args.extent.unwrap_or(PAPER_EXTENT);
    let layout = Layout::new(extent).ok_or(TableRunError::Extent)?;
    let indices: Vec<usize> = (0..layout.entry_count()).collect();
    eprintln!(
        "flying {} maneuvers (extent {extent}) on {} threads",
        indices.len(),
        rayon::current_num_threads()
    );
    let started = Instant::now();
    let bar = progress_bar(indices.len());
    let entries = fly_entries(layout, &indices, &bar)?;
    bar.finish_and_clear();
    let elapsed = started.elapsed().as_secs_f64();

    let header = table_header(extent);
    let mut bytes = vec![0u8; layout.byte_len()];
    encode(&header, &entries, &mut bytes).map_err(TableRunError::Encode)?;
    let table = EnergyTable::parse(&bytes).map_err(TableRunError::Parse)?;
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| tools::error::FileError::Create {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    std::fs::write(&args.out, &bytes).map_err(|source| tools::error::FileError::Write {
        path: args.out.clone(),
        source,
    })?;

    let unsettled: Vec<usize> = (0..entries.len())
        .filter(|&i| entries.get(i).is_some_and(|e| e.is_nan()))
        .collect();
    println!(
        "wrote {} ({} bytes, {} entries) in {elapsed:.1} s on {} threads",
        args.out.display(),
        bytes.len(),
        entries.len(),
        rayon::current_num_threads()
    );
    println!("unsettled entries (stored as NaN): {}", unsettled.len());
    for &i in unsettled.iter().take(20) {
        if let Some(entry) = layout.entry(i) {
            println!("  unsettled: {}", describe(&entry));
        }
    }
    println!(
        "energy per metre: least {:.2} J/m, greatest {:.2} J/m",
        table.least_energy_per_metre(),
        table.greatest_energy_per_metre()
    );
    Ok(())
}

/// `n` indices spread evenly over a table of `count` entries (the middles of `n` strides).
fn spread_indices(count: usize, n: usize) -> Vec<usize> {
    let n = n.clamp(1, count);
    let mut out: Vec<usize> = (0..n).map(|k| k * count / n + count / (2 * n)).collect();
    out.dedup();
    out
}

fn check(args: &EnergyTableArgs, n: usize) -> Result<()> {
    let bytes = std::fs::read(&args.out).map_err(|source| tools::error::FileError::Read {
        path: args.out.clone(),
        source,
    })?;
    let table = EnergyTable::parse(&bytes).map_err(|error| TableRunError::ParseFile {
        path: args.out.clone(),
        error,
    })?;
    let layout = table.view().layout();
    if !table.is_built_for(flight_parameter_hash(
        &FlightParams::default(),
        &FlightConfig::default(),
    )) {
        eprintln!("warning: the table was built with other flight parameters (stale)");
    }
    let indices = spread_indices(layout.entry_count(), n);
    let bar = progress_bar(indices.len());
    let flown = fly_entries(layout, &indices, &bar)?;
    bar.finish_and_clear();
    let mut mismatches = 0;
    for (&i, &now) in indices.iter().zip(&flown) {
        let stored = table.view().raw(i).unwrap_or(f32::NAN);
        let same = (stored.is_nan() && now.is_nan())
            || (f64::from(now - stored).abs() <= CHECK_TOLERANCE * f64::from(stored.abs()));
        if !same {
            mismatches += 1;
        }
        let entry = layout.entry(i).map_or_else(String::new, |e| describe(&e));
        println!(
            "{} {entry}: stored {stored:.3} J, flown {now:.3} J",
            if same { "ok  " } else { "DIFF" }
        );
    }
    if mismatches > 0 {
        return Err(TableRunError::EntriesDiffer {
            mismatches,
            of: indices.len(),
        });
    }
    println!("{} entries match", indices.len());
    Ok(())
}
