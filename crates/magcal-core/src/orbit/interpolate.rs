//! Interpolation of tabulated states: Lagrange, Hermite and linear.
//!
//! A [`Segment`] is one run of states in one frame (an OEM segment, or a state-vector CSV).
//! Positions are interpolated in that frame and rotated to ITRF afterwards ([`super::frames`]):
//! inertial motion is smooth, whereas ITRF positions carry the Earth's rotation and need more
//! points for the same accuracy. Abscissae are SI seconds on the TAI scale, so a leap second
//! between two states is counted.
//!
//! * **Lagrange of degree n** uses the n + 1 states nearest the instant: the window is centred
//!   on the interval holding the instant and shifted inwards at the ends of the segment.
//! * **Hermite of degree n** uses positions and velocities of ⌈(n + 1)/2⌉ states (at least 2),
//!   so that the polynomial has the declared degree (each state gives two conditions).
//! * **Linear** is Lagrange of degree 1.
//!
//! A declared degree that needs more states than the segment holds is not rejected: the
//! segment is interpolated with all its states, and [`Segment::degree_note`] says so (the
//! ephemeris reports it in its notes). Extrapolation is never done: the caller checks the
//! usable span first.

use super::frames::Frame;
use crate::timescale::TaiInstant;

/// How a segment is interpolated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Lagrange polynomial of the given degree through positions.
    Lagrange {
        /// Polynomial degree; the window has `degree + 1` states.
        degree: usize,
    },
    /// Hermite polynomial of the given degree through positions and velocities.
    Hermite {
        /// Polynomial degree; the window has ⌈(degree + 1)/2⌉ states.
        degree: usize,
    },
    /// Straight line between the two bracketing states.
    Linear,
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Lagrange { degree } => write!(f, "Lagrange interpolation of degree {degree}"),
            Self::Hermite { degree } => write!(f, "Hermite interpolation of degree {degree}"),
            Self::Linear => f.write_str("linear interpolation"),
        }
    }
}

impl Method {
    /// The number of states the method wants in its window.
    pub fn window(self) -> usize {
        match self {
            Self::Lagrange { degree } => degree.saturating_add(1),
            Self::Hermite { degree } => degree.saturating_add(2).div_euclid(2).max(2),
            Self::Linear => 2,
        }
    }

    /// Whether the method needs velocities.
    pub fn needs_velocities(self) -> bool {
        matches!(self, Self::Hermite { .. })
    }
}

/// One tabulated state: position (km) and optionally velocity (km/s) in the segment's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    /// The instant of the state.
    pub tai: TaiInstant,
    /// Position, km, in the segment's frame.
    pub position_km: [f64; 3],
    /// Velocity, km/s, in the segment's frame, when the source has it.
    pub velocity_km_s: Option<[f64; 3]>,
}

/// A run of states in one frame with one interpolation method and a usable span.
#[derive(Debug, Clone)]
pub struct Segment {
    frame: Frame,
    method: Method,
    times: Vec<i64>,
    states: Vec<State>,
    usable: (TaiInstant, TaiInstant),
    /// Lagrange only: barycentric weights of every window, `window × (states − window + 1)`.
    weights: Vec<f64>,
}

/// Why a run of states cannot form a segment.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SegmentError {
    /// Fewer than two states.
    #[error("a segment needs at least 2 states to interpolate, found {0}")]
    TooFewStates(usize),
    /// State `index` is not later than the one before it.
    #[error("state {index} is not later than the state before it")]
    NotIncreasing {
        /// 0-based index of the offending state.
        index: usize,
    },
    /// Hermite interpolation was asked for but state `index` has no velocity.
    #[error("Hermite interpolation needs velocities, state {index} has none")]
    MissingVelocity {
        /// 0-based index of the offending state.
        index: usize,
    },
    /// The usable span does not overlap the states.
    #[error("the usable span does not overlap the states")]
    EmptySpan,
}

impl Segment {
    /// A segment from states in strictly increasing time order. The usable span is
    /// `usable` (or the whole run) intersected with the first and last state.
    pub fn new(
        frame: Frame,
        method: Method,
        states: Vec<State>,
        usable: Option<(TaiInstant, TaiInstant)>,
    ) -> Result<Self, SegmentError> {
        let (Some(first), Some(last)) = (states.first(), states.last()) else {
            return Err(SegmentError::TooFewStates(0));
        };
        if states.len() < 2 {
            return Err(SegmentError::TooFewStates(states.len()));
        }
        if let Some(index) = (1..states.len()).find(|&i| states[i].tai <= states[i - 1].tai) {
            return Err(SegmentError::NotIncreasing { index });
        }
        if method.needs_velocities()
            && let Some(index) = states.iter().position(|s| s.velocity_km_s.is_none())
        {
            return Err(SegmentError::MissingVelocity { index });
        }
        let (from, to) = usable.unwrap_or((first.tai, last.tai));
        let usable = (from.max(first.tai), to.min(last.tai));
        if usable.0 > usable.1 {
            return Err(SegmentError::EmptySpan);
        }
        let times: Vec<i64> = states.iter().map(|s| s.tai.tai_ns()).collect();
        let weights = match method {
            Method::Hermite { .. } => Vec::new(),
            _ => barycentric_weights(&times, method.window().min(times.len())),
        };
        Ok(Self {
            frame,
            method,
            times,
            states,
            usable,
            weights,
        })
    }

