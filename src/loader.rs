//! Batches for training and evaluation: each sample is read, augmented and sparsified on a
//! worker pool, as a pure function of (seed, epoch, sample index), so a batch is the same
//! whatever the thread count and a resumed run sees the data it would have seen. The next batch
//! is prepared in the background while the current one trains (at most two batches in memory).

use crate::convert::{depth_tensor, rgb_tensor};
use crate::error::{Error, Result};
use depthfuse_core::data::Dataset;
use depthfuse_core::data::sparsify::Sparsifier;
use depthfuse_core::data::transform::TransformConfig;
use depthfuse_core::{DepthMap, Rng, Sample};
use rayon::prelude::*;
use std::sync::Arc;
use tch::{Device, Tensor};

/// A batch: rgb (N, 3, H, W) in [0, 1], sparse and ground truth (N, 1, H, W) metres.
pub struct Batch {
    /// Camera images.
    pub rgb: Tensor,
    /// Sparse input depth (0 = none).
    pub sparse: Tensor,
    /// Ground truth (0 = invalid).
    pub depth: Tensor,
    /// Frame ids.
    pub ids: Vec<String>,
}

impl Batch {
    /// Moves the batch to `device`.
    pub fn to_device(self, device: Device) -> Batch {
        Batch {
            rgb: self.rgb.to_device(device),
            sparse: self.sparse.to_device(device),
            depth: self.depth.to_device(device),
            ids: self.ids,
        }
    }
}

/// A prepared frame before batching.
pub struct Prepared {
    /// The transformed sample (rgb, ground truth, intrinsics, id).
    pub sample: Sample,
    /// The sparsifier's output.
    pub sparse: DepthMap,
}

/// Reads, transforms and sparsifies samples of one dataset.
pub struct Pipeline {
    /// The frames.
    pub dataset: Arc<dyn Dataset>,
    /// Augmentation (or the val transform); None keeps frames at their native size.
    pub transform: Option<TransformConfig>,
    /// How sparse input is made.
    pub sparsifier: Sparsifier,
    /// Base seed.
    pub seed: u64,
    pool: Arc<rayon::ThreadPool>,
}

impl Pipeline {
    /// A pipeline with `workers` threads preparing samples.
    pub fn new(
        dataset: Arc<dyn Dataset>,
        transform: Option<TransformConfig>,
        sparsifier: Sparsifier,
        seed: u64,
        workers: usize,
    ) -> Result<Self> {
        if dataset.is_empty() {
            return Err(Error::Invalid(format!("{}: no frames", dataset.describe())));
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(workers.max(1))
            .thread_name(|i| format!("loader-{i}"))
            .build()
            .map_err(|e| Error::Invalid(format!("loader threads: {e}")))?;
        Ok(Pipeline {
            dataset,
            transform,
            sparsifier,
            seed,
            pool: Arc::new(pool),
        })
    }

    /// Frame `index` as seen in `epoch`: read, transform and sparsify with the RNG stream of
    /// (seed, epoch, index).
    pub fn prepare(&self, epoch: usize, index: usize) -> Result<Prepared> {
        let mut rng = Rng::fork(self.seed, ((epoch as u64) << 32) | index as u64);
        let mut sample = self.dataset.get_in_epoch(epoch, index)?;
        if let Some(t) = &self.transform {
            sample = t.apply(sample, &mut rng)?;
        }
        let sparse = self.sparsifier.apply(&sample, &mut rng)?;
        Ok(Prepared { sample, sparse })
    }

    /// Prepares `indices` in parallel, in order.
    pub fn prepare_many(&self, epoch: usize, indices: &[usize]) -> Result<Vec<Prepared>> {
        self.pool.install(|| {
            indices
                .par_iter()
                .map(|&i| self.prepare(epoch, i))
                .collect()
        })
    }

    /// A batch of `indices` (all frames must have one size: use a transform to a fixed size).
    pub fn batch(&self, epoch: usize, indices: &[usize]) -> Result<Batch> {
        collate(&self.prepare_many(epoch, indices)?)
    }

    /// The order of the first `limit` frames in `epoch`: shuffled by (seed, epoch) when `shuffle`.
    pub fn order(&self, epoch: usize, shuffle: bool, limit: usize) -> Vec<usize> {
        let mut order: Vec<usize> = (0..self.dataset.len().min(limit)).collect();
        if shuffle {
            Rng::fork(self.seed ^ 0x5EED, epoch as u64).shuffle(&mut order);
        }
        order
    }
}

/// Stacks prepared frames into tensors.
pub fn collate(items: &[Prepared]) -> Result<Batch> {
    let first = items
        .first()
        .ok_or_else(|| Error::Invalid("empty batch".into()))?;
    let (w, h) = (first.sample.rgb.width(), first.sample.rgb.height());
    for p in items {
        if p.sample.rgb.width() != w || p.sample.rgb.height() != h {
            return Err(Error::Invalid(format!(
                "frame {} is {}x{}, others {w}x{h}: give a fixed --size to batch frames of different sizes",
                p.sample.id,
                p.sample.rgb.width(),
                p.sample.rgb.height()
            )));
        }
    }
    let rgb: Vec<Tensor> = items.iter().map(|p| rgb_tensor(&p.sample.rgb)).collect();
    let sparse: Vec<Tensor> = items.iter().map(|p| depth_tensor(&p.sparse)).collect();
    let depth: Vec<Tensor> = items
        .iter()
        .map(|p| depth_tensor(&p.sample.depth))
        .collect();
    Ok(Batch {
        rgb: Tensor::stack(&rgb, 0),
        sparse: Tensor::stack(&sparse, 0),
        depth: Tensor::stack(&depth, 0),
        ids: items.iter().map(|p| p.sample.id.clone()).collect(),
    })
}

/// Which part of every batch this process reads: rank `rank` of `world` data-parallel
/// processes takes the `rank`-th slice of each global batch of `world` x the batch size, so the
/// ranks' batches of one step are disjoint and together are the batch a single process with
/// `world` times the batch size would read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// This process's rank.
    pub rank: usize,
    /// Number of processes.
    pub world: usize,
}

