//! Network tests: shapes, the sparse convolution and the aggregation against hand-computed
//! values, gradients, checkpoints, torchvision names, and overfitting one example.

use super::fusion::aggregate;
use super::layers::SparseConv;
use super::resnet::ResNet;
use super::*;
use crate::model::checkpoint::Network;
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
        let c = Network::new(&cfg, Device::Cpu).unwrap();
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
    let c = Network::new(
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
    let conv = SparseConv::new(&vs.root(), 1, 1, 3, 1.0);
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
    // Where no observation is in the window the output is 0, not the bias: observed only at
    // (0,0) in a 4x4 image, the 3x3 windows of (2..4, 2..4) see nothing.
    let _ = tch::no_grad(|| conv_bias(&vs).fill_(0.5));
    let x = Tensor::zeros([1, 1, 4, 4], (Kind::Float, Device::Cpu));
    let _ = x.i((0, 0, 0, 0)).fill_(2.0);
    let m = x.gt(0.0).to_kind(Kind::Float);
    let (y, mask) = conv.forward(&x, &m);
    // (0,0): only tap (1,1) = 5 sees it -> 5 * 2 / 1 + 0.5.
    assert!((y.double_value(&[0, 0, 0, 0]) - 10.5).abs() < 1e-4);
    assert_eq!(y.double_value(&[0, 0, 3, 3]), 0.0);
    assert_eq!(mask.sum(Kind::Float).double_value(&[]), 4.0);
}

