//! Stage between `read` and `odometry`: makes the encoder stream fit to
//! integrate. Orders the samples by time (MCAP allows messages out of order
//! across chunks), drops duplicates, unwraps counters that wrap, and flags
//! jumps no robot makes (a counter reset, a glitch) so that they are not
//! integrated. Everything it drops or flags is counted.
//!
//! In: [`EncoderSample`]s in file order. Out: [`EncoderSample`]s in time
//! order with cumulative (unwrapped, glitch-free) counts, and [`CleanStats`].

use std::collections::VecDeque;

use crate::{odometry::tick_delta, samples::EncoderSample};

/// Options of the cleaning.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CleanOptions {
    /// How far back in time a sample may arrive and still be put in order, ns.
    pub reorder_window_ns: i64,
    /// Wheel speed above which a step is a glitch, m/s.
    pub max_wheel_speed_mps: f64,
    /// Distance per count of the faster-counting wheel, m.
    pub m_per_tick: f64,
    /// Width of the counters in bits, when they wrap.
    pub counter_bits: Option<u32>,
}

impl CleanOptions {
    /// Default window (0.5 s) and speed limit (5 m/s) for counts of `m_per_tick`.
    pub fn new(m_per_tick: f64, counter_bits: Option<u32>) -> Self {
        Self {
            reorder_window_ns: 500_000_000,
            max_wheel_speed_mps: 5.0,
            m_per_tick,
            counter_bits,
        }
    }
}

/// A step that was not integrated.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Glitch {
    /// Time of the sample after the jump, ns.
    pub time_ns: i64,
    /// The jump of the left count.
    pub left_ticks: i64,
    /// The jump of the right count.
    pub right_ticks: i64,
}

/// What cleaning dropped or flagged.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CleanStats {
    /// Samples that arrived after a later one and were put in order.
    pub reordered: u64,
    /// Samples repeated with the same time and counts, dropped.
    pub duplicates: u64,
    /// Samples with the time of another but other counts, dropped.
    pub conflicting: u64,
    /// Samples that arrived later than the reorder window allows, dropped.
    pub too_late: u64,
    /// Steps faster than any robot: not integrated.
    pub glitches: u64,
    /// The first few of those.
    pub first_glitches: Vec<Glitch>,
}

impl CleanStats {
    /// Whether anything was dropped or flagged (reordering loses nothing).
    pub fn lost_something(&self) -> bool {
        self.duplicates + self.conflicting + self.too_late + self.glitches > 0
    }

    /// Each kind of problem, for warnings.
    pub fn problems(&self) -> Vec<CleanProblem> {
        let counted = [
            (
                self.reordered,
                CleanProblem::Reordered as fn(u64) -> CleanProblem,
            ),
            (self.duplicates, CleanProblem::Duplicates),
            (self.conflicting, CleanProblem::Conflicting),
            (self.too_late, CleanProblem::TooLate),
        ];
        let mut out: Vec<CleanProblem> = counted
            .into_iter()
            .filter(|(n, _)| *n > 0)
            .map(|(n, problem)| problem(n))
            .collect();
        if self.glitches > 0 {
            out.push(CleanProblem::Glitches {
                count: self.glitches,
                first: self.first_glitches.clone(),
            });
        }
        out
    }
}

/// A kind of problem cleaning met, with how many samples it touched.
#[derive(Debug, Clone, PartialEq)]
pub enum CleanProblem {
    /// Samples out of order, put in order.
    Reordered(u64),
    /// Duplicates, dropped.
    Duplicates(u64),
    /// Samples with another's time but other counts, dropped.
    Conflicting(u64),
    /// Samples too late to be put in order, dropped.
    TooLate(u64),
    /// Steps faster than any robot, not integrated.
    Glitches {
        /// How many.
        count: u64,
        /// The first few.
        first: Vec<Glitch>,
    },
}

impl CleanProblem {
    /// The stable code of the problem.
    pub fn code(&self) -> &'static str {
        match self {
            CleanProblem::Reordered(_) => "encoders_reordered",
            CleanProblem::Duplicates(_) => "encoder_duplicates",
            CleanProblem::Conflicting(_) => "encoder_conflicts",
            CleanProblem::TooLate(_) => "encoders_too_late",
            CleanProblem::Glitches { .. } => "encoder_glitches",
        }
    }
}

