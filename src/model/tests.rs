//! Network tests: shapes, the sparse convolution and the aggregation against hand-computed
//! values, gradients, checkpoints, torchvision names, and overfitting one example.

use super::fusion::aggregate;
use super::layers::SparseConv;
use super::resnet::ResNet;
use super::*;
use crate::checkpoint::Completer;
use tch::nn::OptimizerConfig;
use tch::{Device, IndexOp, Kind, Tensor};

fn inputs(n: i64, h: i64, w: i64, seed: i64) -> (Tensor, Tensor) {
    tch::manual_seed(seed);
    let rgb = Tensor::rand([n, 3, h, w], (Kind::Float, Device::Cpu));
    let depth = Tensor::rand([n, 1, h, w], (Kind::Float, Device::Cpu)) * 5.0 + 1.0;
    let keep = Tensor::rand([n, 1, h, w], (Kind::Float, Device::Cpu))
        .lt(0.05)
        .to_kind(Kind::Float);
    (rgb, depth * keep)
}

#[test]
fn every_variant_returns_input_sized_positive_depth_at_odd_sizes() {
    for variant in Variant::ALL {
        let cfg = ModelConfig::preset(Preset::Tiny, variant);
        let c = Completer::new(&cfg, Device::Cpu).unwrap();
        for (h, w) in [(37, 53), (64, 96), (57, 131)] {
            let (rgb, sparse) = inputs(2, h, w, 1);
            for train in [true, false] {
                let out = tch::no_grad(|| c.model.forward_t(&rgb, &sparse, train));
                assert_eq!(
                    out.size(),
                    vec![2, 1, h, w],
                    "{variant} at {h}x{w} train={train}"
                );
                assert!(
                    out.min().double_value(&[]) > 0.0,
                    "{variant}: depth must be positive"
                );
            }
        }
    }
}

#[test]
fn inductive_runs_at_full_kitti_size() {
    let c = Completer::new(
        &ModelConfig::preset(Preset::Tiny, Variant::Inductive),
        Device::Cpu,
    )
    .unwrap();
    let (rgb, sparse) = inputs(1, 375, 1242, 2);
    let out = tch::no_grad(|| c.model.forward_t(&rgb, &sparse, false));
    assert_eq!(out.size(), vec![1, 1, 375, 1242]);
}

#[test]
fn sparse_conv_is_the_normalised_weighted_mean_of_observed_inputs() {
    let vs = nn::VarStore::new(Device::Cpu);
    let conv = SparseConv::new(&vs.root(), 1, 1, 3);
    tch::no_grad(|| {
        let w: Vec<f32> = (1..=9).map(|v| v as f32).collect();
        conv.weight()
            .shallow_clone()
            .copy_(&Tensor::from_slice(&w).view([1, 1, 3, 3]));
    });
    // 3x3 input, observed at (0,0)=2, (1,1)=4, (2,1)=6; the rest unobserved.
    let x = Tensor::from_slice(&[2.0f32, 0., 0., 0., 4., 0., 0., 6., 0.]).view([1, 1, 3, 3]);
    let m = x.gt(0.0).to_kind(Kind::Float);
    let (y, mask) = conv.forward(&x, &m);
    // Centre: weights at (0,0)=1, (1,1)=5, (2,1)=8 -> (1*2 + 5*4 + 8*6) / 3 = 70/3.
    let centre = y.double_value(&[0, 0, 1, 1]);
    assert!((centre - 70.0 / 3.0).abs() < 1e-4, "{centre}");
    // Corner (0,2): window rows -1..1, cols 1..3; only (1,1)=4, under kernel tap (2,0) = 7 -> 28/1.
    assert!((y.double_value(&[0, 0, 0, 2]) - 28.0).abs() < 1e-4);
    // The mask propagates as a 3x3 max-pool: every pixel here has an observed neighbour.
    let expected = m.max_pool2d([3, 3], [1, 1], [1, 1], [1, 1], false);
    assert!(mask.equal(&expected));
    assert_eq!(mask.sum(Kind::Float).double_value(&[]), 9.0);
    // Values at unobserved pixels do not matter.
    let noisy = &x + Tensor::rand([1, 1, 3, 3], (Kind::Float, Device::Cpu)) * 100.0 * (1.0 - &m);
    let (y2, _) = conv.forward(&noisy, &m);
    assert!(y.allclose(&y2, 1e-6, 1e-6, false));
}

