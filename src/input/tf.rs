//! TF ground truth (part of stage `input`): the pose of a child frame in a
//! parent frame through any number of moving (`/tf`) and static
//! (`/tf_static`) links, looked up as tf2 does: each moving link
//! interpolated in time between the two samples around the lookup time
//! (linear in translation, spherical in rotation), never extrapolated, and
//! static links holding for all time. The chain may go up from the child
//! and down to the parent through their common ancestor.
//!
//! In: the transforms of `TFMessage`s, in file order. Out: a [`PoseSample`]
//! at each sample time of a moving link of the chain, once every other
//! moving link has samples around it (so a slow link, a localiser's
//! `map -> odom`, delays the poses by at most its period), each with the
//! times of the link samples it was made of.

use std::collections::{BTreeMap, HashMap, VecDeque};

use nalgebra::{Isometry3, Translation3};

use crate::{math::planar_from_3d, samples::PoseSample};

/// How long apart two samples of a moving link may be and still be
/// interpolated, and how long a lookup waits for a slow link: tf2's
/// default buffer length.
pub const TF_CACHE_NS: i64 = 10_000_000_000;

/// One link of the TF tree: `parent_from_child`.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
pub struct TfLink {
    /// Parent frame.
    pub parent: String,
    /// Child frame.
    pub child: String,
    /// Whether it moves (`/tf`) or is static (`/tf_static`).
    pub moving: bool,
}

impl std::fmt::Display for TfLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} -> {}{}",
            self.parent,
            self.child,
            if self.moving { "" } else { " (static)" }
        )
    }
}

/// The links between two frames: up from the child to the common ancestor,
/// then up from the parent to it (applied inverted).
#[derive(Debug, Clone, PartialEq)]
pub struct TfChain {
    /// From the child upwards: each link's child frame.
    up_from_child: Vec<String>,
    /// From the parent upwards: each link's child frame.
    up_from_parent: Vec<String>,
    /// Every link of the chain, from the parent to the child.
    pub links: Vec<TfLink>,
}

impl TfChain {
    /// The moving links of the chain.
    pub fn moving(&self) -> impl Iterator<Item = &TfLink> {
        self.links.iter().filter(|l| l.moving)
    }

    /// Whether every moving link is published by wheel odometry: its parent
    /// is the odometry frame (REP 105: `odom -> base_link`). Such a chain is
    /// the wheel odometry itself, not a ground truth. A chain with no moving
    /// link is not odometry (it gives no poses at all).
    pub fn is_odometry(&self, odom_frame: &str) -> bool {
        let mut moving = self.moving().peekable();
        moving.peek().is_some() && moving.all(|l| l.parent == odom_frame)
    }
}

/// The TF tree as it is known so far: every link seen, the moving ones with
/// their recent samples.
#[derive(Debug, Default)]
pub struct TfTree {
    /// child frame -> (parent frame, parent_from_child).
    statics: HashMap<String, (String, Isometry3<f64>)>,
    /// child frame -> parent frame, for links seen on `/tf`.
    moving: HashMap<String, String>,
    /// child frame -> samples (time, parent_from_child), in time order.
    samples: HashMap<String, VecDeque<(i64, Isometry3<f64>)>>,
    /// Latest sample time of any moving link.
    latest_ns: Option<i64>,
}

impl TfTree {
    /// Adds a static link.
    pub fn add_static(&mut self, parent: &str, child: &str, transform: Isometry3<f64>) {
        self.statics
            .insert(child.to_string(), (parent.to_string(), transform));
    }

    /// Adds a sample of a moving link. Returns whether the link is new (or
    /// changed parent), so that the chain must be looked for again.
    pub fn add_moving(
        &mut self,
        parent: &str,
        child: &str,
        time_ns: i64,
        transform: Isometry3<f64>,
    ) -> bool {
        let changed = self.moving.get(child).is_none_or(|p| p != parent);
        if changed {
            self.moving.insert(child.to_string(), parent.to_string());
            self.samples.remove(child);
        }
        let history = self.samples.entry(child.to_string()).or_default();
        let at = history.partition_point(|(t, _)| *t <= time_ns);
        if at > 0 && history[at - 1].0 == time_ns {
            history[at - 1].1 = transform;
        } else {
            history.insert(at, (time_ns, transform));
        }
        self.latest_ns = Some(self.latest_ns.map_or(time_ns, |l| l.max(time_ns)));
        changed
    }