impl std::fmt::Display for CleanProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (n, what) = match self {
            CleanProblem::Reordered(n) => (n, "arrived out of order and were put in order"),
            CleanProblem::Duplicates(n) => (n, "were duplicates and were dropped"),
            CleanProblem::Conflicting(n) => (
                n,
                "had the time of another sample but other counts and were dropped",
            ),
            CleanProblem::TooLate(n) => (n, "arrived too late to be put in order and were dropped"),
            CleanProblem::Glitches { count, first } => {
                let times: Vec<String> = first
                    .iter()
                    .map(|g| {
                        format!(
                            "{:.3} s ({:+}, {:+} counts)",
                            g.time_ns as f64 * 1e-9,
                            g.left_ticks,
                            g.right_ticks
                        )
                    })
                    .collect();
                return write!(
                    f,
                    "{count} encoder steps faster than any robot (a counter reset or a glitch) were not integrated, at {}",
                    times.join(", ")
                );
            }
        };
        write!(f, "{n} encoder samples {what}")
    }
}

/// Orders, deduplicates, unwraps and de-glitches encoder samples, one at a time.
#[derive(Debug)]
pub struct EncoderCleaner {
    options: CleanOptions,
    /// Samples not yet released, by time.
    pending: VecDeque<EncoderSample>,
    newest_ns: i64,
    released_ns: i64,
    last_raw: Option<EncoderSample>,
    last_out: Option<EncoderSample>,
    stats: CleanStats,
}

/// Glitches listed by time in the stats.
const LISTED_GLITCHES: usize = 5;

impl EncoderCleaner {
    /// A cleaner with `options`.
    pub fn new(options: CleanOptions) -> Self {
        Self {
            options,
            pending: VecDeque::new(),
            newest_ns: i64::MIN,
            released_ns: i64::MIN,
            last_raw: None,
            last_out: None,
            stats: CleanStats::default(),
        }
    }

    /// Takes the next sample in file order; returns the samples now ready, in time order.
    pub fn push(&mut self, sample: EncoderSample) -> Vec<EncoderSample> {
        if sample.time_ns <= self.released_ns {
            let same = self.last_raw.filter(|s| s.time_ns == sample.time_ns);
            match same {
                Some(s) if s == sample => self.stats.duplicates += 1,
                Some(_) => self.stats.conflicting += 1,
                None => self.stats.too_late += 1,
            }
            return Vec::new();
        }
        if sample.time_ns < self.newest_ns {
            self.stats.reordered += 1;
        }
        // Usually in order: the place is at the back.
        let at = self
            .pending
            .iter()
            .rposition(|s| s.time_ns <= sample.time_ns)
            .map_or(0, |i| i + 1);
        match at.checked_sub(1).map(|i| self.pending[i]) {
            Some(existing) if existing.time_ns == sample.time_ns => {
                if existing == sample {
                    self.stats.duplicates += 1;
                } else {
                    self.stats.conflicting += 1;
                }
            }
            _ => self.pending.insert(at, sample),
        }
        self.newest_ns = self.newest_ns.max(sample.time_ns);
        let horizon = self
            .newest_ns
            .saturating_sub(self.options.reorder_window_ns);
        let mut ready = Vec::new();
        while let Some(front) = self
            .pending
            .front()
            .copied()
            .filter(|s| s.time_ns <= horizon)
        {
            self.pending.pop_front();
            ready.push(self.release(front));
        }
        ready
    }

    /// Ends the stream: the samples still held, in time order, and the stats.
    pub fn finish(mut self) -> (Vec<EncoderSample>, CleanStats) {
        let rest = std::mem::take(&mut self.pending);
        let out = rest.into_iter().map(|s| self.release(s)).collect();
        (out, self.stats)
    }

    /// The stats so far.
    pub fn stats(&self) -> &CleanStats {
        &self.stats
    }

