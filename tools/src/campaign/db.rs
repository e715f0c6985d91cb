//! The campaign database (SQLite): one row per mission, a schema version, the identity
//! (parameters and code version) every row was produced with and the campaign's definition
//! (first seed, caves, shard count and the shards held).
//!
//! A database is only ever written by a campaign with the same schema version, parameters,
//! code version and definition; anything else is refused, with one line naming the first
//! difference, before a byte is written.

use std::collections::{BTreeSet, HashMap};
use std::path::Path;

use firmware::outcome::Outcome;
use rusqlite::{Connection, OpenFlags, OptionalExtension, Row, params};
use shared::Medium;
use sitl::mission::{MissionResult, MissionSpec, Vehicle};

use crate::error::DbError;

/// `PRAGMA user_version` of the current schema.
pub const SCHEMA_VERSION: i64 = 3;
/// `PRAGMA application_id` marking an AQWUA campaign database ("AQWC").
pub const APPLICATION_ID: i64 = 0x4151_5743;

const SCHEMA: &str = "
CREATE TABLE meta (
    key TEXT PRIMARY KEY NOT NULL,
    value TEXT NOT NULL
);
CREATE TABLE runs (
    id INTEGER PRIMARY KEY,
    cave_seed INTEGER NOT NULL,
    problem TEXT NOT NULL CHECK (problem IN ('air', 'water')),
    vehicle TEXT NOT NULL CHECK (vehicle IN ('hybrid', 'air', 'water')),
    solved INTEGER NOT NULL CHECK (solved IN (0, 1)),
    reason TEXT,
    graph_cost_j REAL,
    actual_energy_j REAL,
    duration_s REAL,
    path_length_m REAL,
    graph_length_m REAL,
    mean_speed_mps REAL,
    replans INTEGER,
    medium_changes INTEGER,
    nodes_final INTEGER,
    real_time_factor REAL,
    error TEXT,
    parameters_json TEXT NOT NULL,
    code_version TEXT NOT NULL,
    shard TEXT NOT NULL,
    wall_time_s REAL NOT NULL,
    finished_at_ms INTEGER NOT NULL,
    dynamic_cost_j REAL,
    UNIQUE (cave_seed, problem, vehicle),
    CHECK ((error IS NULL) <> (reason IS NULL))
);
";

const COLUMNS: &str = "id, cave_seed, problem, vehicle, solved, reason, graph_cost_j, \
    actual_energy_j, duration_s, path_length_m, graph_length_m, mean_speed_mps, replans, \
    medium_changes, nodes_final, real_time_factor, error, parameters_json, code_version, shard, \
    wall_time_s, finished_at_ms, dynamic_cost_j";

/// What every row of one database was produced with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Identity {
    /// The runner's parameters JSON.
    pub parameters_json: String,
    /// The runner's code version.
    pub code_version: String,
}

/// Which missions a database's rows belong to: the seeds of the campaign, its shard scheme
/// and the shards whose runs it holds (one for a campaign run, several after a merge).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Definition {
    /// Seed of the first cave.
    pub first_seed: u64,
    /// Number of caves of the whole campaign.
    pub caves: u64,
    /// Number of shards the campaign is split into.
    pub shard_count: u64,
    /// Indices of the shards whose runs the database holds.
    pub shards: BTreeSet<u64>,
}

impl Definition {
    /// The shards held, `K/N` or `K,L,.../N`.
    pub fn shards_text(&self) -> String {
        let held: Vec<String> = self.shards.iter().map(u64::to_string).collect();
        format!("{}/{}", held.join(","), self.shard_count)
    }

    /// The first difference from `other` in seeds or shard scheme (the shards held aside).
    fn scheme_difference(&self, other: &Definition) -> Option<String> {
        if self.first_seed != other.first_seed {
            return Some(format!(
                "first seed {} vs {}",
                self.first_seed, other.first_seed
            ));
        }
        if self.caves != other.caves {
            return Some(format!("caves {} vs {}", self.caves, other.caves));
        }
        if self.shard_count != other.shard_count {
            return Some(format!(
                "shard count {} vs {}",
                self.shard_count, other.shard_count
            ));
        }
        None
    }
}

