//! Cron expressions of recalibration schedules and their due times, in UTC.
//!
//! A schedule's expression has the five standard fields (minute, hour, day of month, month,
//! day of week), read by the `croner` crate with seconds and years disallowed; a day of month
//! and a day of week that are both restricted match either (Vixie cron). Every instant is UTC:
//! a due time is a whole minute, as an [`Epoch`]. These functions are pure (no clock, no I/O):
//! the scheduler ([`super::scheduler`]) passes them the instants it reads from its clock.

#![warn(clippy::string_slice, clippy::indexing_slicing)]

use std::str::FromStr;

use chrono::{DateTime, Utc};
use croner::Cron;
use croner::parser::{CronParser, Seconds, Year};

use crate::time::{Epoch, NANOS_PER_SECOND};

/// Why a cron expression cannot be used, or a due time cannot be computed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CronError {
    /// The expression does not parse; `message` is the parser's.
    #[error("cron expression {expression:?}: {message}")]
    Invalid {
        /// The expression as given.
        expression: String,
        /// What the parser said.
        message: String,
    },
    /// The expression matches no instant after `after` (e.g. `0 0 30 2 *`, February 30).
    #[error("cron expression {expression:?} is never due after {after}")]
    NeverDue {
        /// The expression.
        expression: String,
        /// The instant searched from.
        after: Epoch,
    },
}

/// A parsed five-field cron expression, evaluated in UTC.
#[derive(Debug, Clone)]
pub struct CronSchedule {
    expression: String,
    cron: Cron,
}

impl FromStr for CronSchedule {
    type Err = CronError;

    /// Parses a five-field expression (leading and trailing blanks ignored).
    fn from_str(expression: &str) -> Result<Self, CronError> {
        let expression = expression.trim();
        // croner reads a leading `+` on the day of week as "day of month AND day of week". We
        // promise Vixie's OR, and an AND that can never hold (`4 3 3 * +3L`: the 3rd that is
        // the last Wednesday) sends croner's search on for seconds (a fuzz finding): refuse it.
        if expression
            .split_whitespace()
            .nth(4)
            .is_some_and(|dow| dow.contains('+'))
        {
            return Err(CronError::Invalid {
                expression: expression.to_string(),
                message: "the `+` (day of month AND day of week) modifier is not supported: a restricted day of month and day of week match either".to_string(),
            });
        }
        let parser = CronParser::builder()
            .seconds(Seconds::Disallowed)
            .year(Year::Disallowed)
            .build();
        let cron = parser.parse(expression).map_err(|e| CronError::Invalid {
            expression: expression.to_string(),
            message: e.to_string(),
        })?;
        Ok(Self {
            expression: expression.to_string(),
            cron,
        })
    }
}

impl CronSchedule {
    /// The expression as parsed (trimmed).
    pub fn expression(&self) -> &str {
        &self.expression
    }

    fn never(&self, after: Epoch) -> CronError {
        CronError::NeverDue {
            expression: self.expression.clone(),
            after,
        }
    }

    /// The first due time strictly after `after` (UTC).
    pub fn next_after(&self, after: Epoch) -> Result<Epoch, CronError> {
        let start = to_chrono(after).ok_or_else(|| self.never(after))?;
        self.cron
            .find_next_occurrence(&start, false)
            .ok()
            .and_then(from_chrono)
            .filter(|due| *due > after)
            .ok_or_else(|| self.never(after))
    }

    /// The latest due time at or before `until` (UTC), if any.
    pub fn latest_at_or_before(&self, until: Epoch) -> Option<Epoch> {
        let start = to_chrono(until)?;
        self.cron
            .find_previous_occurrence(&start, true)
            .ok()
            .and_then(from_chrono)
            .filter(|due| *due <= until)
    }

    /// The due times `d` with `after < d <= until`, ascending, but at most the latest `max` of
    /// them; and whether earlier ones were left out because of `max`.
    pub fn due_between(&self, after: Epoch, until: Epoch, max: usize) -> (Vec<Epoch>, bool) {
        let mut latest_first = Vec::new();
        let mut cursor = self.latest_at_or_before(until);
        while let Some(due) = cursor.filter(|d| *d > after) {
            if latest_first.len() == max {
                latest_first.reverse();
                return (latest_first, true);
            }
            latest_first.push(due);
            cursor = due
                .checked_add_ns(-1)
                .and_then(|before| self.latest_at_or_before(before));
        }
        latest_first.reverse();
        (latest_first, false)
    }
}

