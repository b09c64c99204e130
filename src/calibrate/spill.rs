//! Scratch storage for the laps of a run: the encoder counts and
//! ground-truth path of each finished lap go to an anonymous temporary file
//! (deleted by the system when the process ends), so that memory does not
//! grow with the length of a recording. Encoded with postcard (varint
//! deltas for the counts: a few bytes per sample).
//!
//! In: a lap's samples. Out: a handle that gives them back.

use std::{
    io::{self, Read, Seek, SeekFrom, Write},
    sync::{Arc, Mutex},
};

use crate::{
    math::pose2,
    samples::{EncoderSample, PoseSample},
};

/// An anonymous temporary file that laps are appended to.
#[derive(Debug)]
pub struct Spill {
    file: Mutex<(std::fs::File, u64)>,
}

/// Where one lap's data lies in a [`Spill`].
#[derive(Debug, Clone)]
pub struct Spilled {
    spill: Arc<Spill>,
    offset: u64,
    len: u64,
}

#[derive(serde::Serialize, serde::Deserialize)]
struct Lap {
    /// First encoder sample, then (dt, dl, dr) deltas.
    first: (i64, i64, i64),
    deltas: Vec<(i64, i64, i64)>,
    /// Ground truth: (time, x, y, heading).
    truth: Vec<(i64, f64, f64, f64)>,
}

impl Spill {
    /// A new, empty spill file.
    pub fn new() -> io::Result<Arc<Self>> {
        Ok(Arc::new(Self {
            file: Mutex::new((tempfile::tempfile()?, 0)),
        }))
    }

    /// Stores a lap's encoder samples and ground truth.
    pub fn put(
        self: &Arc<Self>,
        encoders: &[EncoderSample],
        truth: &[PoseSample],
    ) -> io::Result<Spilled> {
        let first = encoders
            .first()
            .map_or((0, 0, 0), |s| (s.time_ns, s.left_ticks, s.right_ticks));
        let lap = Lap {
            first,
            deltas: encoders
                .windows(2)
                .map(|w| {
                    (
                        w[1].time_ns.wrapping_sub(w[0].time_ns),
                        w[1].left_ticks.wrapping_sub(w[0].left_ticks),
                        w[1].right_ticks.wrapping_sub(w[0].right_ticks),
                    )
                })
                .collect(),
            truth: truth
                .iter()
                .map(|s| {
                    let p = &s.pose_in_world;
                    (
                        s.time_ns,
                        p.translation.x,
                        p.translation.y,
                        p.rotation.angle(),
                    )
                })
                .collect(),
        };
        let bytes = postcard::to_allocvec(&lap).map_err(io::Error::other)?;
        let mut guard = self
            .file
            .lock()
            .map_err(|_| io::Error::other("spill lock poisoned"))?;
        let offset = guard.1;
        guard.0.seek(SeekFrom::Start(offset))?;
        guard.0.write_all(&bytes)?;
        guard.1 += bytes.len() as u64;
        Ok(Spilled {
            spill: Arc::clone(self),
            offset,
            len: bytes.len() as u64,
        })
    }
}

impl Spilled {
    fn lap(&self) -> io::Result<Lap> {
        let mut bytes = vec![0; usize::try_from(self.len).map_err(io::Error::other)?];
        {
            let mut guard = self
                .spill
                .file
                .lock()
                .map_err(|_| io::Error::other("spill lock poisoned"))?;
            guard.0.seek(SeekFrom::Start(self.offset))?;
            guard.0.read_exact(&mut bytes)?;
        }
        postcard::from_bytes(&bytes).map_err(io::Error::other)
    }

    /// The lap's encoder samples.
    pub fn encoders(&self) -> io::Result<Vec<EncoderSample>> {
        let lap = self.lap()?;
        let (mut t, mut l, mut r) = lap.first;
        let mut out = Vec::with_capacity(lap.deltas.len() + 1);
        out.push(EncoderSample {
            time_ns: t,
            left_ticks: l,
            right_ticks: r,
        });
        for (dt, dl, dr) in lap.deltas {
            (t, l, r) = (t.wrapping_add(dt), l.wrapping_add(dl), r.wrapping_add(dr));
            out.push(EncoderSample {
                time_ns: t,
                left_ticks: l,
                right_ticks: r,
            });
        }
        Ok(out)
    }

    /// The lap's ground truth.
    pub fn truth(&self) -> io::Result<Vec<PoseSample>> {
        Ok(self
            .lap()?
            .truth
            .into_iter()
            .map(|(time_ns, x, y, heading)| PoseSample::at(time_ns, pose2(x, y, heading)))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gives_back_what_it_stored() {
        let spill = Spill::new().unwrap();
        let encoders: Vec<_> = (0..1000)
            .map(|i| EncoderSample {
                time_ns: 1_700_000_000_000_000_000 + i * 1_000_000,
                left_ticks: 9 * i - 5,
                right_ticks: i64::MAX - 3 * i,
            })
            .collect();
        let truth = vec![PoseSample::at(5, pose2(1.5, -2.0, 0.3))];
        let a = spill.put(&encoders, &truth).unwrap();
        let b = spill.put(&encoders[..10], &[]).unwrap();
        assert_eq!(a.encoders().unwrap(), encoders);
        assert_eq!(b.encoders().unwrap(), &encoders[..10]);
        assert_eq!(a.truth().unwrap(), truth);
        // A few bytes per sample, not 24.
        assert!(a.len < 1000 * 8, "{} bytes", a.len);
    }
}
