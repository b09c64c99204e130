//! The pieces a lap is made of: rests (runs of unchanged counts, found
//! incrementally), the movements between them, and the legs and turns of a
//! movement as the nominal odometry sees them.
//!
//! In: encoder samples. Out: [`Stillness`]es, [`Movement`]s and their
//! [`Primitive`]s.

use nalgebra::{Translation2, UnitComplex};

use super::Settled;
use crate::{
    math::{Pose2, small_sin_cos},
    odometry::OdometryParams,
    samples::EncoderSample,
};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Kind {
    Leg,
    Turn,
}

/// A run of intervals of one kind of motion.
#[derive(Debug, Clone, Copy)]
pub(super) struct Primitive {
    pub(super) kind: Kind,
    pub(super) distance_m: f64,
    pub(super) turn_rad: f64,
}

pub(super) fn same_counts(a: &EncoderSample, b: &EncoderSample) -> bool {
    a.left_ticks == b.left_ticks && a.right_ticks == b.right_ticks
}

/// Appends `samples` to `to`, leaving out a first sample that repeats
/// `to`'s last.
pub(super) fn append(to: &mut Vec<EncoderSample>, samples: &[EncoderSample]) {
    let skip = match (to.last(), samples.first()) {
        (Some(a), Some(b)) => usize::from(a.time_ns == b.time_ns),
        _ => 0,
    };
    to.extend_from_slice(&samples[skip..]);
}

/// Most samples a stillness keeps. Only a wheel that dithers at rest for
/// long reaches it (runs of equal counts are kept by their ends); the
/// samples in its middle are then merged into one step, which keeps the
/// counts across it exact.
pub(super) const MAX_STILL_SAMPLES: usize = 1 << 16;

/// The robot at rest (every wheel within its jitter), sample by sample.
#[derive(Debug, Clone)]
pub(super) struct Stillness {
    /// Where it began: the motion before it came to a halt, or the stream began.
    pub(super) since: EncoderSample,
    /// Its samples from where it began (or from the end of the movement it
    /// ended); of a run of equal counts only the first and the last.
    pub(super) samples: Vec<EncoderSample>,
    /// Whether `samples[0]` is the stream's first sample (nothing is known
    /// before it, so motion may start there).
    pub(super) from_stream_start: bool,
    /// How long a run of equal counts must last to count as standing still, ns.
    pub(super) settle_ns: i64,
    /// The runs of equal counts, as (first, last) indices into `samples`.
    pub(super) runs: Vec<(usize, usize)>,
    /// The first and the latest of `runs` that lasted `settle_ns`.
    pub(super) first_long: Option<usize>,
    pub(super) latest_long: Option<usize>,
}

impl Stillness {
    pub(super) fn new(first: EncoderSample, from_stream_start: bool, settle_ns: i64) -> Self {
        let mut still = Self {
            since: first,
            samples: vec![first],
            from_stream_start,
            settle_ns,
            runs: Vec::new(),
            first_long: None,
            latest_long: None,
        };
        still.index_runs();
        still
    }

    pub(super) fn push(&mut self, sample: EncoderSample) {
        let n = self.samples.len();
        if n >= 2
            && same_counts(&self.samples[n - 2], &self.samples[n - 1])
            && same_counts(&self.samples[n - 1], &sample)
        {
            self.samples[n - 1] = sample;
        } else {
            self.samples.push(sample);
        }
        if self.samples.len() > MAX_STILL_SAMPLES {
            self.samples
                .drain(1..self.samples.len() - MAX_STILL_SAMPLES / 2);
            self.from_stream_start = false;
            self.index_runs();
            return;
        }
        let last = self.samples.len() - 1;
        self.extend_runs(last);
    }

    /// Files sample `i`, the last, into the runs.
    pub(super) fn extend_runs(&mut self, i: usize) {
        match self.runs.last_mut() {
            Some(run) if same_counts(&self.samples[run.1], &self.samples[i]) => run.1 = i,
            _ => self.runs.push((i, i)),
        }
        let k = self.runs.len() - 1;
        if self.lasts(self.runs[k]) {
            self.first_long.get_or_insert(k);
            self.latest_long = Some(k);
        }
    }

    /// Finds the runs of `samples` afresh.
    pub(super) fn index_runs(&mut self) {
        self.runs.clear();
        self.first_long = None;
        self.latest_long = None;
        for i in 0..self.samples.len() {
            self.extend_runs(i);
        }
    }

    /// Drops the samples before `first`, which the movement before took.
    pub(super) fn drop_before(&mut self, first: usize) {
        if first > 0 {
            self.samples.drain(..first);
            self.index_runs();
        }
    }

    pub(super) fn lasts(&self, (first, last): (usize, usize)) -> bool {
        self.samples[last].time_ns - self.samples[first].time_ns >= self.settle_ns
    }

