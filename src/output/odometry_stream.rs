//! The odometry channels of a copy: both dead reckonings (nominal and
//! corrected) computed as the encoder messages stream past, re-anchored to
//! the ground truth at each lap's start, and written at the log time of the
//! message each sample came from (part of stage `output`).
//!
//! In: cleaned encoder samples and their messages' log times. Out: Foxglove
//! `PoseInFrame` and, for ROS 2 inputs, `nav_msgs/msg/Odometry` messages.

use std::collections::VecDeque;

use foxglove::Encode;

use super::{OutputResult as Result, annotated::ExportOptions, encode, mcap_copy::McapCopy};
use crate::{
    input::clean::{CleanOptions, EncoderCleaner},
    math::Pose2,
    odometry::{DeadReckoner, OdometryParams},
    samples::{EncoderSample, PoseSample},
};

/// The two dead reckonings written while the encoder messages stream past.
pub(super) struct OdometryStreams {
    pub(super) cleaner: EncoderCleaner,
    pub(super) raw: DeadReckoner,
    pub(super) corrected: DeadReckoner,
    pub(super) params: [OdometryParams; 2],
    /// Lap starts still ahead: where both are re-anchored to the ground truth.
    pub(super) anchors: VecDeque<(i64, Pose2)>,
    /// Lap ends still ahead: always written, whatever the rate.
    pub(super) keep: VecDeque<i64>,
    pub(super) min_period_ns: i64,
    pub(super) last_written_ns: Option<i64>,
}

impl OdometryStreams {
    pub(super) fn new(
        clean: CleanOptions,
        params: [OdometryParams; 2],
        start: Pose2,
        anchors: Vec<(i64, Pose2)>,
        keep: Vec<i64>,
        options: ExportOptions,
    ) -> Self {
        Self {
            cleaner: EncoderCleaner::new(clean),
            raw: DeadReckoner::new(params[0], start),
            corrected: DeadReckoner::new(params[1], start),
            params,
            anchors: anchors.into(),
            keep: keep.into(),
            min_period_ns: (1e9 / options.odometry_hz).round() as i64,
            last_written_ns: None,
        }
    }

    /// Takes one encoder sample in file order; returns the raw and corrected
    /// poses to write, cleaned as in calibration (see `clean`).
    pub(super) fn push(&mut self, sample: EncoderSample) -> Vec<[PoseSample; 2]> {
        let ready = self.cleaner.push(sample);
        ready.iter().filter_map(|s| self.integrate(s)).collect()
    }

    /// The poses of the samples the cleaner still holds.
    pub(super) fn finish(&mut self) -> Vec<[PoseSample; 2]> {
        let cleaner = std::mem::replace(
            &mut self.cleaner,
            EncoderCleaner::new(CleanOptions::new(1.0, None)),
        );
        let (rest, _) = cleaner.finish();
        rest.iter().filter_map(|s| self.integrate(s)).collect()
    }

    pub(super) fn integrate(&mut self, sample: &EncoderSample) -> Option<[PoseSample; 2]> {
        let mut anchored = false;
        while let Some(&(time_ns, pose)) = self.anchors.front() {
            if time_ns > sample.time_ns {
                break;
            }
            self.anchors.pop_front();
            if time_ns == sample.time_ns {
                self.raw = DeadReckoner::new(self.params[0], pose);
                self.corrected = DeadReckoner::new(self.params[1], pose);
                anchored = true;
            }
        }
        self.raw.update(sample);
        self.corrected.update(sample);
        let mut must = anchored;
        while let Some(&time_ns) = self.keep.front() {
            if time_ns > sample.time_ns {
                break;
            }
            self.keep.pop_front();
            must |= time_ns == sample.time_ns;
        }
        let due = self
            .last_written_ns
            .is_none_or(|last| sample.time_ns - last >= self.min_period_ns);
        if !(must || due) {
            return None;
        }
        self.last_written_ns = Some(sample.time_ns);
        let pose = |reckoner: &DeadReckoner| PoseSample::at(sample.time_ns, reckoner.pose());
        Some([pose(&self.raw), pose(&self.corrected)])
    }
}

/// Writes each sample's raw and corrected poses on the Foxglove channels
/// and, for ROS 2 inputs, the `nav_msgs/msg/Odometry` ones, logged at the
/// log time of the encoder message they come from.
pub(super) struct PoseWriter {
    pub(super) frame_id: String,
    pub(super) pose_channels: [u16; 2],
    pub(super) ros2_channels: Option<[u16; 2]>,
    /// (sample time, log time) of the encoder messages whose samples the
    /// cleaner still holds, by sample time.
    pub(super) source_log_times: VecDeque<(i64, u64)>,
    pub(super) buffer: Vec<u8>,
}

impl PoseWriter {
    /// Notes the log time of the message a sample came from.
    pub(super) fn source(&mut self, sample_time_ns: i64, log_time_ns: u64) {
        let at = self
            .source_log_times
            .iter()
            .rposition(|(t, _)| *t <= sample_time_ns)
            .map_or(0, |i| i + 1);
        if at == 0 || self.source_log_times[at - 1].0 != sample_time_ns {
            self.source_log_times
                .insert(at, (sample_time_ns, log_time_ns));
        }
    }

    /// Writes `poses`; `fallback` is the log time when their source is not known.
    pub(super) fn write(
        &mut self,
        out: &mut McapCopy,
        poses: &[PoseSample; 2],
        fallback: u64,
    ) -> Result<()> {
        let time_ns = poses[0].time_ns;
        while self
            .source_log_times
            .front()
            .is_some_and(|(t, _)| *t < time_ns)
        {
            self.source_log_times.pop_front();
        }
        let log_time_ns = match self.source_log_times.front() {
            Some(&(t, logged)) if t == time_ns => {
                self.source_log_times.pop_front();
                logged
            }
            _ => fallback,
        };
        for (channel, pose) in self.pose_channels.iter().zip(poses) {
            self.buffer.clear();
            encode::pose_in_frame(pose, &self.frame_id)
                .encode(&mut self.buffer)
                .expect("a Vec grows as needed");
            out.write(*channel, log_time_ns, &self.buffer)?;
        }
        if let Some(channels) = self.ros2_channels {
            for (channel, pose) in channels.iter().zip(poses) {
                out.write(
                    *channel,
                    log_time_ns,
                    &encode::ros2_odometry(pose, &self.frame_id),
                )?;
            }
        }
        Ok(())
    }
}
