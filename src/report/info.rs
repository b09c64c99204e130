//! The text of `umbmark info`: what a recording holds and which channels a
//! run would use.
//!
//! In: a [`RecordingSummary`] and the ranked [`Candidates`]. Out: text.

use std::io::{self, Write};

use crate::input::{Candidate, Candidates, ReadError, RecordingSummary, Role};

/// A time in seconds, exactly as the integer nanoseconds give it.
fn time(ns: Option<u64>) -> String {
    ns.map_or("-".to_string(), |ns| {
        format!("{}.{:09} s", ns / 1_000_000_000, ns % 1_000_000_000)
    })
}

fn messages(count: u64) -> String {
    format!("{count} message{}", if count == 1 { "" } else { "s" })
}

/// The candidates of a role, best first: each ranked with what it is, or
/// passed over with why.
fn write_candidates(candidates: &[Candidate], out: &mut impl Write) -> io::Result<()> {
    let mut place = 0;
    for c in candidates {
        match (&c.rank, &c.passed_over) {
            (Some(_), _) => {
                place += 1;
                writeln!(out, "    {place}. {} [{}]", c.label, c.what)?;
            }
            (None, Some(reason)) => writeln!(out, "    -  {}: passed over: {reason}", c.label)?,
            (None, None) => {}
        }
    }
    Ok(())
}

/// Writes the summary of one recording and the channels a run would read:
/// the candidates of each role ranked (rank 1 is preferred), the others
/// with why they are passed over.
pub fn write_text(
    summary: &RecordingSummary,
    candidates: &Result<Candidates, ReadError>,
    out: &mut impl Write,
) -> io::Result<()> {
    writeln!(out, "{}", summary.path.display())?;
    if let Some(bag) = &summary.bag {
        let files: Vec<String> = bag
            .files
            .iter()
            .map(|f| {
                f.file_name()
                    .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
            })
            .collect();
        writeln!(
            out,
            "  rosbag2 (metadata.yaml version {}): storage {}, {} messages over {:.3} s, files: {}",
            bag.version,
            bag.storage_identifier,
            bag.message_count,
            bag.duration_ns as f64 * 1e-9,
            files.join(", ")
        )?;
        for (topic, type_name, count) in &bag.topics {
            writeln!(out, "    {topic} ({type_name}): {}", messages(*count))?;
        }
    }
    writeln!(
        out,
        "  library: {:?}, profile: {:?}",
        summary.library, summary.profile
    )?;
    writeln!(
        out,
        "  messages: {}, from {} to {}{}",
        summary.message_count,
        time(summary.start_time_ns),
        time(summary.end_time_ns),
        match (summary.start_time_ns, summary.end_time_ns) {
            (Some(a), Some(b)) => format!(" ({:.3} s)", (b - a) as f64 * 1e-9),
            _ => String::new(),
        }
    )?;
    writeln!(out, "  channels: {}", summary.channels.len())?;
    for c in &summary.channels {
        let schema = if c.schema_name.is_empty() {
            "(no schema)".to_string()
        } else {
            format!("{} [{}]", c.schema_name, c.schema_encoding)
        };
        let rate = c
            .rate_hz()
            .map_or(String::new(), |hz| format!(", {hz:.2} Hz"));
        writeln!(
            out,
            "    {:>3} {}  {}  {}  {}{}",
            c.id,
            c.topic,
            schema,
            c.message_encoding,
            messages(c.message_count),
            rate
        )?;
    }
    writeln!(out, "  metadata: {}", summary.metadata.len())?;
    for (name, values) in &summary.metadata {
        let keys: Vec<&str> = values.keys().map(String::as_str).collect();
        writeln!(out, "    {name}: {}", keys.join(", "))?;
    }
    writeln!(out, "  attachments: {}", summary.attachments.len())?;
    for a in &summary.attachments {
        writeln!(
            out,
            "    {} ({}, {} bytes)",
            a.name, a.media_type, a.size_bytes
        )?;
    }
    let choice = |role: Role| match candidates {
        Ok(candidates) => match candidates.choose(role) {
            Ok(channel) => channel.topic,
            // The candidates below say why each is passed over.
            Err(ReadError::NoChannel { expected, .. }) => {
                format!("none (no channel umbmark can use; it reads {expected})")
            }
            Err(ReadError::AmbiguousChannel { candidates, .. }) => format!(
                "none ({} candidates of the same rank: choose one with {})",
                candidates.len(),
                role.flag()
            ),
            Err(error) => format!("none ({error})"),
        },
        Err(error) => format!("none ({error})"),
    };
    writeln!(out, "  encoders: {}", choice(Role::WheelEncoder))?;
    if let Ok(candidates) = candidates {
        write_candidates(&candidates.wheels, out)?;
    }
    writeln!(out, "  ground truth: {}", choice(Role::GroundTruth))?;
    if let Ok(candidates) = candidates {
        write_candidates(&candidates.ground_truth, out)?;
    }
    if let Some(cut) = &summary.cut {
        writeln!(
            out,
            "  damaged: reading stopped at byte {}: {}",
            cut.offset, cut.reason
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::time;

    #[test]
    fn times_are_printed_exactly_from_their_nanoseconds() {
        // As a float of seconds this is 1778234353.382746935.
        assert_eq!(
            time(Some(1_778_234_353_382_747_000)),
            "1778234353.382747000 s"
        );
        assert_eq!(time(Some(5)), "0.000000005 s");
        assert_eq!(time(None), "-");
    }
}
