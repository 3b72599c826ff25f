//! `magcal import`: load recorded telemetry into the store.
//!
//! `magcal import mcap FILE --satellite ID --sensor ID [--database magcal.db]
//! [--topic TOPIC[=SENSOR] ...] [--time-source header|log] [--aux TOPIC[:FIELD]=CHANNEL ...]
//! [--aux-tolerance-s S] [--format text|json]` reads an MCAP
//! file streaming ([`crate::telemetry::mcap`]), then stores every imported channel in one
//! transaction (`Store::import_mcap`): all or nothing. `FILE` may be a rosbag2 folder: its
//! files, in `metadata.yaml` order ([`crate::telemetry::rosbag2`]), are read first and then
//! stored in one transaction (`Store::import_mcap_files`). Without `--topic`, the file's one
//! magnetometer topic goes to `--sensor`; with `--topic`, only the listed topics are imported,
//! each into its sensor (`--sensor` when none is given). The answer lists, per channel, the
//! samples imported, the duplicates and, for a skipped channel, the reason, plus the time source
//! used, the attachments and the metadata records. `--aux` reads a `sensor_msgs/msg/Temperature`
//! topic (`TOPIC=CHANNEL`) or a numeric member of a JSON topic (`TOPIC:FIELD=CHANNEL`) into an
//! auxiliary channel of the samples, joined nearest in time within `--aux-tolerance-s` (default
//! 1 s); the report says, per channel, how many samples had no match. Exit code 2 for a bad file, an unknown
//! satellite or sensor, or a bad mapping; 1 when the database fails.

use std::fmt::Write as _;
use std::io::BufReader;
use std::path::PathBuf;

use clap::Subcommand;

use super::{CliError, TextOrJson};
use crate::store::{Store, StoreError};
use crate::telemetry::mcap::{
    AuxMapping, McapImportReport, McapOptions, TimeSource, TopicMapping, TopicSelection,
    parse_tolerance_s, read_mcap,
};
use crate::telemetry::rosbag2;

/// Arguments of `magcal import`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The kind of file to import.
    #[command(subcommand)]
    pub kind: ImportKind,
}

/// The file kinds `magcal import` reads.
#[derive(Debug, Subcommand)]
pub enum ImportKind {
    /// An MCAP recording with ROS 2 sensor_msgs/msg/MagneticField (CDR) or JSON magnetometer
    /// channels.
    Mcap(McapArgs),
}

/// Arguments of `magcal import mcap`.
#[derive(Debug, clap::Args)]
pub struct McapArgs {
    /// The MCAP file (`.mcap`, or `.mcap.zstd` compressed as a whole), or a rosbag2 folder
    /// (`metadata.yaml` and its files, read in recording order in one transaction).
    pub file: PathBuf,
    /// The satellite id.
    #[arg(long)]
    pub satellite: String,
    /// The sensor id the samples go to (unless a --topic names another).
    #[arg(long)]
    pub sensor: String,
    /// The database: a SQLite file (created if missing) or a `postgres://` URL.
    #[arg(long, default_value = "magcal.db")]
    pub database: PathBuf,
    /// Import only this topic, into SENSOR (or into --sensor); repeat for several topics.
    #[arg(long = "topic", value_name = "TOPIC[=SENSOR]")]
    pub topics: Vec<TopicMapping>,
    /// The instant of a sample: the time in the message (header) or the MCAP log time (log).
    #[arg(long, value_enum, default_value_t = TimeSourceArg::Header)]
    pub time_source: TimeSourceArg,
    /// Read an auxiliary channel: a sensor_msgs/msg/Temperature topic (TOPIC=CHANNEL, °C) or
    /// a numeric member of a JSON topic (TOPIC:FIELD=CHANNEL); repeat for several.
    #[arg(long = "aux", value_name = "TOPIC[:FIELD]=CHANNEL")]
    pub aux: Vec<AuxMapping>,
    /// A sample gets an auxiliary value when a message of the source is at most this far in
    /// time, seconds.
    #[arg(long = "aux-tolerance-s", value_name = "SECONDS", default_value = "1", value_parser = parse_tolerance_s)]
    pub aux_tolerance_ns: u64,
    /// Output format.
    #[arg(long, value_enum, default_value_t = TextOrJson::Text)]
    pub format: TextOrJson,
}

/// `--time-source` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TimeSourceArg {
    /// The ROS header stamp, or the JSON message's time.
    Header,
    /// The MCAP message log time.
    Log,
}

impl From<TimeSourceArg> for TimeSource {
    fn from(t: TimeSourceArg) -> Self {
        match t {
            TimeSourceArg::Header => TimeSource::HeaderStamp,
            TimeSourceArg::Log => TimeSource::LogTime,
        }
    }
}

/// Runs `magcal import`.
pub fn run(args: &Args) -> Result<(), CliError> {
    match &args.kind {
        ImportKind::Mcap(a) => run_mcap(a),
    }
}

fn store_error(e: StoreError) -> CliError {
    match e {
        StoreError::NotFound(what) => CliError::BadInput(format!("{what} not found")),
        other => CliError::Failed(other.to_string()),
    }
}