    /// Where motion that follows starts: the last sample of the latest run
    /// of equal counts that lasted the settle time (or of the stream's first
    /// run); or, when the counts never stood still that long, where the
    /// stillness began; and whether they stood still that long.
    pub(super) fn start_index(&self) -> (usize, bool) {
        match self.latest_long {
            Some(k) => (self.runs[k].1, true),
            None if self.from_stream_start => (self.runs[0].1, false),
            None => (0, false),
        }
    }

    /// Where the motion before ends: the first sample of the first run of
    /// equal counts that lasted the settle time, if there is one yet; at the
    /// stream's end the last run counts too (nothing is known after it).
    pub(super) fn end_index(&self, stream_ended: bool) -> Option<usize> {
        self.first_long
            .map(|k| self.runs[k].0)
            .or_else(|| stream_ended.then(|| self.runs[self.runs.len() - 1].0))
    }

    /// The earliest time a movement starting after this stillness may take
    /// its rest from (its start only moves later as samples come).
    pub(super) fn earliest_rest_ns(&self, min_rest_ns: i64) -> i64 {
        let (anchor, _) = self.start_index();
        self.samples[0]
            .time_ns
            .max(self.samples[anchor].time_ns - min_rest_ns)
    }
}

/// The motion between two rests.
#[derive(Debug, Clone)]
pub(super) struct Movement {
    /// From the sample it starts at to the one it ends at.
    pub(super) samples: Vec<EncoderSample>,
    /// The rest after it up to the start of the next movement of the
    /// candidate lap (both ends included): a lap holds every sample.
    pub(super) after: Vec<EncoderSample>,
    pub(super) rest_before_ns: i64,
    pub(super) settled: Settled,
    pub(super) primitives: Vec<Primitive>,
    /// Dead reckoning over the movement, from its start: for the closure
    /// check, which composes the movements instead of integrating again.
    pub(super) end_in_start: Pose2,
}

impl Movement {
    /// Works out the legs and turns of the movement's samples.
    pub(super) fn close(&mut self, params: &OdometryParams, min_leg_m: f64, share: f64) {
        let mut primitives: Vec<Primitive> = Vec::new();
        let mut pose = Pose2::identity();
        for pair in self.samples.windows(2) {
            let (left_m, right_m) = params.wheel_travel_m(&pair[0], &pair[1]);
            let distance_m = 0.5 * (left_m + right_m);
            let turn_rad = (right_m - left_m) / params.wheelbase_m;
            if distance_m == 0.0 && turn_rad == 0.0 {
                continue;
            }
            let (sin, cos) = small_sin_cos(0.5 * turn_rad);
            let turn = UnitComplex::from_cos_sin_unchecked(cos * cos - sin * sin, 2.0 * sin * cos);
            pose *= Pose2::from_parts(Translation2::new(distance_m * cos, distance_m * sin), turn);
            let kind = if (turn_rad * 0.5 * params.wheelbase_m).abs() > distance_m.abs() {
                Kind::Turn
            } else {
                Kind::Leg
            };
            match primitives.last_mut() {
                Some(p) if p.kind == kind => {
                    p.distance_m += distance_m;
                    p.turn_rad += turn_rad;
                }
                _ => primitives.push(Primitive {
                    kind,
                    distance_m,
                    turn_rad,
                }),
            }
        }
        self.primitives = merge_small(&primitives, min_leg_m, share);
        self.end_in_start = pose;
    }

    pub(super) fn start_ns(&self) -> i64 {
        self.samples.first().map_or(0, |s| s.time_ns)
    }
    pub(super) fn end_ns(&self) -> i64 {
        self.samples.last().map_or(0, |s| s.time_ns)
    }
}

/// Merges primitives too small to be a leg or a turn into their neighbours,
/// and neighbours of the same kind into one.
pub(super) fn merge_small(primitives: &[Primitive], side_m: f64, share: f64) -> Vec<Primitive> {
    let significant = |p: &Primitive| match p.kind {
        Kind::Leg => p.distance_m.abs() >= share * side_m,
        Kind::Turn => p.turn_rad.abs() >= (share * 90.0).to_radians(),
    };
    let mut merged: Vec<Primitive> = Vec::new();
    let mut pending = Primitive {
        kind: Kind::Leg,
        distance_m: 0.0,
        turn_rad: 0.0,
    };
    for p in primitives {
        if !significant(p) {
            pending.distance_m += p.distance_m;
            pending.turn_rad += p.turn_rad;
            continue;
        }
        let mut p = *p;
        p.distance_m += pending.distance_m;
        p.turn_rad += pending.turn_rad;
        pending.distance_m = 0.0;
        pending.turn_rad = 0.0;
        match merged.last_mut() {
            Some(last) if last.kind == p.kind => {
                last.distance_m += p.distance_m;
                last.turn_rad += p.turn_rad;
            }
            _ => merged.push(p),
        }
    }
    if let Some(last) = merged.last_mut() {
        last.distance_m += pending.distance_m;
        last.turn_rad += pending.turn_rad;
    }
    merged
}