/// The first due time of `cron` strictly after `after` (UTC).
pub fn next_due(cron: &str, after: Epoch) -> Result<Epoch, CronError> {
    cron.parse::<CronSchedule>()?.next_after(after)
}

/// Every due time `d` of `cron` with `after < d <= until` (UTC), ascending.
pub fn due_times(cron: &str, after: Epoch, until: Epoch) -> Result<Vec<Epoch>, CronError> {
    let schedule = cron.parse::<CronSchedule>()?;
    let mut out = Vec::new();
    let mut cursor = after;
    while cursor < until {
        match schedule.next_after(cursor) {
            Ok(due) if due <= until => {
                out.push(due);
                cursor = due;
            }
            _ => break,
        }
    }
    Ok(out)
}

/// The instant as a chrono UTC date-time, truncated to the whole second (due times are whole
/// minutes, so `d > t` exactly when `d > floor(t)`, and `d <= t` exactly when `d <= floor(t)`).
fn to_chrono(t: Epoch) -> Option<DateTime<Utc>> {
    DateTime::from_timestamp(t.unix_ns().div_euclid(NANOS_PER_SECOND), 0)
}

fn from_chrono(t: DateTime<Utc>) -> Option<Epoch> {
    t.timestamp()
        .checked_mul(NANOS_PER_SECOND)
        .and_then(|ns| ns.checked_add(i64::from(t.timestamp_subsec_nanos())))
        .map(Epoch::from_unix_ns)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(s: &str) -> Epoch {
        Epoch::parse_rfc3339(s).unwrap()
    }

    #[test]
    fn hourly_is_due_at_the_next_whole_hour_strictly_after() {
        let c = "0 * * * *";
        assert_eq!(
            next_due(c, t("2026-06-01T10:15:00Z")).unwrap(),
            t("2026-06-01T11:00:00Z")
        );
        // Strictly after: a due time is not due again at its own instant...
        assert_eq!(
            next_due(c, t("2026-06-01T11:00:00Z")).unwrap(),
            t("2026-06-01T12:00:00Z")
        );
        // ...but one nanosecond before it, it is next.
        assert_eq!(
            next_due(c, t("2026-06-01T10:59:59.999999999Z")).unwrap(),
            t("2026-06-01T11:00:00Z")
        );
        assert_eq!(
            next_due(c, t("2026-12-31T23:30:00Z")).unwrap(),
            t("2027-01-01T00:00:00Z")
        );
    }

    #[test]
    fn daily_at_three_is_utc() {
        let c = "0 3 * * *";
        assert_eq!(
            next_due(c, t("2026-06-01T02:59:00Z")).unwrap(),
            t("2026-06-01T03:00:00Z")
        );
        assert_eq!(
            next_due(c, t("2026-06-01T03:00:00.5Z")).unwrap(),
            t("2026-06-02T03:00:00Z")
        );
        // An instant given with an offset is the same instant: 03:30+02:00 is 01:30Z.
        assert_eq!(
            next_due(c, t("2026-06-01T03:30:00+02:00")).unwrap(),
            t("2026-06-01T03:00:00Z")
        );
    }

    #[test]
    fn month_ends_and_leap_days() {
        // The 31st skips months without one.
        assert_eq!(
            next_due("0 0 31 * *", t("2026-04-01T00:00:00Z")).unwrap(),
            t("2026-05-31T00:00:00Z")
        );
        // `L`: the last day of the month, whatever its length.
        let last = due_times(
            "0 12 L * *",
            t("2026-01-01T00:00:00Z"),
            t("2026-04-30T23:59:59Z"),
        )
        .unwrap();
        assert_eq!(
            last,
            vec![
                t("2026-01-31T12:00:00Z"),
                t("2026-02-28T12:00:00Z"),
                t("2026-03-31T12:00:00Z"),
                t("2026-04-30T12:00:00Z"),
            ]
        );
        // February 29 only in leap years.
        assert_eq!(
            next_due("0 0 29 2 *", t("2026-03-01T00:00:00Z")).unwrap(),
            t("2028-02-29T00:00:00Z")
        );
    }

    #[test]
    fn day_of_month_or_day_of_week() {
        // 2026-06-01 is a Monday; "the 15th or any Monday" (Vixie cron's OR).
        let due = due_times(
            "0 0 15 * 1",
            t("2026-06-01T00:00:00Z"),
            t("2026-06-16T00:00:00Z"),
        )
        .unwrap();
        assert_eq!(
            due,
            vec![t("2026-06-08T00:00:00Z"), t("2026-06-15T00:00:00Z"),]
        );
    }

    #[test]
    fn due_times_exclude_after_and_include_until() {
        let due = due_times(
            "0 * * * *",
            t("2026-06-01T00:00:00Z"),
            t("2026-06-01T03:00:00Z"),
        )
        .unwrap();
        assert_eq!(
            due,
            vec![
                t("2026-06-01T01:00:00Z"),
                t("2026-06-01T02:00:00Z"),
                t("2026-06-01T03:00:00Z"),
            ]
        );
        assert!(
            due_times(
                "0 * * * *",
                t("2026-06-01T00:00:00Z"),
                t("2026-06-01T00:59:59Z")
            )
            .unwrap()
            .is_empty()
        );
    }

    #[test]
    fn due_between_keeps_the_latest_and_agrees_with_due_times() {
        let s: CronSchedule = "*/15 * * * *".parse().unwrap();
        let (after, until) = (t("2026-06-01T00:05:00Z"), t("2026-06-01T02:00:00Z"));
        let all = due_times(s.expression(), after, until).unwrap();
        assert_eq!(all.len(), 8, "{all:?}");
        assert_eq!(s.due_between(after, until, 100), (all.clone(), false));
        assert_eq!(s.due_between(after, until, 8), (all.clone(), false));
        assert_eq!(s.due_between(after, until, 3), (all[5..].to_vec(), true));
        assert_eq!(s.due_between(until, until, 3), (vec![], false));
        assert_eq!(
            s.latest_at_or_before(t("2026-06-01T00:29:59.9Z")),
            Some(t("2026-06-01T00:15:00Z"))
        );
    }

    #[test]
    fn invalid_expressions_are_rejected_with_the_parser_message() {
        for bad in [
            "",
            "not a cron",
            "61 * * * *",
            "* 24 * * *",
            "* * * *",
            "0 0 3 * * *",
            "0 3 * * * 2027",
            "0 0 32 * *",
        ] {
            match bad.parse::<CronSchedule>() {
                Err(CronError::Invalid {
                    expression,
                    message,
                }) => {
                    assert_eq!(expression, bad.trim());
                    assert!(!message.is_empty());
                }
                other => panic!("{bad:?} accepted: {other:?}"),
            }
        }
        let e = next_due("61 * * * *", t("2026-06-01T00:00:00Z")).unwrap_err();
        assert!(e.to_string().contains("61 * * * *"), "{e}");
    }

    #[test]
    fn an_expression_that_never_matches_is_never_due() {
        let never: CronSchedule = "0 0 30 2 *".parse().unwrap();
        assert_eq!(never.latest_at_or_before(t("2026-06-01T00:00:00Z")), None);
        let e = next_due("0 0 30 2 *", t("2026-06-01T00:00:00Z")).unwrap_err();
        assert!(matches!(e, CronError::NeverDue { .. }), "{e:?}");
        assert!(
            due_times(
                "0 0 30 2 *",
                t("2026-06-01T00:00:00Z"),
                t("2030-06-01T00:00:00Z")
            )
            .unwrap()
            .is_empty()
        );
    }

    #[test]
    fn beyond_the_epoch_range_is_never_due_not_a_panic() {
        // Epoch ends in 2262; a due time after that cannot be represented.
        let late = Epoch::from_unix_ns(i64::MAX - 1);
        let s: CronSchedule = "0 0 1 1 *".parse().unwrap();
        assert!(s.next_after(late).is_err());
    }

    #[test]
    fn the_and_modifier_is_refused_quickly() {
        // Found by the cron fuzz target: croner searched for more than 10 s.
        let err = "4 3 3 * +3L".parse::<CronSchedule>().unwrap_err();
        assert!(err.to_string().contains("not supported"), "{err}");
        assert!("0 3 * * 1-5".parse::<CronSchedule>().is_ok());
    }
}