fn run_mcap(args: &McapArgs) -> Result<(), CliError> {
    let options = McapOptions {
        time_source: args.time_source.into(),
        topics: if args.topics.is_empty() {
            TopicSelection::Single
        } else {
            TopicSelection::Map(args.topics.clone())
        },
        aux: args.aux.clone(),
        aux_tolerance_ns: args.aux_tolerance_ns,
        ..McapOptions::default()
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| CliError::Failed(format!("cannot start the runtime: {e}")))?;
    let store = runtime.block_on(async {
        let store = Store::connect(&args.database.to_string_lossy())
            .await
            .map_err(|e| CliError::Failed(format!("{}: {e}", args.database.display())))?;
        // Check the sensors before reading a possibly large file.
        let named = args.topics.iter().filter_map(|m| m.sensor.as_deref());
        for id in std::iter::once(args.sensor.as_str()).chain(named) {
            store
                .sensor(&args.satellite, id)
                .await
                .map_err(store_error)?;
        }
        Ok::<_, CliError>(store)
    })?;
    let files = input_files(&args.file)?;
    let mut contents = Vec::with_capacity(files.len());
    for (_, path) in &files {
        let shown = path.display();
        let file = std::fs::File::open(path)
            .map_err(|e| CliError::BadInput(format!("{shown}: cannot open: {e}")))?;
        let read = read_mcap(BufReader::with_capacity(1 << 16, file), &options)
            .map_err(|e| CliError::BadInput(format!("{shown}: {e}")))?;
        contents.push(read);
    }
    let reports = runtime.block_on(async {
        let reports = store
            .import_mcap_files(&args.satellite, &args.sensor, &contents)
            .await
            .map_err(store_error);
        store.close().await;
        reports
    })?;
    let text = if args.file.is_dir() {
        folder_output(args, &files, &reports)?
    } else {
        let report = reports
            .first()
            .ok_or_else(|| CliError::Failed("no report of the import".into()))?;
        match args.format {
            TextOrJson::Json => json_text(report)?,
            TextOrJson::Text => report_text(report, &args.satellite),
        }
    };
    super::write_stdout(text.as_bytes())
}

/// The MCAP files to read: the file itself, or the storage files of a rosbag2 folder in the
/// order of its `metadata.yaml`, as (name, path).
fn input_files(path: &std::path::Path) -> Result<Vec<(String, PathBuf)>, CliError> {
    if !path.is_dir() {
        return Ok(vec![(path.display().to_string(), path.to_path_buf())]);
    }
    let metadata = path.join("metadata.yaml");
    let text = std::fs::read_to_string(&metadata).map_err(|e| {
        CliError::BadInput(format!(
            "{}: not a rosbag2 folder: cannot read metadata.yaml: {e}",
            path.display()
        ))
    })?;
    let names = rosbag2::bag_files(&text)
        .map_err(|e| CliError::BadInput(format!("{}: {e}", metadata.display())))?;
    Ok(names
        .into_iter()
        .map(|name| {
            let file = path.join(&name);
            (name, file)
        })
        .collect())
}

/// The answer for a rosbag2 folder: one report per file, in recording order.
fn folder_output(
    args: &McapArgs,
    files: &[(String, PathBuf)],
    reports: &[McapImportReport],
) -> Result<String, CliError> {
    match args.format {
        TextOrJson::Json => {
            let files: Vec<serde_json::Value> = files
                .iter()
                .zip(reports)
                .map(|((name, _), report)| serde_json::json!({"file": name, "report": report}))
                .collect();
            json_text(
                &serde_json::json!({"folder": args.file.display().to_string(), "files": files}),
            )
        }
        TextOrJson::Text => {
            let mut out = format!(
                "rosbag2 folder {}: {} files, one transaction\n",
                args.file.display(),
                files.len()
            );
            for ((name, _), report) in files.iter().zip(reports) {
                let _ = writeln!(out, "file {name}:");
                out.push_str(&report_text(report, &args.satellite));
            }
            Ok(out)
        }
    }
}

/// Pretty JSON with a final newline.
fn json_text(value: &impl serde::Serialize) -> Result<String, CliError> {
    let mut t = serde_json::to_string_pretty(value)
        .map_err(|e| CliError::Failed(format!("cannot encode the report: {e}")))?;
    t.push('\n');
    Ok(t)
}

/// The human-readable report.
pub fn report_text(report: &McapImportReport, satellite: &str) -> String {
    let mut out = String::new();
    let imported: usize = report.channels.iter().map(|c| c.imported).sum();
    let duplicates: usize = report.channels.iter().map(|c| c.duplicates).sum();
    let conflicts: usize = report.channels.iter().map(|c| c.conflicts).sum();
    let _ = writeln!(
        out,
        "satellite {satellite}: {imported} samples imported, {duplicates} duplicates, {conflicts} conflicts; time source: {}",
        report.time_source.describe()
    );
    for c in &report.channels {
        let _ = match (&c.sensor, &c.skipped) {
            (Some(sensor), _) => writeln!(
                out,
                "  {} (channel {}, {} messages) -> sensor {sensor}: {} imported, {} duplicates, {} conflicts",
                c.topic, c.channel_id, c.messages, c.imported, c.duplicates, c.conflicts
            )
            .and_then(|()| {
                c.aux.iter().try_for_each(|a| {
                    writeln!(
                        out,
                        "    channel {}: {} samples matched, {} without a message within {} s",
                        a.channel, a.matched, a.unmatched, report.aux_tolerance_s
                    )
                })
            }),
            (None, reason) => writeln!(
                out,
                "  {} (channel {}, {} messages) skipped: {}",
                c.topic,
                c.channel_id,
                c.messages,
                reason.as_deref().unwrap_or("not imported")
            ),
        };
    }
    for a in &report.attachments {
        let _ = writeln!(
            out,
            "  attachment {} ({}, {} bytes)",
            a.name, a.media_type, a.bytes
        );
    }
    for m in &report.metadata {
        let entries: Vec<String> = m.metadata.iter().map(|(k, v)| format!("{k}={v}")).collect();
        let _ = writeln!(out, "  metadata {}: {}", m.name, entries.join(", "));
    }
    out
}