#[test]
fn masked_aggregation_is_a_permutation_invariant_mean_over_observations() {
    tch::manual_seed(3);
    let r = Tensor::rand([1, 2, 4, 4], (Kind::Float, Device::Cpu));
    let m = Tensor::from_slice(&[
        1.0f32, 0., 0., 1., 0., 0., 1., 0., 0., 0., 0., 0., 1., 0., 0., 0.,
    ])
    .view([1, 1, 4, 4]);
    let a = aggregate(&r, &m, 2, Aggregation::Masked);
    assert_eq!(a.size(), vec![1, 3, 4, 4]);
    // Top-left patch: only (0,0) observed -> its value; every pixel of the patch gets it.
    for (y, x) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
        assert!((a.double_value(&[0, 0, y, x]) - r.double_value(&[0, 0, 0, 0])).abs() < 1e-6);
    }
    // Top-right patch: (0,3) and (1,2) observed -> their mean; density 2/4.
    let want = (r.double_value(&[0, 1, 0, 3]) + r.double_value(&[0, 1, 1, 2])) / 2.0;
    assert!((a.double_value(&[0, 1, 0, 2]) - want).abs() < 1e-6);
    assert!((a.double_value(&[0, 2, 1, 3]) - 0.5).abs() < 1e-6);
    // Bottom-right patch: nothing observed -> 0 and density 0.
    assert_eq!(a.double_value(&[0, 0, 3, 3]), 0.0);
    assert_eq!(a.double_value(&[0, 2, 3, 3]), 0.0);
    // Permuting pixels (values and mask together) within the patches leaves it unchanged:
    // swap rows inside each 2-row band and columns inside each 2-column band.
    let perm = Tensor::from_slice(&[1i64, 0, 3, 2]);
    let rp = r.index_select(2, &perm).index_select(3, &perm);
    let mp = m.index_select(2, &perm).index_select(3, &perm);
    let ap = aggregate(&rp, &mp, 2, Aggregation::Masked);
    assert!(a.allclose(&ap, 1e-6, 1e-6, false));
}

#[test]
fn plain_aggregation_equals_average_pooling_and_handles_ragged_edges() {
    tch::manual_seed(4);
    let r = Tensor::rand([2, 3, 8, 12], (Kind::Float, Device::Cpu));
    let m = Tensor::ones([2, 1, 8, 12], (Kind::Float, Device::Cpu));
    let a = aggregate(&r, &m, 4, Aggregation::Mean);
    let pooled = r.avg_pool2d([4, 4], [4, 4], [0, 0], false, true, None::<i64>);
    let up = pooled.upsample_nearest2d([8, 12], None, None);
    assert!(a.i((.., 0..3)).allclose(&up, 1e-6, 1e-6, false));
    // 5x7 with patch 4: the last patch column covers 3 pixels and averages just those.
    let r = Tensor::rand([1, 1, 5, 7], (Kind::Float, Device::Cpu));
    let a = aggregate(
        &r,
        &Tensor::ones([1, 1, 5, 7], (Kind::Float, Device::Cpu)),
        4,
        Aggregation::Mean,
    );
    assert_eq!(a.size(), vec![1, 2, 5, 7]);
    let want = r.i((0, 0, 0..4, 4..7)).mean(Kind::Float).double_value(&[]);
    assert!((a.double_value(&[0, 0, 2, 6]) - want).abs() < 1e-6);
}

#[test]
fn every_parameter_of_every_variant_gets_a_gradient() {
    for variant in Variant::ALL {
        let c = Completer::new(&ModelConfig::preset(Preset::Tiny, variant), Device::Cpu).unwrap();
        let (rgb, sparse) = inputs(2, 40, 56, 5);
        let out = c.model.forward_t(&rgb, &sparse, true);
        out.mean(Kind::Float).backward();
        for (name, t) in c.vs.variables() {
            if t.requires_grad() {
                let g = t.grad();
                assert!(g.defined(), "{variant}: {name} has no gradient");
                assert!(
                    g.abs().sum(Kind::Float).double_value(&[]) > 0.0,
                    "{variant}: {name} has a zero gradient"
                );
            }
        }
    }
}