impl Shard {
    /// One process reads everything.
    pub const WHOLE: Shard = Shard { rank: 0, world: 1 };
}

/// Iterates the batches of one epoch, preparing batch k+1 on a background thread while the
/// caller uses batch k. Starts at batch `skip` (to resume inside an epoch) and uses the first
/// `limit` frames; reads only `shard`'s slice of each batch.
pub fn epoch_batches(
    pipeline: Arc<Pipeline>,
    epoch: usize,
    batch_size: usize,
    shuffle: bool,
    skip: usize,
    limit: usize,
    shard: Shard,
) -> impl Iterator<Item = Result<Batch>> {
    let order = pipeline.order(epoch, shuffle, limit);
    let chunks: Vec<Vec<usize>> = shard_batches(&order, batch_size, !shuffle, shard)
        .into_iter()
        .skip(skip)
        .collect();
    let (tx, rx) = std::sync::mpsc::sync_channel::<Result<Batch>>(1);
    std::thread::spawn(move || {
        for chunk in chunks {
            let b = pipeline.batch(epoch, &chunk);
            let stop = b.is_err();
            if tx.send(b).is_err() || stop {
                break;
            }
        }
    });
    rx.into_iter()
}

/// `shard`'s batches of `order`: global batches of `batch_size` x `shard.world` frames, the
/// `shard.rank`-th slice of each. The ragged last global batch is dropped unless `keep_last`
/// (as PyTorch's drop_last in training: BatchNorm dislikes a batch of one).
pub fn shard_batches(
    order: &[usize],
    batch_size: usize,
    keep_last: bool,
    shard: Shard,
) -> Vec<Vec<usize>> {
    let global = batch_size * shard.world;
    order
        .chunks(global)
        .filter(|c| keep_last || c.len() == global)
        .map(|c| {
            let lo = (shard.rank * batch_size).min(c.len());
            c[lo..(lo + batch_size).min(c.len())].to_vec()
        })
        .filter(|c| !c.is_empty())
        .collect()
}

/// Number of batches `epoch_batches` yields for `n` frames.
pub fn batches_per_epoch(n: usize, batch_size: usize, shuffle: bool) -> usize {
    if shuffle {
        n / batch_size
    } else {
        n.div_ceil(batch_size)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rendered_training_data_is_fresh_every_epoch_and_the_same_on_a_rerun() {
        use depthfuse_core::data::Split;
        use depthfuse_core::synth::dataset::SynthDataset;
        let spec = "synth:indoor,size=24x32,frames=4,val=2";
        let ds: Arc<dyn Dataset> = Arc::new(SynthDataset::open(spec, Split::Train).unwrap());
        let p = Pipeline::new(ds.clone(), None, Sparsifier::Uniform(20), 3, 2).unwrap();
        let a = p.prepare(0, 1).unwrap();
        let b = p.prepare(1, 1).unwrap();
        assert_ne!(
            a.sample.depth, b.sample.depth,
            "epoch 1 renders other frames"
        );
        assert_eq!(b.sample.depth, ds.get_in_epoch(1, 1).unwrap().depth);
        let again = Pipeline::new(ds, None, Sparsifier::Uniform(20), 3, 1).unwrap();
        let c = again.prepare(1, 1).unwrap();
        assert_eq!(
            (c.sample.rgb, c.sparse),
            (b.sample.rgb, b.sparse),
            "a pure function"
        );
    }

    #[test]
    fn rank_shards_are_disjoint_and_together_the_single_process_batches() {
        let order: Vec<usize> = (0..23).rev().collect();
        let whole = shard_batches(&order, 6, false, Shard::WHOLE);
        // 23 frames in batches of 6: three batches, the ragged 5 dropped.
        assert_eq!(whole.len(), 3);
        assert_eq!(whole[0], vec![22, 21, 20, 19, 18, 17]);
        let ranks: Vec<Vec<Vec<usize>>> = (0..3)
            .map(|rank| shard_batches(&order, 2, false, Shard { rank, world: 3 }))
            .collect();
        for (step, batch) in whole.iter().enumerate() {
            // Step k of the ranks, in rank order, is step k of one process with 3x the batch.
            let joined: Vec<usize> = ranks.iter().flat_map(|r| r[step].clone()).collect();
            assert_eq!(&joined, batch);
        }
        assert!(ranks.iter().all(|r| r.len() == whole.len()));
        // Evaluation keeps the ragged end: the last rank may get a short or no slice.
        let tail = shard_batches(&order, 2, true, Shard { rank: 2, world: 3 });
        assert_eq!(tail.last().unwrap(), &vec![0]);
    }
}