    fn release(&mut self, raw: EncoderSample) -> EncoderSample {
        self.released_ns = raw.time_ns;
        let out = match (self.last_raw, self.last_out) {
            (Some(prev_raw), Some(prev_out)) => {
                let bits = self.options.counter_bits;
                let dl = tick_delta(prev_raw.left_ticks, raw.left_ticks, bits);
                let dr = tick_delta(prev_raw.right_ticks, raw.right_ticks, bits);
                let dt_s = (raw.time_ns - prev_raw.time_ns) as f64 * 1e-9;
                let speed = dl.unsigned_abs().max(dr.unsigned_abs()) as f64
                    * self.options.m_per_tick
                    / dt_s;
                let (dl, dr) = if speed > self.options.max_wheel_speed_mps {
                    self.stats.glitches += 1;
                    if self.stats.first_glitches.len() < LISTED_GLITCHES {
                        self.stats.first_glitches.push(Glitch {
                            time_ns: raw.time_ns,
                            left_ticks: dl,
                            right_ticks: dr,
                        });
                    }
                    (0, 0)
                } else {
                    (dl, dr)
                };
                EncoderSample {
                    time_ns: raw.time_ns,
                    left_ticks: prev_out.left_ticks.wrapping_add(dl),
                    right_ticks: prev_out.right_ticks.wrapping_add(dr),
                }
            }
            _ => raw,
        };
        self.last_raw = Some(raw);
        self.last_out = Some(out);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(t: i64, l: i64, r: i64) -> EncoderSample {
        EncoderSample {
            time_ns: t * 10_000_000,
            left_ticks: l,
            right_ticks: r,
        }
    }

    fn clean(samples: &[EncoderSample], options: CleanOptions) -> (Vec<EncoderSample>, CleanStats) {
        let mut cleaner = EncoderCleaner::new(options);
        let mut out: Vec<_> = samples.iter().flat_map(|x| cleaner.push(*x)).collect();
        let (rest, stats) = cleaner.finish();
        out.extend(rest);
        (out, stats)
    }

    fn options() -> CleanOptions {
        CleanOptions::new(1e-4, None)
    }

    #[test]
    fn orders_samples_and_drops_duplicates_counting_both() {
        let input = [
            s(0, 0, 0),
            s(2, 20, 20),
            s(1, 10, 10),
            s(2, 20, 20),
            s(3, 30, 30),
            s(3, 31, 31),
        ];
        let (out, stats) = clean(&input, options());
        assert_eq!(out, [s(0, 0, 0), s(1, 10, 10), s(2, 20, 20), s(3, 30, 30)]);
        assert_eq!(
            (stats.reordered, stats.duplicates, stats.conflicting),
            (1, 1, 1)
        );
        assert!(stats.lost_something());
    }

    #[test]
    fn samples_later_than_the_window_are_dropped() {
        let options = CleanOptions {
            reorder_window_ns: 20_000_000,
            ..options()
        };
        let input = [
            s(0, 0, 0),
            s(1, 1, 1),
            s(2, 2, 2),
            s(3, 3, 3),
            s(4, 4, 4),
            s(1, 9, 9),
        ];
        let (out, stats) = clean(&input, options);
        assert_eq!(out.len(), 5);
        assert_eq!(stats.too_late, 1);
    }

    #[test]
    fn unwraps_counters_and_skips_glitches() {
        let options = CleanOptions {
            counter_bits: Some(8),
            ..options()
        };
        // 250 -> 4 wraps (+10); then a reset to 0 is a jump of -14 counts in
        // 10 ms: 0.14 m/s, plausible; a jump of +120 is 1.2 m/s, fine; raise
        // the limit test with a tiny speed limit instead.
        let input = [s(0, 250, 250), s(1, 4, 4), s(2, 14, 14)];
        let (out, stats) = clean(&input, options);
        assert_eq!(out, [s(0, 250, 250), s(1, 260, 260), s(2, 270, 270)]);
        assert_eq!(stats.glitches, 0);
        let strict = CleanOptions {
            max_wheel_speed_mps: 0.05,
            ..options
        };
        let input = [s(0, 0, 0), s(1, 2, 2), s(2, 100, 3), s(3, 102, 5)];
        let (out, stats) = clean(&input, strict);
        assert_eq!(out, [s(0, 0, 0), s(1, 2, 2), s(2, 2, 2), s(3, 4, 4)]);
        assert_eq!(stats.glitches, 1);
        assert_eq!(stats.first_glitches[0].left_ticks, 98);
        assert!(
            stats.problems()[0].to_string().contains("not integrated"),
            "{:?}",
            stats.problems()
        );
    }

    #[test]
    fn a_stream_in_order_comes_out_unchanged_whatever_the_window() {
        let input: Vec<_> = (0..100).map(|i| s(i, 3 * i, 2 * i)).collect();
        for window in [0, 30_000_000, 10_000_000_000] {
            let (out, stats) = clean(
                &input,
                CleanOptions {
                    reorder_window_ns: window,
                    ..options()
                },
            );
            assert_eq!(out, input);
            assert_eq!(stats, CleanStats::default());
        }
    }
}