#[test]
fn save_then_load_gives_bit_identical_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = ModelConfig::preset(Preset::Tiny, Variant::Inductive);
    tch::manual_seed(9);
    let a = Completer::new(&cfg, Device::Cpu).unwrap();
    a.save(dir.path()).unwrap();
    tch::manual_seed(10);
    let b = Completer::load(dir.path(), Device::Cpu).unwrap();
    assert_eq!(b.model.config, cfg);
    let (rgb, sparse) = inputs(1, 33, 47, 6);
    let ya = tch::no_grad(|| a.model.forward_t(&rgb, &sparse, false));
    let yb = tch::no_grad(|| b.model.forward_t(&rgb, &sparse, false));
    assert!(ya.equal(&yb));
    // A missing weights file is a clear error.
    std::fs::remove_file(dir.path().join(crate::checkpoint::WEIGHTS_FILE)).unwrap();
    let err = Completer::load(dir.path(), Device::Cpu)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("model.safetensors"), "{err}");
}

#[test]
fn resnet_parameter_counts_match_torchvision() {
    // torchvision resnet18 / resnet50 have 11,689,512 / 25,557,032 parameters with the 1000-way
    // fc layer (513,000 / 2,049,000), which the encoder drops.
    for (depth, want) in [(18, 11_689_512 - 513_000), (50, 25_557_032 - 2_049_000)] {
        let vs = nn::VarStore::new(Device::Cpu);
        let _ = ResNet::new(&vs.root(), depth, 3);
        assert_eq!(parameter_count(&vs), want, "resnet{depth}");
    }
}

#[test]
fn a_torchvision_state_dict_sets_the_encoder() {
    // Build a state_dict with torchvision's 122 resnet18 keys (incl. fc and num_batches_tracked).
    let src = nn::VarStore::new(Device::Cpu);
    tch::manual_seed(11);
    let _ = ResNet::new(&src.root(), 18, 3);
    let mut named: Vec<(String, Tensor)> = src
        .variables()
        .into_iter()
        .map(|(k, v)| (k, v.detach() + 0.5))
        .collect();
    for k in named
        .iter()
        .filter(|(k, _)| k.ends_with("running_var"))
        .map(|(k, _)| k.clone())
        .collect::<Vec<_>>()
    {
        named.push((
            k.replace("running_var", "num_batches_tracked"),
            Tensor::from(7i64),
        ));
    }
    named.push((
        "fc.weight".into(),
        Tensor::zeros([1000, 512], (Kind::Float, Device::Cpu)),
    ));
    named.push((
        "fc.bias".into(),
        Tensor::zeros([1000], (Kind::Float, Device::Cpu)),
    ));
    assert_eq!(named.len(), 122);
    for key in [
        "conv1.weight",
        "bn1.running_mean",
        "layer1.0.conv1.weight",
        "layer2.0.downsample.0.weight",
        "layer2.0.downsample.1.running_var",
        "layer4.1.bn2.bias",
    ] {
        assert!(
            named.iter().any(|(k, _)| k == key),
            "torchvision key {key} missing"
        );
    }
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("resnet18.safetensors");
    Tensor::write_safetensors(&named, &file).unwrap();

    // RGB model: every encoder tensor equals the file's.
    let c = Completer::new(
        &ModelConfig::preset(Preset::Tiny, Variant::Rgb),
        Device::Cpu,
    )
    .unwrap();
    assert_eq!(
        load_torchvision_encoder(&c.vs, &file, "context.encoder").unwrap(),
        100
    );
    let vars = c.vs.variables();
    for (k, v) in &named {
        if let Some(dst) = vars.get(&format!("context.encoder.{k}")) {
            assert!(dst.equal(v), "{k} not set");
        }
    }
    // RGB-D model: conv1's first three input channels come from the file.
    let d = Completer::new(
        &ModelConfig::preset(Preset::Tiny, Variant::EarlyFu),
        Device::Cpu,
    )
    .unwrap();
    load_torchvision_encoder(&d.vs, &file, "context.encoder").unwrap();
    let w = d.vs.variables()["context.encoder.conv1.weight"].shallow_clone();
    let src_w = &named.iter().find(|(k, _)| k == "conv1.weight").unwrap().1;
    assert!(w.narrow(1, 0, 3).equal(src_w));
    // A wrong prefix is an error naming the key.
    let err = load_torchvision_encoder(&c.vs, &file, "nope")
        .unwrap_err()
        .to_string();
    assert!(err.contains("nope."), "{err}");
}

