//! `magcal import`: load recorded telemetry into the store.
//!
//! `magcal import mcap FILE --satellite ID --sensor ID [--database magcal.db]
//! [--topic TOPIC[=SENSOR] ...] [--time-source header|log] [--aux TOPIC[:FIELD]=CHANNEL ...]
//! [--aux-tolerance-s S] [--format text|json]` reads an MCAP
//! file streaming ([`crate::telemetry::mcap`]), then stores every imported channel in one
//! transaction (`Store::import_mcap`): all or nothing. Without `--topic`, the file's one
//! magnetometer topic goes to `--sensor`; with `--topic`, only the listed topics are imported,
//! each into its sensor (`--sensor` when none is given). The answer lists, per channel, the
//! samples imported, the duplicates and, for a skipped channel, the reason, plus the time source
//! used, the attachments and the metadata records. `--aux` reads a `sensor_msgs/msg/Temperature`
//! topic (`TOPIC=CHANNEL`) or a numeric member of a JSON topic (`TOPIC:FIELD=CHANNEL`) into an
//! auxiliary channel of the samples, joined nearest in time within `--aux-tolerance-s` (default
//! 1 s); the report says, per channel, how many samples had no match. Exit code 2 for a bad file, an unknown
//! satellite or sensor, or a bad mapping; 1 when the database fails.

use std::fmt::Write as _;
use std::io::{BufReader, Write};
use std::path::PathBuf;

use clap::Subcommand;

use super::{CliError, TextOrJson};
use crate::store::{Store, StoreError};
use crate::telemetry::mcap::{
    AuxMapping, McapImportReport, McapOptions, TimeSource, TopicMapping, TopicSelection,
    parse_tolerance_s, read_mcap,
};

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
    /// The MCAP file.
    pub file: PathBuf,
    /// The satellite id.
    #[arg(long)]
    pub satellite: String,
    /// The sensor id the samples go to (unless a --topic names another).
    #[arg(long)]
    pub sensor: String,
    /// The SQLite database file (created if missing).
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
        let store = Store::open(&args.database)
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
    let path = args.file.display();
    let file = std::fs::File::open(&args.file)
        .map_err(|e| CliError::BadInput(format!("{path}: cannot open: {e}")))?;
    let contents = read_mcap(BufReader::with_capacity(1 << 16, file), &options)
        .map_err(|e| CliError::BadInput(format!("{path}: {e}")))?;
    let report = runtime.block_on(async {
        let report = store
            .import_mcap(&args.satellite, &args.sensor, &contents)
            .await
            .map_err(store_error);
        store.close().await;
        report
    })?;
    let text = match args.format {
        TextOrJson::Json => {
            let mut t = serde_json::to_string_pretty(&report)
                .map_err(|e| CliError::Failed(format!("cannot encode the report: {e}")))?;
            t.push('\n');
            t
        }
        TextOrJson::Text => report_text(&report, &args.satellite),
    };
    let mut stdout = std::io::stdout().lock();
    stdout
        .write_all(text.as_bytes())
        .and_then(|()| stdout.flush())
        .map_err(|e| CliError::Failed(format!("cannot write the output: {e}")))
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