fn conv_bias(vs: &nn::VarStore) -> Tensor {
    vs.variables()
        .into_iter()
        .find(|(n, _)| n.ends_with("bias"))
        .expect("a bias")
        .1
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
        let c = Network::new(&ModelConfig::preset(Preset::Tiny, variant), Device::Cpu).unwrap();
        let (rgb, sparse) = inputs(2, 40, 56, 5);
        // The output heads start at 0, so only they learn on the first step; after it, all.
        let mut opt = nn::Sgd::default().build(&c.vs, 1e-2).unwrap();
        opt.backward_step(&c.model.forward_t(&rgb, &sparse, true).mean(Kind::Float));
        opt.zero_grad();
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
    let a = Network::new(&cfg, Device::Cpu).unwrap();
    a.save(dir.path()).unwrap();
    tch::manual_seed(10);
    let b = Network::load(dir.path(), Device::Cpu).unwrap();
    assert_eq!(b.model.config, cfg);
    let (rgb, sparse) = inputs(1, 33, 47, 6);
    let ya = tch::no_grad(|| a.model.forward_t(&rgb, &sparse, false));
    let yb = tch::no_grad(|| b.model.forward_t(&rgb, &sparse, false));
    assert!(ya.equal(&yb));
    // A missing weights file is a clear error.
    std::fs::remove_file(dir.path().join(crate::model::checkpoint::WEIGHTS_FILE)).unwrap();
    let err = Network::load(dir.path(), Device::Cpu)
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
    let c = Network::new(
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
    let d = Network::new(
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
    let c = Network::new(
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
    let c = Network::new(&cfg, Device::Cpu).unwrap();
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

/// Sparse input on a 96x128 image: one planar scan line (row 60, a room's depth profile) or
/// `n` uniform random points (depths 1-6 m). Depth is normalised by its mean, as the network's
/// `observed` unit does (the ratios below do not depend on the unit: bias 0, ReLU homogeneous).
fn scan_inputs(line: bool, n: i64, seed: i64) -> (Tensor, Tensor) {
    let (h, w) = (96i64, 128i64);
    tch::manual_seed(seed);
    let opts = (Kind::Float, Device::Cpu);
    let sparse = if line {
        // A wall at 4 m seen at an angle, a cupboard at 2.5 m in columns 40..70.
        let x = Tensor::arange(w, opts) / (w as f64);
        let row = (x * 2.0 + 3.0).view([w]);
        let _ = row.narrow(0, 40, 30).fill_(2.5);
        let s = Tensor::zeros([1, 1, h, w], opts);
        s.narrow(2, 60, 1).copy_(&row.view([1, 1, 1, w]));
        s
    } else {
        let idx = Tensor::randperm(h * w, (Kind::Int64, Device::Cpu)).narrow(0, 0, n);
        let values = Tensor::rand([n], opts) * 5.0 + 1.0;
        Tensor::zeros([h * w], opts)
            .index_put(&[Some(idx)], &values, false)
            .view([1, 1, h, w])
    };
    let mask = sparse.gt(0.0).to_kind(Kind::Float);
    let mean = sparse.sum(Kind::Float) / mask.sum(Kind::Float);
    (sparse / mean, mask)
}

/// Standard deviation and root mean square of `x` (N, C, H, W) over the pixels where `m` = 1.
fn masked_stats(x: &Tensor, m: &Tensor) -> (f64, f64) {
    let sel = m.expand_as(x).gt(0.5);
    let v = x.masked_select(&sel);
    let rms = v.square().mean(Kind::Float).sqrt().double_value(&[]);
    (v.std(true).double_value(&[]), rms)
}

/// Per sparse layer of `net`: (input std, output std, input rms, output rms), inputs as
/// DepthNet::forward feeds them (ReLU'd features zeroed outside the propagated mask).
fn sparse_layer_stats(
    net: &super::depth::DepthNet,
    d: &Tensor,
    m: &Tensor,
) -> Vec<(f64, f64, f64, f64)> {
    let (mut x, mut mask) = (d.shallow_clone(), m.shallow_clone());
    let mut stats = Vec::new();
    for layer in net.layers() {
        let (y, m2) = layer.forward(&x, &mask);
        let (si, ri) = masked_stats(&x, &mask);
        let (so, ro) = masked_stats(&y, &m2);
        stats.push((si, so, ri, ro));
        x = y.relu();
        mask = m2;
    }
    stats
}

#[test]
fn sparse_layers_keep_the_activation_scale_at_init() {
    // Regression: with the default conv init (scaled for a sum over k*k*c_in taps) each layer's
    // output was about 0.1x its input and five layers left 1e-4 of the depth signal. And no
    // channel may be dead everywhere (a failure of kernels constant over their taps).
    // Scale = root mean square over the observed pixels, for every layer; the standard deviation
    // too from the second layer on. (The first layer's input is depth, positive: its std is its
    // spread around the mean, which no zero-mean init maps to; a constant depth has std 0.)
    for (name, line, n) in [("scan line", true, 0), ("uniform:200", false, 200)] {
        for seed in 1..=5 {
            let (d, m) = scan_inputs(line, n, seed);
            let vs = nn::VarStore::new(Device::Cpu);
            let net = super::depth::DepthNet::new(&vs.root(), &DepthConfig::default());
            let stats = sparse_layer_stats(&net, &d, &m);
            assert_eq!(stats.len(), 5);
            let (feat, mask) = net.forward(&d, &m);
            let active = (feat * mask).amax([0i64, 2, 3].as_slice(), false).gt(0.0);
            assert_eq!(
                active.sum(Kind::Int64).int64_value(&[]),
                16,
                "{name} seed {seed}"
            );
            for (i, &(std_in, std_out, rms_in, rms_out)) in stats.iter().enumerate() {
                let what = format!("{name} seed {seed} layer {i}: {stats:.3?}");
                assert!((0.3..=3.0).contains(&(rms_out / rms_in)), "rms: {what}");
                if i > 0 {
                    assert!((0.3..=3.0).contains(&(std_out / std_in)), "std: {what}");
                }
            }
        }
    }
}

#[test]
fn batch_norms_start_as_identity_and_encoder_convs_use_torchvision_init() {
    // Regression: tch's BatchNormConfig::default() draws the weight uniformly in [0, 1].
    for variant in [Variant::Inductive, Variant::EarlyMa, Variant::EarlyFu] {
        tch::manual_seed(14);
        let c = Network::new(&ModelConfig::preset(Preset::Small, variant), Device::Cpu).unwrap();
        let vars = c.vs.variables();
        let mut bns = 0;
        for (name, t) in &vars {
            // BatchNorm weights are the only 1-d `weight`s (conv weights are 4-d).
            if let Some(base) = name.strip_suffix(".weight")
                && t.dim() == 1
            {
                assert!(t.eq(1.0).all().int64_value(&[]) == 1, "{variant}: {name}");
                let bias = &vars[&format!("{base}.bias")];
                assert!(
                    bias.eq(0.0).all().int64_value(&[]) == 1,
                    "{variant}: {base}.bias"
                );
                bns += 1;
            }
        }
        // ResNet-18 has 20 BatchNorms; the decoders add theirs.
        assert!(bns > 20, "{variant}: only {bns} BatchNorms found");
        // Every encoder conv: Kaiming normal, fan_out, ReLU gain -> std sqrt(2 / (c_out k^2)).
        let prefix = if variant == Variant::EarlyMa {
            "ma.encoder."
        } else {
            "context.encoder."
        };
        let mut convs = 0;
        for (name, t) in vars
            .iter()
            .filter(|(n, t)| n.starts_with(prefix) && t.dim() == 4)
        {
            let s = t.size();
            let want = (2.0 / (s[0] * s[2] * s[3]) as f64).sqrt();
            let std = t.std(true).double_value(&[]);
            let mean = t.mean(Kind::Float).double_value(&[]);
            assert!(
                (std / want - 1.0).abs() < 0.05,
                "{name}: std {std}, want {want}"
            );
            assert!(mean.abs() < 0.05 * want, "{name}: mean {mean}");
            convs += 1;
        }
        assert_eq!(convs, 20, "{variant}: ResNet-18 has 20 convs");
    }
}

#[test]
fn upproj_relu_clips_the_residual_sum_when_on() {
    use super::context::ResUpProj;
    let (rgb, sparse) = inputs(2, 9, 11, 15);
    let x = Tensor::cat(&[rgb, sparse], 1).repeat([1, 2, 1, 1]); // 8 channels
    let out = |relu: bool| {
        tch::manual_seed(16);
        let vs = nn::VarStore::new(Device::Cpu);
        let block = ResUpProj::new(&vs.root(), 8, 6, true, relu);
        tch::no_grad(|| block.forward_t(&x, None, (18, 22), false))
    };
    let (plain, clipped) = (out(false), out(true));
    assert_eq!(clipped.size(), vec![2, 6, 18, 22]);
    assert!(
        plain.min().double_value(&[]) < 0.0,
        "the plain sum has negatives"
    );
    assert!(clipped.min().double_value(&[]) >= 0.0);
    assert!(clipped.equal(&plain.relu()));
    // As a config field it changes the context network's features, and round-trips.
    let mut cfg = ModelConfig::preset(Preset::Tiny, Variant::Rgb);
    let (rgb, _) = inputs(1, 40, 48, 17);
    let features = |cfg: &ModelConfig| {
        tch::manual_seed(18);
        let vs = nn::VarStore::new(Device::Cpu);
        let net = super::context::ContextNet::new(&vs.root(), &cfg.context, 3);
        tch::no_grad(|| net.forward_t(&rgb, false))
    };
    let before = features(&cfg);
    cfg.context.upproj_relu = true;
    let after = features(&cfg);
    assert_eq!(before.size(), after.size());
    assert!(!before.allclose(&after, 1e-4, 1e-4, false));
    let back: ModelConfig = serde_json::from_str(&serde_json::to_string(&cfg).unwrap()).unwrap();
    assert!(back.context.upproj_relu);
    // A config written before the field existed loads with it off.
    let old: ModelConfig =
        serde_json::from_str(r#"{"variant":"inductive","context":{"resnet":18}}"#).unwrap();
    assert!(!old.context.upproj_relu);
    assert_eq!(old.prior, Prior::None);
}

#[test]
fn load_parts_names_every_mismatch_unless_a_partial_load_is_asked_for() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = ModelConfig::preset(Preset::Tiny, Variant::Inductive);
    tch::manual_seed(19);
    let src = Network::new(&cfg, Device::Cpu).unwrap();
    src.save(dir.path()).unwrap();
    let src_vars = src.vs.variables();

    // The same network: everything under the prefix is copied.
    tch::manual_seed(20);
    let mut same = Network::new(&cfg, Device::Cpu).unwrap();
    let loaded = same.load_parts(dir.path(), &["context."], false).unwrap();
    assert!(loaded.skipped.is_empty());
    let n_context = src_vars
        .keys()
        .filter(|k| k.starts_with("context."))
        .count();
    assert_eq!(loaded.copied, n_context);
    assert!(
        same.vs.variables()["context.encoder.conv1.weight"]
            .equal(&src_vars["context.encoder.conv1.weight"])
    );

    // Another width of context features: `context.out` differs in shape.
    let mut other_cfg = cfg.clone();
    other_cfg.context.out_channels = 8;
    tch::manual_seed(21);
    let mut other = Network::new(&other_cfg, Device::Cpu).unwrap();
    let before = other.vs.variables();
    let before_conv1 = before["context.encoder.conv1.weight"].copy();
    let err = other
        .load_parts(dir.path(), &["context."], false)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains(
            "`context.out.weight`: shape [4, 2, 3, 3] in the file, [8, 2, 3, 3] in the network"
        ),
        "{err}"
    );
    assert!(
        err.contains("`context.out.bias`: shape [4] in the file, [8] in the network"),
        "{err}"
    );
    assert!(err.contains("--allow-partial-init"), "{err}");
    // Nothing was copied.
    assert!(other.vs.variables()["context.encoder.conv1.weight"].equal(&before_conv1));

    // Asked for: what fits is copied, the rest keeps its initialisation and is reported.
    let out_w = before["context.out.weight"].copy();
    let loaded = other.load_parts(dir.path(), &["context."], true).unwrap();
    assert_eq!(loaded.copied, n_context - 2);
    assert_eq!(loaded.skipped.len(), 2, "{:?}", loaded.skipped);
    let after = other.vs.variables();
    assert!(after["context.encoder.conv1.weight"].equal(&src_vars["context.encoder.conv1.weight"]));
    assert!(after["context.out.weight"].equal(&out_w));

    // Variables the network has under the prefix but the file lacks are mismatches too.
    let mut global_cfg = cfg.clone();
    global_cfg.fusion.global = true;
    let mut g = Network::new(&global_cfg, Device::Cpu).unwrap();
    let err = g
        .load_parts(dir.path(), &["fusion."], false)
        .unwrap_err()
        .to_string();
    assert!(err.contains("fusion.prediction.0.conv1.weight"), "{err}");
    // And a checkpoint with nothing under the prefix is an error even for a partial load.
    assert!(g.load_parts(dir.path(), &["nope."], true).is_err());
}

#[test]
fn the_nearest_prior_is_the_nearest_baseline_fill() {
    use depthfuse_core::DepthMap;
    use depthfuse_core::baselines::nearest;
    // A hand-made 4x6 map with three points, and an empty one in the same batch.
    let mut map = DepthMap::zeros(6, 4);
    map.set(0, 0, 2.0);
    map.set(5, 1, 7.0);
    map.set(2, 3, 4.0);
    let t = Tensor::stack(
        &[
            crate::convert::depth_tensor(&map),
            Tensor::zeros([1, 4, 6], (Kind::Float, Device::Cpu)),
        ],
        0,
    );
    let p = prior::nearest_fill(&t);
    assert_eq!(p.size(), vec![2, 1, 4, 6]);
    let want = nearest::fill(&map).unwrap();
    let got = Vec::<f32>::try_from(p.get(0).view([-1])).unwrap();
    assert_eq!(got, want.data());
    // By hand: the first row is 2 2 2 7 7 7 ((3, 0) is sqrt(5) from (5, 1), 3 from (0, 0)),
    // the last row 4 4 4 4 4 7 ((5, 3) is 2 from (5, 1), 3 from (2, 3)).
    assert_eq!(&got[0..6], &[2.0, 2.0, 2.0, 7.0, 7.0, 7.0]);
    assert_eq!(&got[18..24], &[4.0, 4.0, 4.0, 4.0, 4.0, 7.0]);
    // Nothing observed: zeros (the model then uses its unit depth).
    assert_eq!(p.get(1).abs().sum(Kind::Float).double_value(&[]), 0.0);
}

fn with_prior(variant: Variant) -> ModelConfig {
    let mut cfg = ModelConfig::preset(Preset::Tiny, variant);
    cfg.prior = Prior::Nearest;
    cfg
}

#[test]
fn with_a_prior_every_variant_starts_at_the_nearest_fill_at_any_size() {
    for variant in Variant::ALL {
        if variant == Variant::Rgb {
            let err = with_prior(variant).validate().unwrap_err().to_string();
            assert!(err.contains("prior"), "{err}");
            continue;
        }
        for norm in [DepthNorm::Fixed, DepthNorm::Observed] {
            let mut cfg = with_prior(variant);
            cfg.depth_norm = norm;
            let c = Network::new(&cfg, Device::Cpu).unwrap();
            for (h, w) in [(37, 53), (57, 131)] {
                let (rgb, sparse) = inputs(2, h, w, 22);
                let fill = prior::nearest_fill(&sparse);
                for train in [true, false] {
                    let out = tch::no_grad(|| c.model.forward_t(&rgb, &sparse, train));
                    assert_eq!(out.size(), vec![2, 1, h, w], "{variant} {h}x{w}");
                    assert!(
                        out.allclose(&fill, 1e-5, 1e-5, false),
                        "{variant} {norm:?} {h}x{w} train={train}: max diff {}",
                        (&out - &fill).abs().max().double_value(&[])
                    );
                }
            }
        }
    }
}

#[test]
fn a_prior_network_predicts_frames_trains_and_keeps_the_lidar_scale_invariance() {
    use depthfuse_core::baselines::nearest;
    use depthfuse_core::{DepthMap, Rgb};
    // Inference path: Completer::predict on an odd-sized frame gives the fill at init.
    let c = crate::infer::Completer::from_network(
        Network::new(&with_prior(Variant::Inductive), Device::Cpu).unwrap(),
    );
    let (w, h) = (29usize, 23usize);
    let rgb = Rgb::new(w, h, (0..3 * w * h).map(|i| (i % 7) as f32 / 7.0).collect()).unwrap();
    let mut sparse = DepthMap::zeros(w, h);
    for (x, y, d) in [(3, 4, 2.0), (20, 5, 3.5), (11, 19, 6.0), (27, 22, 1.5)] {
        sparse.set(x, y, d);
    }
    let dense = c.predict(&rgb, &sparse).unwrap().depth;
    let want = nearest::fill(&sparse).unwrap();
    for (a, b) in dense.data().iter().zip(want.data()) {
        assert!((a - b).abs() <= 1e-5 * b, "{a} vs {b}");
    }
    // An image without observations gets the unit depth, finite.
    let none = c.predict(&rgb, &DepthMap::zeros(w, h)).unwrap().depth;
    assert!(none.data().iter().all(|&v| (v - 10.0).abs() < 1e-4));

    // Training path: a step moves the prediction off the prior and then every parameter learns.
    let mut cfg = with_prior(Variant::Inductive);
    cfg.depth_norm = DepthNorm::Observed;
    cfg.fusion.global = true;
    let c = Network::new(&cfg, Device::Cpu).unwrap();
    let (rgb, sparse) = inputs(2, 40, 56, 23);
    let gt = prior::nearest_fill(&sparse) * 1.3;
    let mut opt = nn::Adam::default().build(&c.vs, 1e-2).unwrap();
    let loss_at = || {
        (c.model.forward_t(&rgb, &sparse, true) - &gt)
            .abs()
            .mean(Kind::Float)
    };
    let first = loss_at();
    opt.backward_step(&first);
    opt.zero_grad();
    loss_at().backward();
    for (name, t) in c.vs.variables() {
        if t.requires_grad() {
            let g = t.grad();
            assert!(
                g.defined() && g.abs().sum(Kind::Float).double_value(&[]) > 0.0,
                "{name} has no gradient after the first step"
            );
        }
    }
    for _ in 0..30 {
        opt.backward_step(&loss_at());
    }
    let last = tch::no_grad(loss_at).double_value(&[]);
    assert!(
        last < 0.5 * first.double_value(&[]),
        "{} -> {last}",
        first.double_value(&[])
    );

    // Scaling the LIDAR by k scales the prediction by k.
    let y1 = tch::no_grad(|| c.model.forward_t(&rgb, &sparse, false));
    let y3 = tch::no_grad(|| c.model.forward_t(&rgb, &(&sparse * 3.0), false));
    assert!((y1 * 3.0).allclose(&y3, 1e-4, 1e-4, false));
}

#[test]
fn residual_stacks_keep_the_activation_scale_at_init() {
    use super::layers::{ResidualBlock, ResidualStack};
    // The late-fusion ablation's 9 blocks, on non-negative features of unit scale.
    let kernels = [3i64, 3, 3, 1, 3, 3, 3, 1, 1];
    tch::manual_seed(24);
    let x = Tensor::randn([2, 16, 24, 32], (Kind::Float, Device::Cpu)).relu() * 2f64.sqrt();
    let rms = |t: &Tensor| t.square().mean(Kind::Float).sqrt().double_value(&[]);
    let vs = nn::VarStore::new(Device::Cpu);
    let stack = ResidualStack::new(&vs.root(), 16, 16, &kernels);
    let gain = tch::no_grad(|| rms(&stack.forward(&x))) / rms(&x);
    assert!((0.5..=4.0).contains(&gain), "9 blocks: x{gain}");
    // Regression: with full-scale branches (the former init) the same stack grew it tens of times.
    let vs = nn::VarStore::new(Device::Cpu);
    let blocks: Vec<ResidualBlock> = (0..kernels.len())
        .map(|i| ResidualBlock::new(&(vs.root() / i), 16, 16, kernels[i], 1.0))
        .collect();
    let y = tch::no_grad(|| blocks.iter().fold(x.shallow_clone(), |h, b| b.forward(&h)));
    assert!(rms(&y) / rms(&x) > 10.0, "x{}", rms(&y) / rms(&x));
}

#[test]
fn without_a_prior_every_variant_starts_at_a_constant_fraction_of_its_depth_unit() {
    // Zero heads: softplus(0) = ln 2 units everywhere, not a random offset saturating softplus.
    for variant in Variant::ALL {
        for norm in [DepthNorm::Fixed, DepthNorm::Observed] {
            let mut cfg = ModelConfig::preset(Preset::Small, variant);
            cfg.prior = Prior::None;
            cfg.depth_norm = norm;
            let c = Network::new(&cfg, Device::Cpu).unwrap();
            let (rgb, sparse) = inputs(1, 40, 56, 25);
            let out = tch::no_grad(|| c.model.forward_t(&rgb, &sparse, false));
            let unit = match norm {
                DepthNorm::Fixed => cfg.depth_scale,
                DepthNorm::Observed => {
                    sparse.sum(Kind::Float).double_value(&[])
                        / sparse.gt(0.0).sum(Kind::Float).double_value(&[])
                }
            };
            let want = out.full_like(unit * std::f64::consts::LN_2);
            assert!(out.allclose(&want, 1e-5, 1e-5, false), "{variant} {norm:?}");
        }
    }
}

/// Folded BatchNorm computes what conv + BatchNorm computed, in eval mode, for every variant
/// with BatchNorm (statistics and affine parameters set away from the identity first), and
/// leaves training-mode forwards and the variables alone.
#[test]
fn folding_batch_norm_keeps_eval_outputs_and_the_variables() {
    for variant in [
        Variant::Inductive,
        Variant::EarlyMa,
        Variant::EarlyFu,
        Variant::Late,
    ] {
        tch::manual_seed(3);
        let mut c = Network::new(&ModelConfig::preset(Preset::Tiny, variant), Device::Cpu).unwrap();
        let vars = c.vs.variables();
        // A BatchNorm is wherever a running_var is: its mean, weight and bias sit beside it.
        let bn_prefixes: Vec<String> = vars
            .keys()
            .filter_map(|n| n.strip_suffix("running_var").map(str::to_string))
            .collect();
        assert!(
            bn_prefixes.len() > 10,
            "{variant}: {} BatchNorms",
            bn_prefixes.len()
        );
        tch::no_grad(|| {
            for (name, mut t) in vars {
                let r = t.rand_like();
                if name.ends_with("running_var") {
                    t.copy_(&(r * 2.0 + 0.2));
                } else if bn_prefixes.iter().any(|p| name.starts_with(p.as_str())) {
                    t.copy_(&(r - 0.5));
                }
            }
        });
        let (rgb, sparse) = inputs(2, 40, 56, 5);
        let eval = |c: &Network| tch::no_grad(|| c.model.forward_t(&rgb, &sparse, false));
        let before = eval(&c);
        let vars_before: Vec<(String, Tensor)> =
            c.vs.variables()
                .into_iter()
                .map(|(n, t)| (n, t.copy()))
                .collect();
        c.model.fold_batch_norm();
        let after = eval(&c);
        let diff = (&before - &after).abs().max().double_value(&[]);
        let scale = before.abs().max().double_value(&[]);
        assert!(
            diff <= 1e-4 * scale,
            "{variant}: folded differs by {diff} (scale {scale})"
        );
        for (name, t) in vars_before {
            assert!(
                c.vs.variables()[&name].equal(&t),
                "{variant}: {name} changed"
            );
        }
        // Training forwards use the variables, not the fold.
        let train = |c: &Network| tch::no_grad(|| c.model.forward_t(&rgb, &sparse, true));
        let unfolded =
            Network::new(&ModelConfig::preset(Preset::Tiny, variant), Device::Cpu).unwrap();
        tch::no_grad(|| {
            for (name, mut t) in unfolded.vs.variables() {
                t.copy_(&c.vs.variables()[&name]);
            }
        });
        assert!(
            train(&c).allclose(&train(&unfolded), 1e-6, 1e-6, false),
            "{variant}"
        );
    }
}

/// The layout helpers keep every value where it was and give channels-last tensors.
#[test]
fn channels_last_helpers_keep_values_and_give_nhwc_strides() {
    use super::layers::{cat_channels, channels_last, is_channels_last};
    tch::manual_seed(8);
    let a = Tensor::rand([2, 3, 5, 7], (Kind::Float, Device::Cpu));
    let b = Tensor::rand([2, 1, 5, 7], (Kind::Float, Device::Cpu));
    let cl = channels_last(&a);
    assert!(!is_channels_last(&a) && is_channels_last(&cl));
    assert_eq!(cl.stride(), [105, 1, 21, 3]);
    assert!(cl.equal(&a));
    // Already channels-last: the same storage, no copy.
    assert_eq!(channels_last(&cl).data_ptr(), cl.data_ptr());
    let want = Tensor::cat(&[&a, &b], 1);
    for first in [a.shallow_clone(), cl] {
        let cat = cat_channels(&[first, b.shallow_clone()]);
        assert!(is_channels_last(&cat) && cat.equal(&want));
    }
}

/// Unpooling puts each value in the top-left corner of its 2x2 block with zeros elsewhere,
/// cropped to odd sizes, whatever the input's layout.
#[test]
fn unpooling_places_values_top_left_in_either_layout() {
    use super::context::unpool2x2;
    use super::layers::channels_last;
    let x = Tensor::arange(2 * 2 * 3, (Kind::Float, Device::Cpu)).view([1, 2, 2, 3]) + 1.0;
    for input in [x.shallow_clone(), channels_last(&x)] {
        let u = unpool2x2(&input, (3, 5));
        assert_eq!(u.stride()[1], 1, "channels innermost");
        assert_eq!(u.size(), [1, 2, 3, 5]);
        for c in 0..2 {
            for y in 0..3 {
                for xx in 0..5 {
                    let want = if y % 2 == 0 && xx % 2 == 0 {
                        x.double_value(&[0, c, y / 2, xx / 2])
                    } else {
                        0.0
                    };
                    assert_eq!(u.double_value(&[0, c, y, xx]), want, "c {c} y {y} x {xx}");
                }
            }
        }
    }
}

/// Every variant gives the same depth for NCHW and channels-last inputs.
#[test]
fn outputs_do_not_depend_on_the_input_layout() {
    use super::layers::channels_last;
    for variant in Variant::ALL {
        tch::manual_seed(2);
        let c = Network::new(&ModelConfig::preset(Preset::Tiny, variant), Device::Cpu).unwrap();
        let (rgb, sparse) = inputs(2, 37, 53, 4);
        let run = |r: &Tensor, s: &Tensor| tch::no_grad(|| c.model.forward_t(r, s, false));
        let a = run(&rgb, &sparse);
        let b = run(&channels_last(&rgb), &channels_last(&sparse));
        assert!(a.allclose(&b, 1e-5, 1e-6, false), "{variant}");
    }
}

/// The aggregation, built channels-last, equals pooling then repeating each patch's values
/// (the NCHW construction), at sizes that do not divide by the patch.
#[test]
fn aggregation_equals_the_repeated_patch_pool() {
    tch::manual_seed(9);
    let r = Tensor::rand([2, 5, 13, 18], (Kind::Float, Device::Cpu));
    let m = Tensor::rand([2, 1, 13, 18], (Kind::Float, Device::Cpu))
        .lt(0.3)
        .to_kind(Kind::Float);
    let pool = |t: &Tensor| t.avg_pool2d([4, 4], [4, 4], [0, 0], true, false, None::<i64>);
    let repeat = |t: Tensor| {
        t.repeat_interleave_self_int(4, Some(2), None)
            .narrow(2, 0, 13)
            .repeat_interleave_self_int(4, Some(3), None)
            .narrow(3, 0, 18)
    };
    let density = pool(&m);
    let masked = pool(&(&r * &m)) / density.clamp_min(1e-6);
    for (mode, mean) in [(Aggregation::Masked, masked), (Aggregation::Mean, pool(&r))] {
        let want = repeat(Tensor::cat(&[mean, density.shallow_clone()], 1));
        let got = aggregate(&r, &m, 4, mode);
        assert_eq!(got.stride()[1], 1, "channels innermost");
        assert!(got.allclose(&want, 1e-6, 1e-7, false), "{mode:?}");
    }
}

/// Under bf16 autocast the depth network's features stay bf16 from layer to layer (an fp32
/// mask or normaliser would promote them to fp32, to be cast back by the next convolution),
/// and match fp32's to bf16 accuracy.
#[test]
fn bf16_depth_features_stay_bf16_and_match_fp32() {
    use super::depth::DepthNet;
    use crate::precision::Precision;
    tch::manual_seed(6);
    let vs = nn::VarStore::new(Device::Cpu);
    let cfg = ModelConfig::preset(Preset::Small, Variant::Inductive).depth;
    let net = DepthNet::new(&vs.root(), &cfg);
    let (_, sparse) = inputs(1, 48, 64, 7);
    let mask = sparse.gt(0.0).to_kind(Kind::Float);
    let d = &sparse / 5.0;
    let (f32_feat, _) = tch::no_grad(|| net.forward(&d, &mask));
    let (bf16_feat, bf16_mask) =
        Precision::Bf16.run(Device::Cpu, || tch::no_grad(|| net.forward(&d, &mask)));
    assert_eq!(f32_feat.kind(), Kind::Float);
    assert_eq!(bf16_feat.kind(), Kind::BFloat16);
    assert_eq!(bf16_mask.kind(), Kind::Float);
    let err = (bf16_feat.to_kind(Kind::Float) - &f32_feat)
        .abs()
        .max()
        .double_value(&[]);
    let scale = f32_feat.abs().max().double_value(&[]);
    assert!(err <= 0.03 * scale, "bf16 off by {err} (scale {scale})");
}

/// The tiny network of `variant` with the nearest prior (where it has one) and an uncertainty
/// head.
fn with_uncertainty(variant: Variant) -> ModelConfig {
    let mut cfg = if variant == Variant::Rgb {
        ModelConfig::preset(Preset::Tiny, variant)
    } else {
        with_prior(variant)
    };
    cfg.uncertainty = true;
    cfg
}

#[test]
fn the_uncertainty_head_starts_at_a_tenth_of_the_depth_and_never_moves_the_depth() {
    for variant in Variant::ALL {
        let cfg = with_uncertainty(variant);
        if variant == Variant::EarlyMa {
            let err = cfg.validate().unwrap_err().to_string();
            assert!(
                err.contains("uncertainty") && err.contains("early-ma"),
                "{err}"
            );
            continue;
        }
        tch::manual_seed(4);
        let with = Network::new(&cfg, Device::Cpu).unwrap();
        // The same trunk without the head: its variables copied by name.
        let mut plain_cfg = cfg.clone();
        plain_cfg.uncertainty = false;
        let mut without = Network::new(&plain_cfg, Device::Cpu).unwrap();
        let src = with.vs.variables();
        tch::no_grad(|| {
            for (name, mut t) in without.vs.variables() {
                t.copy_(&src[&name]);
            }
        });
        without.model.config.uncertainty = false;
        let (rgb, sparse) = inputs(2, 37, 53, 8);
        let (depth, scale) = tch::no_grad(|| with.model.forward_dist_t(&rgb, &sparse, false));
        let scale = scale.expect("a head");
        assert_eq!(scale.size(), vec![2, 1, 37, 53], "{variant}");
        let reference = tch::no_grad(|| without.model.forward_t(&rgb, &sparse, false));
        assert!(
            depth.equal(&reference),
            "{variant}: the head changed the depth"
        );
        assert!(
            tch::no_grad(|| without.model.forward_dist_t(&rgb, &sparse, false))
                .1
                .is_none()
        );
        // Zero-initialised last layer: b = 0.1 x depth.
        assert!(
            scale.allclose(&(&depth * 0.1), 1e-4, 1e-6, false),
            "{variant}: {}",
            (&scale - &depth * 0.1).abs().max().double_value(&[])
        );

        // The NLL's gradient reaches the head alone, however the rest is set to train (at
        // init its last layer, as the zero-initialised output heads of the depth).
        let (depth, scale) = with.model.forward_dist_t(&rgb, &sparse, true);
        let gt = sparse.ones_like() * 3.0;
        let (sum, n) = uncertainty::laplace_nll(&depth, &scale.unwrap(), &gt);
        (sum / n).backward();
        for (name, t) in with.vs.variables() {
            if !t.requires_grad() {
                continue;
            }
            let g = t.grad();
            let moved = g.defined() && g.abs().sum(Kind::Float).double_value(&[]) > 0.0;
            if name.starts_with("uncertainty.out") {
                assert!(moved, "{variant}: {name} has no gradient");
            } else if !name.starts_with("uncertainty.") {
                assert!(!moved, "{variant}: the NLL reached {name}");
            }
        }
    }
}

#[test]
fn the_laplace_nll_matches_its_formula_by_hand() {
    // Errors 1 and 3 m at scales 0.5 and 2; a pixel without ground truth is left out.
    let pred = Tensor::from_slice(&[4.0f32, 0.0, 10.0]).view([1, 1, 1, 3]);
    let gt = Tensor::from_slice(&[3.0f32, 0.0, 7.0]).view([1, 1, 1, 3]);
    let scale = Tensor::from_slice(&[0.5f32, 1.0, 2.0]).view([1, 1, 1, 3]);
    let (sum, n) = uncertainty::laplace_nll(&pred, &scale, &gt);
    let want = (1.0f64.ln() + 1.0 / 0.5) + (4.0f64.ln() + 3.0 / 2.0);
    assert!((sum.double_value(&[]) - want).abs() < 1e-5);
    assert_eq!(n.double_value(&[]), 2.0);
    // The likeliest scale of a Laplace is the mean absolute error: the gradient vanishes there.
    let b = Tensor::from_slice(&[2.0f32])
        .view([1, 1, 1, 1])
        .set_requires_grad(true);
    let p = Tensor::from_slice(&[5.0f32]).view([1, 1, 1, 1]);
    let g = Tensor::from_slice(&[3.0f32]).view([1, 1, 1, 1]);
    uncertainty::laplace_nll(&p, &b, &g).0.backward();
    assert!(b.grad().abs().double_value(&[0, 0, 0, 0]) < 1e-6);
}

#[test]
fn a_calibration_needs_an_uncertainty_head() {
    use depthfuse_core::uncertainty::{Calibration, CalibrationSet, DistanceHeuristic};
    let set = CalibrationSet {
        network: Calibration::laplace(),
        heuristic: DistanceHeuristic {
            a: 0.1,
            c: 1.0,
            relative: true,
            calibration: Calibration::laplace(),
        },
        max_std: 0.5,
        fitted_on: "test".into(),
    };
    let mut cfg = ModelConfig::preset(Preset::Tiny, Variant::Inductive);
    cfg.calibration = Some(set.clone());
    let err = cfg.validate().unwrap_err().to_string();
    assert!(err.contains("without an uncertainty head"), "{err}");
    cfg.uncertainty = true;
    cfg.validate().unwrap();
    // And it round-trips through config.json.
    let json = serde_json::to_string(&cfg).unwrap();
    let back: ModelConfig = serde_json::from_str(&json).unwrap();
    assert_eq!(back, cfg);
    cfg.calibration.as_mut().unwrap().max_std = -1.0;
    assert!(cfg.validate().unwrap_err().to_string().contains("max_std"));
}

/// The tiny inductive network with `encoder` as its context encoder.
fn tiny_inductive_with(encoder: Encoder) -> ModelConfig {
    let mut cfg = ModelConfig::preset(Preset::Tiny, Variant::Inductive);
    cfg.context.encoder = encoder;
    cfg
}

#[test]
fn a_network_built_for_weights_starts_at_zero_and_loads_as_one_built_at_random() {
    use super::layers::for_weights;
    let dir = tempfile::tempdir().unwrap();
    for encoder in [Encoder::Resnet, Encoder::EfficientnetLite0] {
        let cfg = tiny_inductive_with(encoder);
        tch::manual_seed(3);
        let random = Network::new(&cfg, Device::Cpu).unwrap();
        let zeros = for_weights(|| Network::new(&cfg, Device::Cpu)).unwrap();
        // Inside, no weight is drawn: every variable is one constant (BatchNorm's scale and
        // running variance start at 1 either way); outside, the next network draws again.
        let drawn = |n: &Network| {
            n.vs.variables()
                .values()
                .any(|t| t.numel() > 1 && t.max().double_value(&[]) != t.min().double_value(&[]))
        };
        assert!(drawn(&random) && !drawn(&zeros), "{encoder:?}");
        assert!(drawn(&Network::new(&cfg, Device::Cpu).unwrap()));
        // Loaded from a checkpoint, both hold the same weights and compute the same depth.
        let ck = dir.path().join(format!("{encoder:?}"));
        random.save(&ck).unwrap();
        let loaded = Network::load(&ck, Device::Cpu).unwrap();
        let (rgb, sparse) = inputs(1, 48, 64, 4);
        let mut reference = Network::new(&cfg, Device::Cpu).unwrap();
        reference
            .load_weights(&ck.join("model.safetensors"))
            .unwrap();
        reference.model.fold_batch_norm();
        let a = tch::no_grad(|| loaded.model.forward_t(&rgb, &sparse, false));
        let b = tch::no_grad(|| reference.model.forward_t(&rgb, &sparse, false));
        assert_eq!(
            f64::try_from((a - b).abs().max()).unwrap(),
            0.0,
            "{encoder:?}"
        );
    }
}

#[test]
fn weights_folded_in_bf16_give_what_autocast_gives_and_follow_the_precision() {
    use crate::precision::Precision;
    let dir = tempfile::tempdir().unwrap();
    for encoder in [Encoder::Resnet, Encoder::EfficientnetLite0] {
        let cfg = tiny_inductive_with(encoder);
        tch::manual_seed(5);
        let ck = dir.path().join(format!("{encoder:?}"));
        let trained = Network::new(&cfg, Device::Cpu).unwrap();
        // As if trained: the output heads start at zero, which would hide the arithmetic.
        tch::no_grad(|| {
            for (_, mut v) in trained.vs.variables() {
                let noise = v.randn_like() * 0.05;
                let _ = v.g_add_(&noise);
            }
        });
        trained.save(&ck).unwrap();
        let (rgb, sparse) = inputs(1, 48, 64, 6);
        let run = |n: &Network| tch::no_grad(|| n.forward(&rgb, &sparse, false));
        // Folded in fp32 and cast by autocast at every call, as before.
        let fp32_folds = Network::load(&ck, Device::Cpu).unwrap();
        let autocast = tch::no_grad(|| {
            Precision::Bf16.run(Device::Cpu, || {
                fp32_folds.model.forward_t(&rgb, &sparse, false)
            })
        });
        // Folded straight into bf16: the same bf16 weights, so the same depth.
        let mut net = Network::load_at(&ck, Device::Cpu, Precision::Bf16).unwrap();
        assert_eq!(net.precision(), Precision::Bf16);
        let diff = f64::try_from((run(&net) - &autocast).abs().max()).unwrap();
        assert_eq!(diff, 0.0, "{encoder:?}");
        // Back to fp32: folded again from the fp32 variables, the fp32 depth exactly.
        let fp32 = run(&fp32_folds);
        net.set_precision(Precision::Fp32);
        let diff = f64::try_from((run(&net) - &fp32).abs().max()).unwrap();
        assert_eq!(diff, 0.0, "{encoder:?}");
        assert!(f64::try_from((&fp32 - &autocast).abs().max()).unwrap() > 0.0);
    }
}

#[test]
fn a_same_padding_encoder_sees_an_odd_sized_frame_as_in_training_once_padded() {
    use super::context::aligned_size;
    assert_eq!(aligned_size((77, 265), (80, 256)), (80, 288));
    assert_eq!(aligned_size((96, 128), (96, 128)), (96, 128));
    assert_eq!(aligned_size((100, 130), (96, 128)), (128, 160));
    assert_eq!(aligned_size((81, 256), (80, 256)), (112, 256));
    let cfg = tiny_inductive_with(Encoder::EfficientnetLite0);
    tch::manual_seed(21);
    let vs = nn::VarStore::new(Device::Cpu);
    let net = ContextNet::new(&vs.root(), &cfg.context_with_decoder(), 3);
    assert!(net.pads_same());
    // A frame of the training size, 64x64, and the same frame less its last column.
    let (full, _) = inputs(1, 64, 64, 22);
    let cut = full.narrow(3, 0, 63);
    let reference = tch::no_grad(|| net.forward_t(&full, false)).narrow(3, 0, 63);
    let plain = tch::no_grad(|| net.forward_t(&cut, false));
    let padded =
        tch::no_grad(|| net.forward_padded_t(&cut, false, aligned_size((64, 63), (64, 64))));
    assert_eq!(padded.size(), plain.size());
    // Away from the cut (the left half), the padded frame's features are those of the
    // training geometry; unpadded, the odd width moves every stride-2 stage's samples.
    let err = |f: &Tensor| {
        f64::try_from((f - &reference).narrow(3, 0, 32).abs().mean(Kind::Float)).unwrap()
    };
    let (e_plain, e_padded) = (err(&plain), err(&padded));
    assert!(e_padded < 0.1 * e_plain, "{e_padded} vs {e_plain}");
    // In the whole network: padded once a training camera is recorded, for EfficientNet only.
    let (rgb, sparse) = inputs(1, 64, 63, 23);
    for encoder in [Encoder::Resnet, Encoder::EfficientnetLite0] {
        tch::manual_seed(24);
        let mut c = Network::new(&tiny_inductive_with(encoder), Device::Cpu).unwrap();
        tch::no_grad(|| {
            // As if trained: the zero heads would hide any difference.
            for (_, mut v) in c.vs.variables() {
                let noise = v.randn_like() * 0.05;
                let _ = v.g_add_(&noise);
            }
        });
        let run = |c: &Network| tch::no_grad(|| c.model.forward_t(&rgb, &sparse, false));
        let without = run(&c);
        c.model.config.camera = Some(TrainingCamera {
            focal_px: 50.0,
            height: 64,
            width: 64,
        });
        let moved = f64::try_from((run(&c) - &without).abs().max()).unwrap();
        match encoder {
            Encoder::Resnet => assert_eq!(moved, 0.0),
            Encoder::EfficientnetLite0 => assert!(moved > 1e-4, "{moved}"),
        }
    }
}