    /// Every link seen, sorted.
    pub fn links(&self) -> Vec<TfLink> {
        let mut links: Vec<TfLink> = self
            .statics
            .iter()
            .map(|(child, (parent, _))| TfLink {
                parent: parent.clone(),
                child: child.clone(),
                moving: false,
            })
            .chain(self.moving.iter().map(|(child, parent)| TfLink {
                parent: parent.clone(),
                child: child.clone(),
                moving: true,
            }))
            .collect();
        links.sort();
        links
    }

    /// The parent of `frame` and whether that link moves. A frame published
    /// both ways counts as moving, as tf2 lets the latest data win.
    fn parent_of(&self, frame: &str) -> Option<(&str, bool)> {
        self.moving
            .get(frame)
            .map(|p| (p.as_str(), true))
            .or_else(|| self.statics.get(frame).map(|(p, _)| (p.as_str(), false)))
    }

    /// `frame` and its ancestors, nearest first (a loop ends the walk).
    fn ancestry(&self, frame: &str) -> Vec<String> {
        let mut frames = vec![frame.to_string()];
        while let Some((parent, _)) = self.parent_of(frames.last().expect("not empty")) {
            if frames.iter().any(|f| f == parent) {
                break;
            }
            frames.push(parent.to_string());
        }
        frames
    }

    /// The topmost frame above `frame` (itself when it has no parent).
    pub fn root_of(&self, frame: &str) -> String {
        self.ancestry(frame).pop().expect("not empty")
    }

    /// The fixed frame for `child`: the topmost frame above it, or, when
    /// the tree does not hold it, the root most links lead to.
    pub fn fixed_frame_for(&self, child: &str) -> Option<String> {
        let root = self.root_of(child);
        if root != child {
            return Some(root);
        }
        let mut counts: BTreeMap<String, usize> = BTreeMap::new();
        for link in self.links() {
            *counts.entry(self.root_of(&link.child)).or_default() += 1;
        }
        counts
            .into_iter()
            .max_by_key(|(_, n)| *n)
            .map(|(root, _)| root)
    }

    /// The chain from `parent` to `child`, if the tree connects them.
    pub fn chain(&self, parent: &str, child: &str) -> Option<TfChain> {
        let from_child = self.ancestry(child);
        let from_parent = self.ancestry(parent);
        let common = from_child.iter().position(|f| from_parent.contains(f))?;
        let in_parent = from_parent.iter().position(|f| *f == from_child[common])?;
        let up_from_child: Vec<String> = from_child[..common].to_vec();
        let up_from_parent: Vec<String> = from_parent[..in_parent].to_vec();
        // From the parent to the child: up from the parent, down to the child.
        let links = up_from_parent
            .iter()
            .chain(up_from_child.iter().rev())
            .map(|frame| {
                let (parent, moving) = self.parent_of(frame).expect("on the ancestry");
                TfLink {
                    parent: parent.to_string(),
                    child: frame.clone(),
                    moving,
                }
            })
            .collect();
        Some(TfChain {
            up_from_child,
            up_from_parent,
            links,
        })
    }

    /// `parent_from_child` of one link at `time_ns` and the times of the
    /// samples it was made of, or why it cannot be had yet.
    fn link_at(&self, child: &str, time_ns: i64) -> Lookup<(Isometry3<f64>, [i64; 2])> {
        if let (Some((_, transform)), false) = (self.statics.get(child), self.is_moving(child)) {
            return Lookup::Found((*transform, [time_ns, time_ns]));
        }
        let Some(history) = self.samples.get(child).filter(|h| !h.is_empty()) else {
            return Lookup::Wait;
        };
        let after = history.partition_point(|(t, _)| *t < time_ns);
        if let Some(&(t, transform)) = history.get(after).filter(|(t, _)| *t == time_ns) {
            return Lookup::Found((transform, [t, t]));
        }
        if after == 0 {
            return Lookup::Never; // tf2 does not extrapolate into the past
        }
        let Some(&(t1, b)) = history.get(after) else {
            return Lookup::Wait; // the next sample may still come
        };
        let (t0, a) = history[after - 1];
        if t1 - t0 > TF_CACHE_NS {
            return Lookup::Never;
        }
        let s = (time_ns - t0) as f64 / (t1 - t0) as f64;
        let translation = a.translation.vector.lerp(&b.translation.vector, s);
        let rotation = a
            .rotation
            .try_slerp(&b.rotation, s, 1e-12)
            .unwrap_or(a.rotation);
        Lookup::Found((
            Isometry3::from_parts(Translation3::from(translation), rotation),
            [t0, t1],
        ))
    }

    fn is_moving(&self, child: &str) -> bool {
        self.moving.contains_key(child)
    }

