//! Wall time per step of a completion, for `bench complete --profile`.

use std::time::{Duration, Instant};
use tch::Device;

/// Wall time per step of [`super::Completer::complete_timed`], in the order the steps first ran, summed
/// over calls.
#[derive(Clone, Debug, Default)]
pub struct StageTimes {
    /// (step, total time).
    pub stages: Vec<(&'static str, Duration)>,
}

impl StageTimes {
    /// Adds `took` to `stage`.
    pub fn add(&mut self, stage: &'static str, took: Duration) {
        match self.stages.iter_mut().find(|(s, _)| *s == stage) {
            Some((_, t)) => *t += took,
            None => self.stages.push((stage, took)),
        }
    }

    /// The sum over every step.
    pub fn total(&self) -> Duration {
        self.stages.iter().map(|(_, t)| *t).sum()
    }
}

/// Reads the time since the last lap into [`StageTimes`], or does nothing when off.
pub(crate) struct StageClock<'a> {
    times: Option<&'a mut StageTimes>,
    device: Device,
    last: Instant,
}

impl<'a> StageClock<'a> {
    pub(crate) fn off() -> Self {
        StageClock {
            times: None,
            device: Device::Cpu,
            last: Instant::now(),
        }
    }

    pub(crate) fn on(times: &'a mut StageTimes, device: Device) -> Self {
        StageClock {
            times: Some(times),
            device,
            last: Instant::now(),
        }
    }

    pub(crate) fn lap(&mut self, stage: &'static str) {
        let Some(times) = self.times.as_deref_mut() else {
            return;
        };
        // A GPU runs asynchronously: without waiting, the time would land on a later step.
        if let Device::Cuda(i) = self.device {
            tch::Cuda::synchronize(i as i64);
        }
        let now = Instant::now();
        times.add(stage, now - self.last);
        self.last = now;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::infer::{Completer, FrameRef};
    use depthfuse_core::synth::{SceneKind, SynthConfig, try_render};

    #[test]
    fn times_add_up_per_step_in_first_run_order() {
        let mut t = StageTimes::default();
        t.add("b", Duration::from_millis(2));
        t.add("a", Duration::from_millis(1));
        t.add("b", Duration::from_millis(3));
        assert_eq!(
            t.stages,
            vec![
                ("b", Duration::from_millis(5)),
                ("a", Duration::from_millis(1))
            ]
        );
        assert_eq!(t.total(), Duration::from_millis(6));
    }

    #[test]
    fn a_timed_completion_gives_the_same_depth_and_names_every_step() {
        // 320x240 runs the shipped model at 128x96: the guided upsampling and the refinement run.
        let frame = try_render(&SynthConfig::new(SceneKind::Indoor, 320, 240, 3), 0).unwrap();
        let f = FrameRef {
            rgb: &frame.rgb,
            sparse: frame.sparse.as_ref().unwrap(),
            intrinsics: Some(&frame.intrinsics),
        };
        let c = Completer::open("indoor", Device::Cpu).unwrap();
        let plain = c.complete(&[f]).unwrap().remove(0);
        let mut times = StageTimes::default();
        let started = Instant::now();
        let timed = c.complete_timed(&[f], &mut times).unwrap().remove(0);
        let wall = started.elapsed();
        assert_eq!(plain.depth.data(), timed.depth.data());
        assert_eq!(plain.std.unwrap().data(), timed.std.unwrap().data());
        let names: Vec<&str> = times.stages.iter().map(|(s, _)| *s).collect();
        assert_eq!(
            names,
            [
                "inputs to tensors, points to the network's size",
                "image to the network's size",
                "network",
                "guided upsampling + refinement, one pass (CPU)",
                "standard deviation upsampling",
                "tensors to depth maps, measured depths kept",
            ]
        );
        // The laps cover the call: together no longer than its wall time, and most of it.
        assert!(times.total() <= wall, "{:?} > {wall:?}", times.total());
        assert!(
            times.total() * 10 >= wall * 9,
            "{:?} of {wall:?}",
            times.total()
        );
    }
}