/// The first difference between two parameter sets: the key whose values differ, or the
/// whole texts when one is not a JSON object.
fn parameter_difference(a: &str, b: &str) -> Option<String> {
    if a == b {
        return None;
    }
    let object = |text: &str| {
        serde_json::from_str::<serde_json::Value>(text)
            .ok()
            .and_then(|v| v.as_object().cloned())
    };
    if let (Some(a), Some(b)) = (object(a), object(b)) {
        let keys: BTreeSet<&String> = a.keys().chain(b.keys()).collect();
        let missing = serde_json::Value::String("(none)".into());
        for key in keys {
            let (x, y) = (a.get(key), b.get(key));
            if x != y {
                return Some(format!(
                    "parameter {key} {} vs {}",
                    x.unwrap_or(&missing),
                    y.unwrap_or(&missing)
                ));
            }
        }
    }
    Some(format!("parameters {a} vs {b}"))
}

/// The first difference between two identities.
fn identity_difference(a: &Identity, b: &Identity) -> Option<String> {
    parameter_difference(&a.parameters_json, &b.parameters_json).or_else(|| {
        (a.code_version != b.code_version)
            .then(|| format!("code version '{}' vs '{}'", a.code_version, b.code_version))
    })
}

/// One mission of the campaign as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    /// Cave, problem and vehicle.
    pub spec: MissionSpec,
    /// The result, or the runner's error text.
    pub outcome: Result<MissionResult, String>,
    /// Identity it was produced with.
    pub identity: Identity,
    /// Shard that ran it, `K/N`.
    pub shard: String,
    /// Wall time of the run, s.
    pub wall_time_s: f64,
    /// When it was committed, ms since the Unix epoch.
    pub finished_at_ms: i64,
}

impl RunRecord {
    /// Whether the mission reached its goal (false for an error).
    pub fn solved(&self) -> bool {
        self.outcome.as_ref().is_ok_and(|r| r.solved)
    }

    /// Whether two records hold the same mission outcome (ignoring shard and timing).
    pub fn same_content(&self, other: &RunRecord) -> bool {
        let bits = |r: &MissionResult| r.figures().map(f64::to_bits);
        let same_outcome = match (&self.outcome, &other.outcome) {
            (Ok(a), Ok(b)) => {
                bits(a) == bits(b)
                    && (
                        a.solved,
                        &a.reason,
                        a.replans,
                        a.medium_changes,
                        a.nodes_final,
                    ) == (
                        b.solved,
                        &b.reason,
                        b.replans,
                        b.medium_changes,
                        b.nodes_final,
                    )
            }
            (Err(a), Err(b)) => a == b,
            _ => false,
        };
        self.spec == other.spec && self.identity == other.identity && same_outcome
    }
}

/// Unique key of a run.
pub type RunKey = (u64, &'static str, &'static str);

/// Key of a spec: `(cave_seed, problem, vehicle)`.
pub fn key_of(spec: &MissionSpec) -> RunKey {
    (spec.seed, spec.problem.name(), spec.vehicle.name())
}

/// A row with its rowid.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredRun {
    /// SQLite rowid.
    pub rowid: i64,
    /// The row.
    pub record: RunRecord,
}

/// An open campaign database.
#[derive(Debug)]
pub struct CampaignDb {
    connection: Connection,
    identity: Identity,
    definition: Definition,
}

fn pragma(connection: &Connection, name: &str) -> rusqlite::Result<i64> {
    connection.query_row(&format!("PRAGMA {name}"), [], |row| row.get(0))
}

fn read_meta(connection: &Connection, path: &Path) -> Result<(Identity, Definition), DbError> {
    let meta = |key: &'static str| -> Result<String, DbError> {
        connection
            .query_row("SELECT value FROM meta WHERE key = ?1", [key], |r| r.get(0))
            .optional()?
            .ok_or_else(|| DbError::MetaMissing {
                path: path.to_path_buf(),
                key,
            })
    };
    let number = |key: &'static str| -> Result<u64, DbError> {
        let text = meta(key)?;
        text.parse().map_err(|source| DbError::MetaNumber {
            path: path.to_path_buf(),
            key,
            text: text.clone(),
            source,
        })
    };
    let shards = meta("shards")?
        .split(',')
        .map(|k| {
            k.parse::<u64>().map_err(|source| DbError::MetaShards {
                path: path.to_path_buf(),
                text: k.to_owned(),
                source,
            })
        })
        .collect::<Result<BTreeSet<u64>, DbError>>()?;
    Ok((
        Identity {
            parameters_json: meta("parameters_json")?,
            code_version: meta("code_version")?,
        },
        Definition {
            first_seed: number("first_seed")?,
            caves: number("caves")?,
            shard_count: number("shard_count")?,
            shards,
        },
    ))
}