    /// `parent_from_child` along `chain` at `time_ns`, with the span of the
    /// samples it was made of.
    fn lookup(&self, chain: &TfChain, time_ns: i64) -> Lookup<(Isometry3<f64>, [i64; 2])> {
        let mut span = [time_ns, time_ns];
        let mut compose = |frames: &[String]| -> Lookup<Isometry3<f64>> {
            let mut ancestor_from_frame = Isometry3::identity();
            for frame in frames {
                match self.link_at(frame, time_ns) {
                    Lookup::Found((link, [t0, t1])) => {
                        ancestor_from_frame = link * ancestor_from_frame;
                        span = [span[0].min(t0), span[1].max(t1)];
                    }
                    Lookup::Wait => return Lookup::Wait,
                    Lookup::Never => return Lookup::Never,
                }
            }
            Lookup::Found(ancestor_from_frame)
        };
        let from_child = compose(&chain.up_from_child);
        let from_parent = compose(&chain.up_from_parent);
        match (from_child, from_parent) {
            (Lookup::Never, _) | (_, Lookup::Never) => Lookup::Never,
            (Lookup::Found(a_from_child), Lookup::Found(a_from_parent)) => {
                Lookup::Found((a_from_parent.inverse() * a_from_child, span))
            }
            _ => Lookup::Wait,
        }
    }

    /// Drops samples older than the cache before `time_ns`, keeping the last
    /// one before it.
    fn forget_before(&mut self, time_ns: i64) {
        for history in self.samples.values_mut() {
            while history.len() > 1 && history[1].0 <= time_ns {
                history.pop_front();
            }
        }
    }
}

enum Lookup<T> {
    Found(T),
    /// Not yet: a sample after the time may still come.
    Wait,
    /// Never: no sample before the time, or the samples around it too far apart.
    Never,
}

/// Poses of `child` in `parent` from a stream of transforms.
#[derive(Debug)]
pub struct TfPoses {
    parent: String,
    child: String,
    tree: TfTree,
    chain: Option<TfChain>,
    /// Sample times of the chain's moving links still to look up.
    pending: BTreeMap<i64, ()>,
    /// Lookups that could not be made (no sample before, too far apart).
    unresolved: u64,
}

impl TfPoses {
    /// Poses of `child` in `parent`.
    pub fn new(parent: &str, child: &str) -> Self {
        Self {
            parent: parent.to_string(),
            child: child.to_string(),
            tree: TfTree::default(),
            chain: None,
            pending: BTreeMap::new(),
            unresolved: 0,
        }
    }

    /// The chain, once the tree connects the frames.
    pub fn chain(&self) -> Option<&TfChain> {
        self.chain.as_ref()
    }

    /// Every link seen so far.
    pub fn links(&self) -> Vec<TfLink> {
        self.tree.links()
    }

    /// Lookups that could not be made.
    pub fn unresolved(&self) -> u64 {
        self.unresolved
    }

    /// Adds a static link.
    pub fn add_static(&mut self, parent: &str, child: &str, transform: Isometry3<f64>) {
        self.tree.add_static(parent, child, transform);
        self.find_chain();
    }

    /// Adds a sample of a moving link.
    pub fn add_moving(
        &mut self,
        parent: &str,
        child: &str,
        time_ns: i64,
        transform: Isometry3<f64>,
    ) {
        if self.tree.add_moving(parent, child, time_ns, transform) {
            self.find_chain();
        } else if self
            .chain
            .as_ref()
            .is_some_and(|c| c.moving().any(|l| l.child == child))
        {
            self.pending.insert(time_ns, ());
        }
    }

    /// Looks for the chain again; on a new chain, every sample of its moving
    /// links still held is looked up.
    fn find_chain(&mut self) {
        let chain = self.tree.chain(&self.parent, &self.child);
        if chain == self.chain {
            return;
        }
        self.pending.clear();
        if let Some(chain) = &chain {
            for link in chain.moving() {
                for (t, _) in self.tree.samples.get(&link.child).into_iter().flatten() {
                    self.pending.insert(*t, ());
                }
            }
        }
        self.chain = chain;
    }

