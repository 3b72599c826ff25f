//! Service metrics in the Prometheus text format (`GET /metrics`).
//!
//! Counted in process: samples ingested, HTTP requests by route, method and status, and the
//! duration of finished jobs by outcome (a histogram). Jobs by status are read from the
//! database at scrape time, so they survive restarts and count every worker.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

/// Upper bounds of the job-duration buckets, seconds.
pub const JOB_DURATION_BUCKETS_S: [f64; 10] =
    [0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 300.0];

#[derive(Debug, Default, Clone)]
struct Histogram {
    counts: [u64; JOB_DURATION_BUCKETS_S.len()],
    count: u64,
    sum: f64,
}

/// The metrics of one service process.
#[derive(Debug, Default)]
pub struct Metrics {
    samples_ingested: AtomicU64,
    http: Mutex<BTreeMap<(String, String, u16), u64>>,
    jobs: Mutex<BTreeMap<&'static str, Histogram>>,
}

impl Metrics {
    /// New, all zero.
    pub fn new() -> Self {
        Self::default()
    }

    /// Counts stored telemetry samples.
    pub fn add_samples(&self, n: u64) {
        self.samples_ingested.fetch_add(n, Ordering::Relaxed);
    }

    /// Counts one HTTP request by matched route pattern, method and status.
    pub fn record_http(&self, route: &str, method: &str, status: u16) {
        let mut map = self.http.lock().unwrap_or_else(|p| p.into_inner());
        *map.entry((route.to_string(), method.to_string(), status))
            .or_insert(0) += 1;
    }

    /// Records a finished job: its outcome (`succeeded`, `failed`, `cancelled`, `released`) and
    /// wall-clock duration.
    pub fn observe_job(&self, outcome: &'static str, seconds: f64) {
        let mut map = self.jobs.lock().unwrap_or_else(|p| p.into_inner());
        let h = map.entry(outcome).or_default();
        for (i, le) in JOB_DURATION_BUCKETS_S.iter().enumerate() {
            if seconds <= *le {
                h.counts[i] += 1;
            }
        }
        h.count += 1;
        h.sum += seconds;
    }

    /// The text exposition, with `jobs_by_status` (status, count) from the database.
    pub fn render(&self, jobs_by_status: &[(String, i64)]) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "# HELP magcal_samples_ingested_total Telemetry samples stored by this process (CSV, JSON, NDJSON, MCAP)."
        );
        let _ = writeln!(out, "# TYPE magcal_samples_ingested_total counter");
        let _ = writeln!(
            out,
            "magcal_samples_ingested_total {}",
            self.samples_ingested.load(Ordering::Relaxed)
        );
        let _ = writeln!(
            out,
            "# HELP magcal_jobs Calibration jobs in the database by status."
        );
        let _ = writeln!(out, "# TYPE magcal_jobs gauge");
        for status in ["queued", "running", "succeeded", "failed", "cancelled"] {
            let n = jobs_by_status
                .iter()
                .find(|(s, _)| s == status)
                .map_or(0, |(_, n)| *n);
            let _ = writeln!(out, "magcal_jobs{{status=\"{status}\"}} {n}");
        }
        let _ = writeln!(
            out,
            "# HELP magcal_job_duration_seconds Wall-clock time of jobs run by this process, from claim to outcome."
        );
        let _ = writeln!(out, "# TYPE magcal_job_duration_seconds histogram");
        for (outcome, h) in self.jobs.lock().unwrap_or_else(|p| p.into_inner()).iter() {
            for (i, le) in JOB_DURATION_BUCKETS_S.iter().enumerate() {
                let _ = writeln!(
                    out,
                    "magcal_job_duration_seconds_bucket{{outcome=\"{outcome}\",le=\"{le}\"}} {}",
                    h.counts[i]
                );
            }
            let _ = writeln!(
                out,
                "magcal_job_duration_seconds_bucket{{outcome=\"{outcome}\",le=\"+Inf\"}} {}",
                h.count
            );
            let _ = writeln!(
                out,
                "magcal_job_duration_seconds_sum{{outcome=\"{outcome}\"}} {}",
                h.sum
            );
            let _ = writeln!(
                out,
                "magcal_job_duration_seconds_count{{outcome=\"{outcome}\"}} {}",
                h.count
            );
        }
        let _ = writeln!(
            out,
            "# HELP magcal_http_requests_total HTTP requests by matched route, method and status."
        );
        let _ = writeln!(out, "# TYPE magcal_http_requests_total counter");
        for ((route, method, status), n) in
            self.http.lock().unwrap_or_else(|p| p.into_inner()).iter()
        {
            let route = route.replace('\\', "\\\\").replace('"', "\\\"");
            let _ = writeln!(
                out,
                "magcal_http_requests_total{{route=\"{route}\",method=\"{method}\",status=\"{status}\"}} {n}"
            );
        }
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
        let text = m.render(&[("queued".into(), 2)]);
        assert!(text.contains("magcal_samples_ingested_total 5\n"));
        assert!(text.contains("magcal_jobs{status=\"queued\"} 2\n"));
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