/// Writes the definition's keys into the meta table (inserting or replacing them).
fn write_definition(connection: &Connection, definition: &Definition) -> rusqlite::Result<()> {
    let held: Vec<String> = definition.shards.iter().map(u64::to_string).collect();
    connection.execute(
        "INSERT OR REPLACE INTO meta (key, value) VALUES ('first_seed', ?1), ('caves', ?2), \
         ('shard_count', ?3), ('shards', ?4)",
        params![
            definition.first_seed.to_string(),
            definition.caves.to_string(),
            definition.shard_count.to_string(),
            held.join(",")
        ],
    )?;
    Ok(())
}

/// Checks that `connection` holds a campaign database of the current schema.
fn check_schema(connection: &Connection, path: &Path) -> Result<(), DbError> {
    let application_id =
        pragma(connection, "application_id").map_err(|source| DbError::NotSqlite {
            path: path.to_path_buf(),
            source,
        })?;
    if application_id != APPLICATION_ID {
        return Err(DbError::NotCampaign {
            path: path.to_path_buf(),
            application_id,
        });
    }
    let version = pragma(connection, "user_version")?;
    if version != SCHEMA_VERSION {
        return Err(DbError::SchemaVersion {
            path: path.to_path_buf(),
            version,
            reads: SCHEMA_VERSION,
        });
    }
    Ok(())
}

fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_millis()).unwrap_or(i64::MAX))
}

fn seed_to_sql(seed: u64) -> Result<i64, DbError> {
    i64::try_from(seed).map_err(|source| DbError::SeedRange { seed, source })
}

fn record_from_row(row: &Row<'_>) -> rusqlite::Result<StoredRun> {
    let text_error = |index: usize, what: &str| {
        rusqlite::Error::FromSqlConversionFailure(
            index,
            rusqlite::types::Type::Text,
            format!("unknown {what}").into(),
        )
    };
    let seed: i64 = row.get(1)?;
    let problem: String = row.get(2)?;
    let vehicle: String = row.get(3)?;
    let spec = MissionSpec {
        seed: u64::try_from(seed).map_err(|e| {
            rusqlite::Error::FromSqlConversionFailure(1, rusqlite::types::Type::Integer, e.into())
        })?,
        problem: Medium::from_name(&problem).ok_or_else(|| text_error(2, "problem"))?,
        vehicle: Vehicle::from_name(&vehicle).ok_or_else(|| text_error(3, "vehicle"))?,
    };
    // SQLite stores NaN as NULL: read every REAL as optional.
    let real = |i: usize| -> rusqlite::Result<f64> {
        Ok(row.get::<_, Option<f64>>(i)?.unwrap_or(f64::NAN))
    };
    let error: Option<String> = row.get(16)?;
    let outcome = match error {
        Some(text) => Err(text),
        None => Ok(MissionResult {
            solved: row.get(4)?,
            reason: Outcome::from_words(&row.get::<_, String>(5)?)
                .ok_or_else(|| text_error(5, "mission outcome"))?,
            graph_cost_j: real(6)?,
            dynamic_cost_j: real(22)?,
            actual_energy_j: real(7)?,
            duration_s: real(8)?,
            path_length_m: real(9)?,
            graph_length_m: real(10)?,
            mean_speed_mps: real(11)?,
            replans: row.get(12)?,
            medium_changes: row.get(13)?,
            nodes_final: row.get(14)?,
            real_time_factor: real(15)?,
        }),
    };
    Ok(StoredRun {
        rowid: row.get(0)?,
        record: RunRecord {
            spec,
            outcome,
            identity: Identity {
                parameters_json: row.get(17)?,
                code_version: row.get(18)?,
            },
            shard: row.get(19)?,
            wall_time_s: row.get(20)?,
            finished_at_ms: row.get(21)?,
        },
    })
}