    /// The frame positions are interpolated in.
    pub fn frame(&self) -> Frame {
        self.frame
    }

    /// The interpolation method.
    pub fn method(&self) -> Method {
        self.method
    }

    /// The states.
    pub fn states(&self) -> &[State] {
        &self.states
    }

    /// First and last instant that may be interpolated.
    pub fn usable(&self) -> (TaiInstant, TaiInstant) {
        self.usable
    }

    /// Whether `t` is inside the usable span.
    pub fn covers(&self, t: TaiInstant) -> bool {
        self.usable.0 <= t && t <= self.usable.1
    }

    /// When the method wants more states than the segment has: a sentence saying what is done
    /// instead.
    pub fn degree_note(&self) -> Option<String> {
        let want = self.method.window();
        let have = self.states.len();
        (want > have).then(|| {
            let used = match self.method {
                Method::Hermite { .. } => 2 * have - 1,
                _ => have - 1,
            };
            format!(
                "{} needs {want} states but the segment has {have}: interpolating with all {have} (degree {used})",
                self.method
            )
        })
    }

    /// The interpolated position (km, segment frame) at `t`, which must be in the usable span.
    /// `hint` is the interval index found last time (a walk over sorted instants reuses it).
    pub fn position_km(&self, t: TaiInstant, hint: &mut usize) -> [f64; 3] {
        let n = self.times.len();
        let ns = t.tai_ns();
        // Interval index i with times[i] <= t < times[i+1] (clamped to the last interval).
        let ok =
            |i: usize| i + 1 < n && self.times[i] <= ns && (ns < self.times[i + 1] || i + 2 == n);
        let i = if ok(*hint) {
            *hint
        } else if ok(hint.wrapping_add(1)) {
            *hint + 1
        } else {
            self.times
                .partition_point(|&x| x <= ns)
                .saturating_sub(1)
                .min(n - 2)
        };
        *hint = i;
        let k = self.method.window().min(n);
        let start = (i + 1).saturating_sub(k.div_ceil(2)).min(n - k);
        let window = &self.states[start..start + k];
        match self.method {
            Method::Hermite { .. } => hermite(window, t),
            _ => match self.weights.get(start * k..start * k + k) {
                Some(w) => barycentric(window, w, t),
                // Not reached (the table covers every window); computed afresh if it were.
                None => barycentric(
                    window,
                    &barycentric_weights(&self.times[start..start + k], k),
                    t,
                ),
            },
        }
    }
}

/// Barycentric weights `w_j = 1 / Π_{m≠j} (t_j − t_m)` (seconds) of every window of `k`
/// consecutive instants, window after window.
fn barycentric_weights(times: &[i64], k: usize) -> Vec<f64> {
    let starts = times.len() + 1 - k;
    let mut out = Vec::with_capacity(starts * k);
    for start in 0..starts {
        let window = &times[start..start + k];
        for (j, &tj) in window.iter().enumerate() {
            let product: f64 = window
                .iter()
                .enumerate()
                .filter(|&(m, _)| m != j)
                .map(|(_, &tm)| tj.saturating_sub(tm) as f64 * 1e-9)
                .product();
            out.push(1.0 / product);
        }
    }
    out
}

/// Lagrange interpolation in barycentric form with precomputed weights: one division per
/// state, and exactly the tabulated value at a tabulated instant.
fn barycentric(window: &[State], weights: &[f64], t: TaiInstant) -> [f64; 3] {
    let mut num = [0.0; 3];
    let mut den = 0.0;
    for (state, &w) in window.iter().zip(weights) {
        let d = t.seconds_since(state.tai);
        if d == 0.0 {
            return state.position_km;
        }
        let c = w / d;
        den += c;
        for (n, p) in num.iter_mut().zip(state.position_km) {
            *n += c * p;
        }
    }
    num.map(|n| n / den)
}

/// Calls `f` with the abscissae of `window` relative to `t` (seconds), without allocating
/// for the usual window sizes.
fn with_abscissae<R>(window: &[State], t: TaiInstant, f: impl FnOnce(&[f64]) -> R) -> R {
    const STACK: usize = 32;
    if window.len() <= STACK {
        let mut x = [0.0; STACK];
        for (xi, s) in x.iter_mut().zip(window) {
            *xi = s.tai.seconds_since(t);
        }
        f(&x[..window.len()])
    } else {
        let x: Vec<f64> = window.iter().map(|s| s.tai.seconds_since(t)).collect();
        f(&x)
    }
}