#[test]
fn config_round_trips_through_json_and_bad_values_name_the_field() {
    let cfg = ModelConfig::paper(Variant::Late);
    let back: ModelConfig = serde_json::from_str(&serde_json::to_string(&cfg).unwrap()).unwrap();
    assert_eq!(back, cfg);
    let mut bad = cfg.clone();
    bad.context.resnet = 20;
    assert!(
        bad.validate()
            .unwrap_err()
            .to_string()
            .contains("context.resnet")
    );
    let mut bad = cfg;
    bad.depth.kernels = vec![7, 4];
    assert!(
        bad.validate()
            .unwrap_err()
            .to_string()
            .contains("depth.kernels")
    );
    assert!(serde_json::from_str::<ModelConfig>(r#"{"variant":"inductive","bogus":1}"#).is_err());
}

#[test]
fn a_tiny_model_overfits_one_example() {
    tch::manual_seed(12);
    let (h, w) = (48i64, 64i64);
    let rgb = Tensor::rand([1, 3, h, w], (Kind::Float, Device::Cpu));
    // A slanted plane 2..4 m, sampled at 5% of the pixels.
    let ramp =
        Tensor::arange(w, (Kind::Float, Device::Cpu)).view([1, 1, 1, w]) / (w as f64) * 2.0 + 2.0;
    let depth = ramp.expand([1, 1, h, w], false).contiguous();
    let keep = Tensor::rand([1, 1, h, w], (Kind::Float, Device::Cpu))
        .lt(0.05)
        .to_kind(Kind::Float);
    let sparse = &depth * keep;
    let c = Completer::new(
        &ModelConfig::preset(Preset::Tiny, Variant::Inductive),
        Device::Cpu,
    )
    .unwrap();
    let mut opt = nn::Adam::default().build(&c.vs, 3e-3).unwrap();
    let loss_at = |train| {
        (c.model.forward_t(&rgb, &sparse, train) - &depth)
            .abs()
            .mean(Kind::Float)
    };
    let first = tch::no_grad(|| loss_at(true)).double_value(&[]);
    for _ in 0..300 {
        let loss = loss_at(true);
        opt.backward_step(&loss);
    }
    let last = tch::no_grad(|| loss_at(true)).double_value(&[]);
    assert!(last < first / 10.0, "L1 went from {first} to {last}");
}

#[test]
fn observed_depth_norm_makes_the_output_scale_with_the_lidar() {
    // With the unit taken from the observations, scaling every measured depth by k scales the
    // prediction by k: the network predicts relative depth and the LIDAR sets the scale.
    let mut cfg = ModelConfig::preset(Preset::Tiny, Variant::Inductive);
    cfg.depth_norm = DepthNorm::Observed;
    cfg.fusion.global = true;
    let c = Completer::new(&cfg, Device::Cpu).unwrap();
    let (rgb, sparse) = inputs(2, 40, 52, 13);
    let y1 = tch::no_grad(|| c.model.forward_t(&rgb, &sparse, false));
    let y3 = tch::no_grad(|| c.model.forward_t(&rgb, &(&sparse * 3.0), false));
    assert!((y1 * 3.0).allclose(&y3, 1e-4, 1e-4, false));
    // An image without any observation falls back to depth_scale rather than dividing by zero.
    let none = sparse.zeros_like();
    let y0 = tch::no_grad(|| c.model.forward_t(&rgb, &none, false));
    assert_eq!(
        i64::try_from(y0.isfinite().logical_not().sum(Kind::Int64)).unwrap(),
        0
    );
}

#[test]
fn global_mean_averages_every_observation_of_the_image() {
    use super::fusion::global_mean;
    let r = Tensor::from_slice(&[1.0f32, 2., 3., 4., 5., 6.]).view([1, 1, 2, 3]);
    let m = Tensor::from_slice(&[1.0f32, 0., 1., 0., 0., 1.]).view([1, 1, 2, 3]);
    let g = global_mean(&r, &m);
    // (1 + 3 + 6) / 3 everywhere.
    assert!(g.allclose(
        &Tensor::full([1, 1, 2, 3], 10.0 / 3.0, (Kind::Float, Device::Cpu)),
        1e-6,
        1e-6,
        false
    ));
    // Invariant to any permutation of the pixels.
    let perm = Tensor::from_slice(&[5i64, 3, 1, 0, 4, 2]);
    let gp = global_mean(
        &r.view([1, 1, 6]).index_select(2, &perm).view([1, 1, 2, 3]),
        &m.view([1, 1, 6]).index_select(2, &perm).view([1, 1, 2, 3]),
    );
    assert!(g.allclose(&gp, 1e-6, 1e-6, false));
}