fn insert_row(connection: &Connection, record: &RunRecord) -> Result<(), DbError> {
    let spec = &record.spec;
    let result = record.outcome.as_ref().ok();
    connection.execute(
        &format!(
            "INSERT INTO runs ({}) VALUES (NULL, ?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, \
             ?12, ?13, ?14, ?15, ?16, ?17, ?18, ?19, ?20, ?21, ?22)",
            COLUMNS
        ),
        params![
            seed_to_sql(spec.seed)?,
            spec.problem.name(),
            spec.vehicle.name(),
            record.solved(),
            result.map(|r| r.reason.to_string()),
            result.map(|r| r.graph_cost_j),
            result.map(|r| r.actual_energy_j),
            result.map(|r| r.duration_s),
            result.map(|r| r.path_length_m),
            result.map(|r| r.graph_length_m),
            result.map(|r| r.mean_speed_mps),
            result.map(|r| r.replans),
            result.map(|r| r.medium_changes),
            result.map(|r| r.nodes_final),
            result.map(|r| r.real_time_factor),
            record.outcome.as_ref().err(),
            record.identity.parameters_json,
            record.identity.code_version,
            record.shard,
            record.wall_time_s,
            record.finished_at_ms,
            result.map(|r| r.dynamic_cost_j),
        ],
    )?;
    Ok(())
}

impl CampaignDb {
    /// Opens the database at `path` for a campaign with `identity` and `definition`,
    /// creating it if the file does not exist. An existing file must be a campaign database of
    /// this schema version with the same identity and definition (the same shards too);
    /// otherwise this fails with one line naming the first difference and the file is left
    /// untouched.
    pub fn open_or_create(
        path: &Path,
        identity: &Identity,
        definition: &Definition,
    ) -> Result<CampaignDb, DbError> {
        if path.exists() {
            let db = CampaignDb::open_existing(path, OpenFlags::SQLITE_OPEN_READ_WRITE)?;
            let difference = identity_difference(&db.identity, identity)
                .or_else(|| db.definition.scheme_difference(definition))
                .or_else(|| {
                    (db.definition.shards != definition.shards).then(|| {
                        format!(
                            "shards {} vs {}",
                            db.definition.shards_text(),
                            definition.shards_text()
                        )
                    })
                });
            if let Some(difference) = difference {
                return Err(DbError::AnotherCampaign {
                    path: path.to_path_buf(),
                    difference,
                });
            }
            return Ok(db);
        }
        let mut connection = Connection::open(path).map_err(|source| DbError::Create {
            path: path.to_path_buf(),
            source,
        })?;
        let transaction = connection.transaction()?;
        transaction.execute_batch(SCHEMA)?;
        transaction.execute(
            "INSERT INTO meta (key, value) VALUES ('parameters_json', ?1), ('code_version', ?2)",
            params![identity.parameters_json, identity.code_version],
        )?;
        write_definition(&transaction, definition)?;
        transaction.execute_batch(&format!(
            "PRAGMA application_id = {APPLICATION_ID}; PRAGMA user_version = {SCHEMA_VERSION};"
        ))?;
        transaction.commit()?;
        Ok(CampaignDb {
            connection,
            identity: identity.clone(),
            definition: definition.clone(),
        })
    }

    /// Opens an existing campaign database read-only (for reports and merges).
    pub fn open_read_only(path: &Path) -> Result<CampaignDb, DbError> {
        CampaignDb::open_existing(path, OpenFlags::SQLITE_OPEN_READ_ONLY)
    }

    fn open_existing(path: &Path, mode: OpenFlags) -> Result<CampaignDb, DbError> {
        if !path.is_file() {
            return Err(DbError::Missing {
                path: path.to_path_buf(),
            });
        }
        let connection = Connection::open_with_flags(path, mode | OpenFlags::SQLITE_OPEN_NO_MUTEX)
            .map_err(|source| DbError::Open {
                path: path.to_path_buf(),
                source,
            })?;
        check_schema(&connection, path)?;
        let (identity, definition) = read_meta(&connection, path)?;
        Ok(CampaignDb {
            connection,
            identity,
            definition,
        })
    }

    /// Identity of every row.
    pub fn identity(&self) -> &Identity {
        &self.identity
    }