/// Hermite interpolation through positions and velocities of `window`, evaluated at `t`.
fn hermite(window: &[State], t: TaiInstant) -> [f64; 3] {
    with_abscissae(window, t, |x| hermite_at_zero(window, x))
}

fn hermite_at_zero(window: &[State], x: &[f64]) -> [f64; 3] {
    let mut out = [0.0; 3];
    for (j, state) in window.iter().enumerate() {
        // L_j(0) and L_j'(x_j) for the Lagrange basis on the window's abscissae.
        let (mut num, mut den, mut slope) = (1.0, 1.0, 0.0);
        for (m, &xm) in x.iter().enumerate() {
            if m != j {
                num *= -xm;
                den *= x[j] - xm;
                slope += 1.0 / (x[j] - xm);
            }
        }
        let basis = num / den;
        let l2 = basis * basis;
        // At the evaluation point 0, (0 - x_j) = -x_j.
        let h = (1.0 + 2.0 * x[j] * slope) * l2;
        let g = -x[j] * l2;
        let v = state.velocity_km_s.unwrap_or([0.0; 3]);
        for c in 0..3 {
            out[c] += h * state.position_km[c] + g * v[c];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(t_s: f64, p: [f64; 3], v: [f64; 3]) -> State {
        State {
            tai: TaiInstant::from_tai_ns((t_s * 1e9) as i64),
            position_km: p,
            velocity_km_s: Some(v),
        }
    }

    /// A cubic in time is reproduced exactly by Lagrange of degree 3 and Hermite of degree 3.
    #[test]
    fn polynomials_are_reproduced() {
        let f = |t: f64| [t * t * t - 2.0 * t, 0.5 * t * t, 3.0 - t];
        let df = |t: f64| [3.0 * t * t - 2.0, t, -1.0];
        let states: Vec<State> = (0..6)
            .map(|i| {
                state(
                    f64::from(i) * 10.0,
                    f(f64::from(i) * 10.0),
                    df(f64::from(i) * 10.0),
                )
            })
            .collect();
        for method in [
            Method::Lagrange { degree: 3 },
            Method::Hermite { degree: 3 },
        ] {
            let seg = Segment::new(Frame::Gcrf, method, states.clone(), None).unwrap();
            let mut hint = 0;
            for t in [0.0, 3.0, 17.5, 25.0, 44.0, 50.0] {
                let got = seg.position_km(TaiInstant::from_tai_ns((t * 1e9) as i64), &mut hint);
                let want = f(t);
                for c in 0..3 {
                    assert!((got[c] - want[c]).abs() < 1e-9, "{method:?} t={t}: {got:?}");
                }
            }
        }
        let linear = Segment::new(Frame::Gcrf, Method::Linear, states, None).unwrap();
        let got = linear.position_km(TaiInstant::from_tai_ns(5_000_000_000), &mut 0);
        assert!((got[2] - 0.5 * (f(0.0)[2] + f(10.0)[2])).abs() < 1e-12);
    }

    #[test]
    fn windows_and_notes() {
        assert_eq!(Method::Lagrange { degree: 7 }.window(), 8);
        assert_eq!(Method::Hermite { degree: 7 }.window(), 4);
        assert_eq!(Method::Hermite { degree: 1 }.window(), 2);
        let states: Vec<State> = (0..3)
            .map(|i| state(f64::from(i), [0.0; 3], [0.0; 3]))
            .collect();
        let seg = Segment::new(Frame::Gcrf, Method::Lagrange { degree: 7 }, states, None).unwrap();
        let note = seg.degree_note().unwrap();
        assert!(
            note.contains(
                "Lagrange interpolation of degree 7 needs 8 states but the segment has 3"
            ),
            "{note}"
        );
    }

    #[test]
    fn bad_segments_are_rejected() {
        let s = |t| state(t, [0.0; 3], [0.0; 3]);
        assert_eq!(
            Segment::new(Frame::Gcrf, Method::Linear, vec![s(0.0)], None).unwrap_err(),
            SegmentError::TooFewStates(1)
        );
        assert_eq!(
            Segment::new(Frame::Gcrf, Method::Linear, vec![s(0.0), s(0.0)], None).unwrap_err(),
            SegmentError::NotIncreasing { index: 1 }
        );
        let mut no_v = s(1.0);
        no_v.velocity_km_s = None;
        assert_eq!(
            Segment::new(
                Frame::Gcrf,
                Method::Hermite { degree: 3 },
                vec![s(0.0), no_v],
                None
            )
            .unwrap_err(),
            SegmentError::MissingVelocity { index: 1 }
        );
    }
}
