//! The ground truth held around the laps of one recording as it streams
//! past, and the rest poses read off it (part of stage `recording`).
//!
//! In: ground-truth samples in any order, within the reorder window.
//! Out: the median pose over a rest, or the nearest sample within the
//! largest gap.

use std::collections::VecDeque;

use crate::{
    diagnostics::TruthGap,
    math::{Pose2, heading_rad, pose2},
    samples::PoseSample,
};

/// The ground truth around the laps being assembled, in time order.
pub(super) struct GroundTruthTrack {
    samples: VecDeque<PoseSample>,
    max_gap_ns: i64,
    /// Samples dropped for repeating the time of another.
    duplicates: u64,
}

impl GroundTruthTrack {
    /// An empty track whose rest poses fall back on a sample at most
    /// `max_gap_ns` away.
    pub(super) fn new(max_gap_ns: i64) -> Self {
        Self {
            samples: VecDeque::new(),
            max_gap_ns,
            duplicates: 0,
        }
    }

    /// Samples dropped for repeating the time of another.
    pub(super) fn duplicates(&self) -> u64 {
        self.duplicates
    }

    /// The samples from `start_ns` to `end_ns`, both included.
    pub(super) fn between(&self, start_ns: i64, end_ns: i64) -> impl Iterator<Item = &PoseSample> {
        let first = self.samples.partition_point(|s| s.time_ns < start_ns);
        let after = self.samples.partition_point(|s| s.time_ns <= end_ns);
        self.samples.range(first..after.max(first))
    }

    pub(super) fn push(&mut self, sample: PoseSample) {
        let at = self
            .samples
            .iter()
            .rposition(|s| s.time_ns <= sample.time_ns)
            .map_or(0, |i| i + 1);
        if at > 0 && self.samples[at - 1].time_ns == sample.time_ns {
            self.duplicates += 1;
            return;
        }
        self.samples.insert(at, sample);
    }

    pub(super) fn latest_ns(&self) -> Option<i64> {
        self.samples.back().map(|s| s.time_ns)
    }

    /// Drops samples no longer needed, keeping one before `time_ns`.
    pub(super) fn forget_before(&mut self, time_ns: i64) {
        while self.samples.len() > 1 && self.samples[1].time_ns <= time_ns {
            self.samples.pop_front();
        }
    }

    /// The pose where the robot stood at rest from `from_ns` to `to_ns`:
    /// the median of the ground-truth samples of that stretch (robust to the
    /// glitches and the settling of a motion-capture pose; those measured
    /// inside the stretch when some are), or, where it
    /// holds none, the nearest sample on the side of the rest that `side`
    /// names, within the largest gap.
    pub(super) fn rest_pose(
        &self,
        from_ns: i64,
        to_ns: i64,
        side: RestSide,
    ) -> Result<Pose2, TruthGap> {
        let first = self.samples.partition_point(|s| s.time_ns < from_ns);
        let after = self.samples.partition_point(|s| s.time_ns <= to_ns);
        if first < after {
            // Poses measured inside the rest (for a TF chain: every link
            // sampled inside it) are preferred to poses interpolated from
            // samples outside it.
            let inside = |s: &&PoseSample| s.measured_ns[0] >= from_ns && s.measured_ns[1] <= to_ns;
            let in_range = || self.samples.range(first..after);
            let rest: Vec<Pose2> = if in_range().any(|s| inside(&s)) {
                in_range().filter(inside).map(|s| s.pose_in_world).collect()
            } else {
                in_range().map(|s| s.pose_in_world).collect()
            };
            return Ok(median_pose(&rest));
        }
        match side {
            // Before a lap: the last sample before the rest ends.
            RestSide::Before => {
                let sample = after
                    .checked_sub(1)
                    .and_then(|i| self.samples.get(i))
                    .ok_or(TruthGap::StartsAfter)?;
                self.within_gap(sample, to_ns)
            }
            RestSide::After => {
                let sample = self.samples.get(first).ok_or(TruthGap::EndsBefore)?;
                self.within_gap(sample, from_ns)
            }
        }
    }

    fn within_gap(&self, sample: &PoseSample, time_ns: i64) -> Result<Pose2, TruthGap> {
        let gap_ns = (sample.time_ns - time_ns).abs();
        if gap_ns > self.max_gap_ns {
            return Err(TruthGap::TooFar {
                gap_s: gap_ns as f64 * 1e-9,
                limit_s: self.max_gap_ns as f64 * 1e-9,
            });
        }
        Ok(sample.pose_in_world)
    }
}

/// Which side of a lap a rest is on.
#[derive(Debug, Clone, Copy)]
pub(super) enum RestSide {
    Before,
    After,
}

/// The median pose of `poses` (not empty): x, y and heading each by their
/// median, taken in the frame of the first pose so that the result moves
/// with the world frame.
fn median_pose(poses: &[Pose2]) -> Pose2 {
    fn median(mut values: Vec<f64>) -> f64 {
        values.sort_by(f64::total_cmp);
        let n = values.len();
        if n % 2 == 1 {
            values[n / 2]
        } else {
            0.5 * (values[n / 2 - 1] + values[n / 2])
        }
    }
    let first = poses[0];
    let relative: Vec<Pose2> = poses.iter().map(|p| first.inverse() * p).collect();
    first
        * pose2(
            median(relative.iter().map(|p| p.translation.x).collect()),
            median(relative.iter().map(|p| p.translation.y).collect()),
            median(relative.iter().map(heading_rad).collect()),
        )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rest_prefers_poses_measured_inside_it() {
        let mut track = GroundTruthTrack::new(1_000);
        // Two poses at 10 and 20 measured at once; one at 15 interpolated
        // from link samples at 5 and 30, outside the rest from 8 to 25.
        track.push(PoseSample::at(10, pose2(1.0, 0.0, 0.0)));
        track.push(PoseSample::at(20, pose2(1.0, 0.0, 0.0)));
        track.push(PoseSample {
            measured_ns: [5, 30],
            ..PoseSample::at(15, pose2(9.0, 0.0, 0.0))
        });
        let pose = track.rest_pose(8, 25, RestSide::Before).unwrap();
        assert_eq!(pose.translation.x, 1.0);
        // With none measured inside, the interpolated ones stand.
        let pose = track.rest_pose(14, 16, RestSide::Before).unwrap();
        assert_eq!(pose.translation.x, 9.0);
    }
}
