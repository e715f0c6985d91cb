//! The typed errors of the tools library: [`Error`] for every command and [`DbError`] for the
//! campaign database. Each message is the line the CLI prints (after `error: `), the cause
//! chain joined by `: `.

use std::path::PathBuf;

use firmware::mission::MissionError;
use firmware::planning::energy::EnergyTableError;
use firmware::planning::planner::PlannerError;
use plotters::drawing::DrawingAreaErrorKind;
use sitl::output::OutputError;
use sitl::scenario::ScenarioError;

/// A tools command that failed.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The campaign database refused or failed.
    #[error(transparent)]
    Db(#[from] DbError),
    /// A run could not be committed to the campaign database.
    #[error("recording a run")]
    RecordRun(#[source] DbError),
    /// A file or directory could not be created, written or read.
    #[error(transparent)]
    File(#[from] FileError),
    /// Serialising JSON failed.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
    /// plotters' message of a figure that could not be drawn.
    #[error("{0}")]
    Plot(String),
    /// Drawing one of the report's figures failed.
    #[error("drawing {name}")]
    Figure {
        /// The figure's file name.
        name: &'static str,
        /// Why.
        source: Box<Error>,
    },
    /// A figure, CSV or PLY of sitl could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// A scenario could not be set up.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The campaign's arguments do not make a plan.
    #[error("{0}")]
    Arguments(String),
    /// `--first-seed` plus the cave count leaves u64.
    #[error("cave seeds overflow u64")]
    SeedsOverflow,
    /// `--first-seed + --caves` of `tools completeness` leaves u64.
    #[error("--first-seed + --caves overflows")]
    SeedRangeOverflow,
    /// The progress bar's template does not parse.
    #[error("progress bar template")]
    ProgressTemplate(#[source] indicatif::style::TemplateError),
    /// The worker threads did not start.
    #[error("starting the worker threads")]
    WorkerThreads(#[source] rayon::ThreadPoolBuildError),
    /// A worker thread panicked.
    #[error("a worker thread panicked")]
    WorkerPanicked,
    /// The fault file could not be read.
    #[error("reading the fault file {}", path.display())]
    FaultFile {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The fault file does not parse.
    #[error("{}: {message}", path.display())]
    Faults {
        /// The file.
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// Flying a campaign without a mission runner.
    #[error("this build has no closed-loop mission runner linked")]
    NoRunner,
    /// The planner refused the start or goal.
    #[error("start and goal nodes: {0}")]
    Endpoints(PlannerError),
    /// The mission refused the start or goal.
    #[error("start and goal nodes: {0}")]
    MissionEndpoints(MissionError),
    /// The initial search failed.
    #[error("initial search: {0}")]
    InitialSearch(PlannerError),
    /// The embedded energy table does not parse.
    #[error("embedded energy table: {0}")]
    EmbeddedTable(EnergyTableError),
    /// A flown edge has no stop-stop energy.
    #[error("a flown edge has no stop-stop energy")]
    UnpricedEdge,
    /// A soak found panics, non-finite values or unreadable logs (the summary's line).
    #[error("{0}")]
    SoakFailed(String),
}

impl<E: std::error::Error + Send + Sync> From<DrawingAreaErrorKind<E>> for Error {
    fn from(e: DrawingAreaErrorKind<E>) -> Self {
        Error::Plot(e.to_string())
    }
}

/// The campaign database refused a file or failed.
#[derive(Debug, thiserror::Error)]
pub enum DbError {
    /// SQLite failed.
    #[error(transparent)]
    Sqlite(#[from] rusqlite::Error),
    /// The file to open does not exist.
    #[error("{} does not exist", path.display())]
    Missing {
        /// The file.
        path: PathBuf,
    },
    /// SQLite could not open the file.
    #[error("opening {}", path.display())]
    Open {
        /// The file.
        path: PathBuf,
        /// Why.
        source: rusqlite::Error,
    },
    /// SQLite could not create the file.
    #[error("creating database {}", path.display())]
    Create {
        /// The file.
        path: PathBuf,
        /// Why.
        source: rusqlite::Error,
    },
    /// The file is not an SQLite database.
    #[error("{} is not an SQLite database", path.display())]
    NotSqlite {
        /// The file.
        path: PathBuf,
        /// Why.
        source: rusqlite::Error,
    },
    /// The file is an SQLite database of another application.
    #[error("{} is not an AQWUA campaign database (application_id {application_id:#x})", path.display())]
    NotCampaign {
        /// The file.
        path: PathBuf,
        /// Its `PRAGMA application_id`.
        application_id: i64,
    },
    /// The file has another schema version.
    #[error(
        "{} has campaign schema version {version}, this build reads version {reads}; use another database file",
        path.display()
    )]
    SchemaVersion {
        /// The file.
        path: PathBuf,
        /// Its `PRAGMA user_version`.
        version: i64,
        /// The version this build reads.
        reads: i64,
    },
    /// The meta table lacks a key.
    #[error("{}: meta table lacks '{key}'", path.display())]
    MetaMissing {
        /// The file.
        path: PathBuf,
        /// The key.
        key: &'static str,
    },
    /// A meta value is not a number.
    #[error("{}: meta '{key}' is '{text}'", path.display())]
    MetaNumber {
        /// The file.
        path: PathBuf,
        /// The key.
        key: &'static str,
        /// Its value.
        text: String,
        /// Why.
        source: std::num::ParseIntError,
    },
    /// The meta 'shards' list holds something else than a number.
    #[error("{}: meta 'shards' holds '{text}'", path.display())]
    MetaShards {
        /// The file.
        path: PathBuf,
        /// The item.
        text: String,
        /// Why.
        source: std::num::ParseIntError,
    },
    /// A cave seed SQLite's i64 cannot hold.
    #[error("cave seed {seed} exceeds SQLite's i64")]
    SeedRange {
        /// The seed.
        seed: u64,
        /// Why.
        source: std::num::TryFromIntError,
    },
    /// The file belongs to another campaign (the first difference).
    #[error(
        "{} belongs to another campaign ({difference}: the database's vs this run's); use another database file",
        path.display()
    )]
    AnotherCampaign {
        /// The file.
        path: PathBuf,
        /// The first difference.
        difference: String,
    },
    /// A run of another identity was offered.
    #[error("run of another identity offered to the database")]
    ForeignRun,
    /// A merge without inputs.
    #[error("merge needs at least one input database")]
    NoInputs,
    /// The first input could not be read.
    #[error("reading {}", path.display())]
    FirstInput {
        /// The file.
        path: PathBuf,
    },
    /// Two inputs of a merge belong to different campaigns.
    #[error("{} and {} belong to different campaigns ({difference}); nothing merged", first.display(), path.display())]
    DifferentInputs {
        /// The first input.
        first: PathBuf,
        /// The input that differs.
        path: PathBuf,
        /// The first difference.
        difference: String,
    },
    /// The merge's output belongs to another campaign.
    #[error("{} belongs to another campaign than {} ({difference}); nothing merged", out.display(), first.display())]
    DifferentOutput {
        /// The output.
        out: PathBuf,
        /// The first input.
        first: PathBuf,
        /// The first difference.
        difference: String,
    },
    /// A run present twice in a merge with different content.
    #[error("{}: run (cave {seed}, {problem} problem, {vehicle} vehicle) conflicts with another input", path.display())]
    Conflict {
        /// The input.
        path: PathBuf,
        /// The cave seed.
        seed: u64,
        /// The problem's name.
        problem: &'static str,
        /// The vehicle's name.
        vehicle: &'static str,
    },
}

/// The result of a tools command.
pub type Result<T> = std::result::Result<T, Error>;

/// `error` and its causes joined by `: ` on one line, as anyhow's `{:#}` prints them.
pub fn chain(error: &(dyn std::error::Error + 'static)) -> String {
    let mut text = error.to_string();
    let mut cause = error.source();
    while let Some(e) = cause {
        text.push_str(": ");
        text.push_str(&e.to_string());
        cause = e.source();
    }
    text
}

/// A file or directory that could not be created, written or read: the one IO error of every
/// `tools` command, naming the path (the cause is its source).
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    /// Creating a file or directory failed.
    #[error("creating {}", path.display())]
    Create {
        /// The file or directory.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Writing a file failed.
    #[error("writing {}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Reading a file failed.
    #[error("reading {}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}
