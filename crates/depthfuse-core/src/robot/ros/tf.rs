//! The tree of a robot's transforms (from `tf2_msgs/msg/TFMessage`) and lookups through it.

use super::msgs::TransformStamped;
use crate::robot::Transform;

/// The static transforms of a robot, as a tree of frames, and the transform between any two.
#[derive(Clone, Debug, Default)]
pub struct TfTree {
    /// (parent, child, the child's pose in the parent).
    edges: Vec<(String, String, Transform)>,
}

impl TfTree {
    /// Adds (or replaces) the edge of a transform.
    pub fn add(&mut self, t: &TransformStamped) {
        let (p, c) = (
            strip_slash(&t.header.frame_id),
            strip_slash(&t.child_frame_id),
        );
        self.edges.retain(|(ep, ec, _)| !(ep == p && ec == c));
        self.edges.push((p.to_string(), c.to_string(), t.transform));
    }

    /// The frames it knows.
    pub fn frames(&self) -> Vec<String> {
        let mut f: Vec<String> = self
            .edges
            .iter()
            .flat_map(|(p, c, _)| [p.clone(), c.clone()])
            .collect();
        f.sort();
        f.dedup();
        f
    }

    /// The pose of `source` in `target` (`p_target = T p_source`), through any chain of
    /// transforms, each used forwards or inverted; None when they are not connected.
    pub fn lookup(&self, target: &str, source: &str) -> Option<Transform> {
        let (target, source) = (strip_slash(target), strip_slash(source));
        // Breadth-first from the target; each visited frame carries its pose in the target.
        let mut seen: Vec<(String, Transform)> = vec![(target.to_string(), Transform::IDENTITY)];
        let mut i = 0;
        while i < seen.len() {
            let (frame, pose) = seen[i].clone();
            if frame == source {
                return Some(pose);
            }
            for (p, c, t) in &self.edges {
                let next = if *p == frame {
                    Some((c, pose.compose(t)))
                } else if *c == frame {
                    Some((p, pose.compose(&t.inverse())))
                } else {
                    None
                };
                if let Some((f, pose)) = next
                    && !seen.iter().any(|(s, _)| s == f)
                {
                    seen.push((f.clone(), pose));
                }
            }
            i += 1;
        }
        None
    }
}

fn strip_slash(frame: &str) -> &str {
    frame.trim_start_matches('/')
}
