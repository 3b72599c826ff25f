//! Service metrics in the Prometheus text format (`GET /metrics`).
//!
//! Counted in process: samples ingested, HTTP requests by route, method and status, and the
//! duration of finished jobs by outcome (a histogram). Jobs by status are read from the
//! database at scrape time, so they survive restarts and count every worker.

use prometheus_client::encoding::{EncodeLabelSet, prometheus_text};
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::Histogram;
use prometheus_client::registry::Registry;

/// Upper bounds of the job-duration buckets, seconds.
pub const JOB_DURATION_BUCKETS_S: [f64; 10] =
    [0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 300.0];

/// The job statuses `magcal_jobs` always lists (zero when the database has none).
const JOB_STATUSES: [&str; 5] = ["queued", "running", "succeeded", "failed", "cancelled"];

/// Labels of `magcal_http_requests_total`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, EncodeLabelSet)]
struct HttpLabels {
    route: String,
    method: String,
    status: u16,
}

/// Label of `magcal_jobs`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, EncodeLabelSet)]
struct StatusLabel {
    status: String,
}

/// Labels of the per-sensor telemetry gauges.
#[derive(Debug, Clone, PartialEq, Eq, Hash, EncodeLabelSet)]
struct SensorLabels {
    satellite: String,
    sensor: String,
}

/// Label of `magcal_job_duration_seconds`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, EncodeLabelSet)]
struct OutcomeLabel {
    outcome: String,
}

fn job_histogram() -> Histogram {
    Histogram::new(JOB_DURATION_BUCKETS_S)
}

/// The metrics of one service process (a `prometheus-client` registry).
#[derive(Debug)]
pub struct Metrics {
    registry: Registry,
    samples_ingested: Counter,
    jobs: Family<StatusLabel, Gauge>,
    job_duration: Family<OutcomeLabel, Histogram, fn() -> Histogram>,
    http: Family<HttpLabels, Counter>,
    stored_bytes: Family<SensorLabels, Gauge>,
    stored_samples: Family<SensorLabels, Gauge>,
}

impl Default for Metrics {
    fn default() -> Self {
        Self::new()
    }
}

impl Metrics {
    /// New, all zero.
    pub fn new() -> Self {
        let samples_ingested = Counter::default();
        let jobs = Family::<StatusLabel, Gauge>::default();
        let job_duration: Family<OutcomeLabel, Histogram, fn() -> Histogram> =
            Family::new_with_constructor(job_histogram);
        let http = Family::<HttpLabels, Counter>::default();
        let stored_bytes = Family::<SensorLabels, Gauge>::default();
        let stored_samples = Family::<SensorLabels, Gauge>::default();
        // The encoder ends every help text with a full stop.
        let mut registry = Registry::default();
        registry.register(
            "magcal_samples_ingested",
            "Telemetry samples stored by this process (CSV, JSON, NDJSON, MCAP)",
            samples_ingested.clone(),
        );
        registry.register(
            "magcal_jobs",
            "Calibration jobs in the database by status",
            jobs.clone(),
        );
        registry.register(
            "magcal_job_duration_seconds",
            "Wall-clock time of jobs run by this process, from claim to outcome",
            job_duration.clone(),
        );
        registry.register(
            "magcal_http_requests",
            "HTTP requests by matched route, method and status",
            http.clone(),
        );
        registry.register(
            "magcal_telemetry_stored_bytes",
            "Encoded bytes of the telemetry blocks stored in the database per sensor",
            stored_bytes.clone(),
        );
        registry.register(
            "magcal_telemetry_stored_samples",
            "Telemetry samples stored in the database per sensor",
            stored_samples.clone(),
        );
        Self {
            registry,
            samples_ingested,
            jobs,
            job_duration,
            http,
            stored_bytes,
            stored_samples,
        }
    }

    /// Counts stored telemetry samples.
    pub fn add_samples(&self, n: u64) {
        self.samples_ingested.inc_by(n);
    }

    /// Counts one HTTP request by matched route pattern, method and status.
    pub fn record_http(&self, route: &str, method: &str, status: u16) {
        self.http
            .get_or_create(&HttpLabels {
                route: route.to_string(),
                method: method.to_string(),
                status,
            })
            .inc();
    }