    /// The poses that can be looked up now, in time order. With `finish`,
    /// nothing more will come: what still waits is unresolved.
    pub fn drain(&mut self, finish: bool) -> Vec<PoseSample> {
        let mut out = Vec::new();
        let Some(chain) = &self.chain else {
            return out;
        };
        let latest = self.tree.latest_ns.unwrap_or(i64::MIN);
        while let Some((&time_ns, ())) = self.pending.first_key_value() {
            match self.tree.lookup(chain, time_ns) {
                Lookup::Found((transform, span)) => {
                    let p = transform.translation.vector;
                    out.push(PoseSample {
                        time_ns,
                        pose_in_world: planar_from_3d(p.x, p.y, &transform.rotation),
                        measured_ns: span,
                    });
                }
                Lookup::Wait if !finish && latest.saturating_sub(time_ns) <= TF_CACHE_NS => break,
                Lookup::Wait | Lookup::Never => self.unresolved += 1,
            }
            self.pending.pop_first();
        }
        let keep_from = self
            .pending
            .first_key_value()
            .map_or(latest, |(t, ())| *t)
            .saturating_sub(TF_CACHE_NS);
        self.tree.forget_before(keep_from);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::heading_rad;
    use nalgebra::{UnitQuaternion, Vector3};

    fn planar(x: f64, y: f64, yaw: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(x, y, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        )
    }

    #[test]
    fn a_chain_of_two_moving_links_interpolates_the_slow_one() {
        // map -> odom at 1 Hz (a localiser), odom -> base_link at 10 Hz.
        let mut tf = TfPoses::new("map", "base_link");
        let mut poses = Vec::new();
        for i in 0..=20 {
            let t = i * 100_000_000;
            if i % 10 == 0 {
                tf.add_moving(
                    "map",
                    "odom",
                    t,
                    planar(1.0 + 0.1 * (i / 10) as f64, 0.0, 0.0),
                );
            }
            tf.add_moving("odom", "base_link", t, planar(0.01 * i as f64, 0.0, 0.0));
            poses.extend(tf.drain(false));
        }
        poses.extend(tf.drain(true));
        assert_eq!(poses.len(), 21);
        assert_eq!(tf.unresolved(), 0);
        // At 0.5 s: map -> odom halfway from 1.0 to 1.1, odom -> base 0.05.
        let half = poses.iter().find(|p| p.time_ns == 500_000_000).unwrap();
        assert!((half.pose_in_world.translation.x - 1.10).abs() < 1e-12);
        assert_eq!(half.measured_ns, [0, 1_000_000_000]);
        // At a sample time of both links the span is that instant.
        assert_eq!(poses[10].measured_ns, [1_000_000_000; 2]);
        assert!(!tf.chain().unwrap().is_odometry("odom"));
    }

    #[test]
    fn lookups_wait_for_the_slow_link_and_never_extrapolate() {
        let mut tf = TfPoses::new("map", "base_link");
        tf.add_moving("odom", "base_link", 0, planar(0.0, 0.0, 0.0));
        tf.add_moving("map", "odom", 50, planar(0.0, 0.0, 0.0));
        // base_link at 0 is before the first map -> odom: never.
        tf.add_moving("odom", "base_link", 100, planar(1.0, 0.0, 0.0));
        let times = |poses: Vec<PoseSample>| poses.iter().map(|p| p.time_ns).collect::<Vec<_>>();
        // 100 waits for a map -> odom sample after it.
        assert_eq!(times(tf.drain(false)), [50]);
        tf.add_moving("map", "odom", 150, planar(0.0, 0.0, 0.0));
        assert_eq!(times(tf.drain(false)), [100]);
        // 150 waits for base_link after it; at the end it cannot be had.
        assert_eq!(times(tf.drain(true)), Vec::<i64>::new());
        assert_eq!(tf.unresolved(), 2);
    }

    #[test]
    fn static_links_up_and_down_through_the_common_ancestor() {
        // world -> marker (moving), marker -> base_link (static), and a
        // static world -> map: the pose of base_link in map.
        let mut tf = TfPoses::new("map", "base_link");
        tf.add_static(
            "world",
            "map",
            planar(1.0, 0.0, std::f64::consts::FRAC_PI_2),
        );
        tf.add_static("marker", "base_link", planar(0.1, 0.0, 0.0));
        tf.add_moving("world", "marker", 7, planar(1.0, 2.0, 0.0));
        let poses = tf.drain(false);
        assert_eq!(poses.len(), 1);
        // base_link in world: (1.1, 2); in map (rotated +90 deg at (1, 0)): (2, -0.1).
        let p = poses[0].pose_in_world;
        assert!((p.translation.x - 2.0).abs() < 1e-12, "{p}");
        assert!((p.translation.y + 0.1).abs() < 1e-12, "{p}");
        assert!((heading_rad(&p) + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn a_chain_moved_only_by_odometry_is_odometry() {
        let mut tf = TfPoses::new("odom", "base_link");
        tf.add_moving("odom", "base_footprint", 0, planar(0.0, 0.0, 0.0));
        tf.add_static("base_footprint", "base_link", planar(0.0, 0.0, 0.0));
        assert!(tf.chain().unwrap().is_odometry("odom"));
        assert_eq!(tf.tree.root_of("base_link"), "odom");
    }
}