    /// The campaign the rows belong to.
    pub fn definition(&self) -> &Definition {
        &self.definition
    }

    /// Keys of the runs already recorded.
    pub fn finished_keys(&self) -> Result<Vec<RunKey>, DbError> {
        Ok(self
            .stored_runs()?
            .iter()
            .map(|s| key_of(&s.record.spec))
            .collect())
    }

    /// Records one finished run in its own transaction, stamped with the current time.
    pub fn record(&mut self, mut record: RunRecord) -> Result<(), DbError> {
        if record.identity != self.identity {
            return Err(DbError::ForeignRun);
        }
        record.finished_at_ms = now_ms();
        let transaction = self.connection.transaction()?;
        insert_row(&transaction, &record)?;
        transaction.commit()?;
        Ok(())
    }

    /// Every row in rowid order.
    pub fn stored_runs(&self) -> Result<Vec<StoredRun>, DbError> {
        let mut statement = self
            .connection
            .prepare(&format!("SELECT {COLUMNS} FROM runs ORDER BY id"))?;
        let rows = statement.query_map([], record_from_row)?;
        Ok(rows.collect::<rusqlite::Result<Vec<_>>>()?)
    }

    /// Every record in rowid order.
    pub fn records(&self) -> Result<Vec<RunRecord>, DbError> {
        Ok(self.stored_runs()?.into_iter().map(|s| s.record).collect())
    }

    /// Merges the campaign databases `inputs` into `out` (created if missing) in one
    /// transaction. All must share schema version, identity, seeds and shard count (a
    /// mismatch is refused with one line naming it); `out` then holds the union of their
    /// shards. A run present twice must have the same content (shard and timing may differ);
    /// a conflict fails the merge and writes nothing. Returns the number of rows added.
    pub fn merge(out: &Path, inputs: &[&Path]) -> Result<usize, DbError> {
        let Some(first) = inputs.first() else {
            return Err(DbError::NoInputs);
        };
        let sources = inputs
            .iter()
            .map(|p| CampaignDb::open_read_only(p))
            .collect::<Result<Vec<_>, DbError>>()?;
        let (identity, mut definition) = sources
            .first()
            .map(|db| (db.identity.clone(), db.definition.clone()))
            .ok_or_else(|| DbError::FirstInput {
                path: first.to_path_buf(),
            })?;
        for (db, path) in sources.iter().zip(inputs) {
            if let Some(difference) = identity_difference(&identity, &db.identity)
                .or_else(|| definition.scheme_difference(&db.definition))
            {
                return Err(DbError::DifferentInputs {
                    first: first.to_path_buf(),
                    path: path.to_path_buf(),
                    difference,
                });
            }
            definition
                .shards
                .extend(db.definition.shards.iter().copied());
        }
        let mut target = if out.exists() {
            let target = CampaignDb::open_existing(out, OpenFlags::SQLITE_OPEN_READ_WRITE)?;
            if let Some(difference) = identity_difference(&target.identity, &identity)
                .or_else(|| target.definition.scheme_difference(&definition))
            {
                return Err(DbError::DifferentOutput {
                    out: out.to_path_buf(),
                    first: first.to_path_buf(),
                    difference,
                });
            }
            definition
                .shards
                .extend(target.definition.shards.iter().copied());
            target
        } else {
            CampaignDb::open_or_create(out, &identity, &definition)?
        };
        let mut present: HashMap<RunKey, RunRecord> = target
            .records()?
            .into_iter()
            .map(|r| (key_of(&r.spec), r))
            .collect();
        let transaction = target.connection.transaction()?;
        let mut added = 0;
        for (db, path) in sources.iter().zip(inputs) {
            for record in db.records()? {
                let key = key_of(&record.spec);
                match present.get(&key) {
                    Some(existing) if existing.same_content(&record) => {}
                    Some(_) => {
                        return Err(DbError::Conflict {
                            path: path.to_path_buf(),
                            seed: key.0,
                            problem: key.1,
                            vehicle: key.2,
                        });
                    }
                    None => {
                        insert_row(&transaction, &record)?;
                        present.insert(key, record);
                        added += 1;
                    }
                }
            }
        }
        write_definition(&transaction, &definition)?;
        transaction.commit()?;
        target.definition = definition;
        Ok(added)
    }
}