    /// Records a finished job: its outcome (`succeeded`, `failed`, `cancelled`, `released`) and
    /// wall-clock duration.
    pub fn observe_job(&self, outcome: &'static str, seconds: f64) {
        self.job_duration
            .get_or_create(&OutcomeLabel {
                outcome: outcome.to_string(),
            })
            .observe(seconds);
    }

    /// The text exposition (Prometheus text format 0.0.4), with `jobs_by_status` (status,
    /// count) and the telemetry stored per sensor from the database.
    pub fn render(
        &self,
        jobs_by_status: &[(String, i64)],
        stored: &[crate::store::StoredTelemetry],
    ) -> String {
        // A sensor's gauges are set from the database at each scrape.
        self.stored_bytes.clear();
        self.stored_samples.clear();
        for s in stored {
            let labels = SensorLabels {
                satellite: s.satellite_id.clone(),
                sensor: s.sensor_id.clone(),
            };
            self.stored_bytes.get_or_create(&labels).set(s.bytes);
            self.stored_samples.get_or_create(&labels).set(s.samples);
        }
        for status in JOB_STATUSES {
            let n = jobs_by_status
                .iter()
                .find(|(s, _)| s == status)
                .map_or(0, |(_, n)| *n);
            self.jobs
                .get_or_create(&StatusLabel {
                    status: status.to_string(),
                })
                .set(n);
        }
        let mut out = String::new();
        // Writing to a String cannot fail.
        let _ = prometheus_text::encode(&mut out, &self.registry);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exposition_has_every_family() {
        let m = Metrics::new();
        m.add_samples(5);
        m.record_http("/api/v1/jobs", "POST", 202);
        m.observe_job("succeeded", 0.3);
        let stored = [crate::store::StoredTelemetry {
            satellite_id: "sat-1".into(),
            sensor_id: "mag-1".into(),
            samples: 7200,
            bytes: 91_000,
        }];
        let text = m.render(&[("queued".into(), 2)], &stored);
        assert!(text.contains("magcal_samples_ingested_total 5\n"));
        for (family, kind) in [
            ("magcal_samples_ingested_total", "counter"),
            ("magcal_jobs", "gauge"),
            ("magcal_job_duration_seconds", "histogram"),
            ("magcal_http_requests_total", "counter"),
            ("magcal_telemetry_stored_bytes", "gauge"),
            ("magcal_telemetry_stored_samples", "gauge"),
        ] {
            assert!(
                text.contains(&format!("# TYPE {family} {kind}\n")),
                "{text}"
            );
            assert!(text.contains(&format!("# HELP {family} ")), "{text}");
        }
        assert!(!text.contains(".."), "{text}");
        assert!(
            text.contains(
                "magcal_job_duration_seconds_bucket{outcome=\"succeeded\",le=\"+Inf\"} 1\n"
            )
        );
        assert!(text.contains("magcal_job_duration_seconds_sum{outcome=\"succeeded\"} 0.3\n"));
        assert!(text.contains("magcal_jobs{status=\"queued\"} 2\n"));
        assert!(text.contains(
            "magcal_telemetry_stored_bytes{satellite=\"sat-1\",sensor=\"mag-1\"} 91000\n"
        ));
        assert!(text.contains(
            "magcal_telemetry_stored_samples{satellite=\"sat-1\",sensor=\"mag-1\"} 7200\n"
        ));
        assert!(text.contains("magcal_jobs{status=\"failed\"} 0\n"));
        assert!(
            text.contains(
                "magcal_job_duration_seconds_bucket{outcome=\"succeeded\",le=\"0.25\"} 0\n"
            )
        );
        assert!(
            text.contains(
                "magcal_job_duration_seconds_bucket{outcome=\"succeeded\",le=\"0.5\"} 1\n"
            )
        );
        assert!(text.contains("magcal_job_duration_seconds_count{outcome=\"succeeded\"} 1\n"));
        assert!(text.contains(
            "magcal_http_requests_total{route=\"/api/v1/jobs\",method=\"POST\",status=\"202\"} 1\n"
        ));
    }
}
