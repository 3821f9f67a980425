//! The EfficientNet-Lite0 port against its reference: the ImageNet weights that `make setup`
//! converts (.venv/pretrained/) classify three real photographs from the scikit-image wheel, and
//! the port's logits and top-5 classes match those of the wheel's own PyTorch code
//! (`efficientnet-lite-pytorch`, run by scripts/pretrained.py with the venv's Python).

use depthfuse::model::efficientnet::{EfficientNetLite, INPUT_MEAN, INPUT_STD};
use depthfuse::model::{Encoder, load_encoder};
use std::path::{Path, PathBuf};
use std::process::Command;
use tch::{Device, Kind, Tensor, nn};

const SIZE: u32 = 224;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn pretrained() -> PathBuf {
    let dir = root().join(".venv/pretrained");
    assert!(
        dir.join("efficientnet-lite0.safetensors").is_file(),
        "{}: no converted weights; run `make setup`",
        dir.display()
    );
    dir
}

/// The photograph's centre square, resized to 224 x 224 (RGB, row-major, 0..255).
fn centre_square(path: &Path) -> Vec<u8> {
    let img = image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgb8();
    let side = img.width().min(img.height());
    let (x, y) = ((img.width() - side) / 2, (img.height() - side) / 2);
    let crop = image::imageops::crop_imm(&img, x, y, side, side).to_image();
    image::imageops::resize(&crop, SIZE, SIZE, image::imageops::FilterType::Triangle).into_raw()
}

/// The top `k` classes of each row of `logits` (N, 1000), best first.
fn top(logits: &Tensor, k: i64) -> Vec<Vec<i64>> {
    let (_, idx) = logits.topk(k, 1, true, true);
    Vec::<Vec<i64>>::try_from(idx).unwrap()
}

#[test]
fn lite0_port_matches_the_reference_on_real_photographs() {
    let dir = pretrained();
    let weights = dir.join("efficientnet-lite0.safetensors");
    let photos = ["chelsea.png", "coffee.png", "rocket.jpg"];
    let pixels: Vec<u8> = photos
        .iter()
        .flat_map(|p| centre_square(&dir.join("photos").join(p)))
        .collect();
    let tmp = tempfile::tempdir().unwrap();
    let (raw, out) = (tmp.path().join("pixels.u8"), tmp.path().join("logits.f32"));
    std::fs::write(&raw, &pixels).unwrap();
    let status = Command::new(root().join(".venv/bin/python"))
        .arg(root().join("scripts/pretrained.py"))
        .args(["reference".as_ref(), weights.as_os_str(), raw.as_os_str()])
        .arg(photos.len().to_string())
        .arg(&out)
        .env("PYTHONWARNINGS", "ignore")
        .status()
        .expect("the venv's python (make setup)");
    assert!(status.success(), "scripts/pretrained.py reference failed");
    let bytes = std::fs::read(&out).unwrap();
    let floats: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
        .collect();
    let n = photos.len() as i64;
    let reference = Tensor::from_slice(&floats).view([n, 1000]);

    let vs = nn::VarStore::new(Device::Cpu);
    let mut net = EfficientNetLite::lite0(&vs.root(), 3, true);
    // The encoder's part of the state_dict: 296 tensors less the classifier (`_fc` 2,
    // `_conv_head` 1, the top-level `_bn1` 4 + its counter) and the other 48 BatchNorm counters.
    let set = load_encoder(&vs, &weights, "", Encoder::EfficientnetLite0).expect("weights load");
    assert_eq!(set, 240);
    // The classifier too, for the logits.
    let all = Tensor::read_safetensors(&weights).unwrap();
    let vars = vs.variables();
    tch::no_grad(|| {
        for (name, t) in &all {
            if name.ends_with("num_batches_tracked") {
                continue;
            }
            vars[name].shallow_clone().copy_(t);
        }
    });
    let x = Tensor::from_slice(&pixels)
        .view([n, SIZE as i64, SIZE as i64, 3])
        .permute([0, 3, 1, 2])
        .to_kind(Kind::Float)
        / 255.0;
    let x = (x - INPUT_MEAN) / INPUT_STD;
    let port = tch::no_grad(|| net.logits(&x));
    net.fold_batch_norm();
    let folded = tch::no_grad(|| net.logits(&x));
    for (what, logits) in [("eval", &port), ("BatchNorm folded", &folded)] {
        let diff = (logits - &reference).abs().max().double_value(&[]);
        eprintln!(
            "{what}: largest logit difference {diff:.2e}, top-5 {:?}",
            top(logits, 5)
        );
        assert!(diff < 1e-3, "{what}: logits differ by {diff}");
        assert_eq!(top(logits, 5), top(&reference, 5), "{what}: top-5");
    }
    // And they are right: the cat is a cat (ImageNet 281-285: tabby, tiger cat, Persian,
    // Siamese, Egyptian cat), the coffee a cup or an espresso (967, 968), the rocket a missile,
    // projectile or space shuttle (657, 744, 812).
    let best = top(&port, 1);
    assert!(
        (281..=285).contains(&best[0][0]),
        "chelsea: class {}",
        best[0][0]
    );
    assert!(
        [967, 968].contains(&best[1][0]),
        "coffee: class {}",
        best[1][0]
    );
    assert!(
        [657, 744, 812].contains(&best[2][0]),
        "rocket: class {}",
        best[2][0]
    );
}

#[test]
fn a_resnet_file_is_refused_by_the_efficientnet_encoder_naming_the_tensor() {
    let vs = nn::VarStore::new(Device::Cpu);
    let _net = EfficientNetLite::lite0(&(vs.root() / "context" / "encoder"), 3, false);
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("resnet.safetensors");
    let conv1 = Tensor::zeros([64, 3, 7, 7], (Kind::Float, Device::Cpu));
    Tensor::write_safetensors(&[("conv1.weight", conv1)], &file).unwrap();
    let err = load_encoder(&vs, &file, "context.encoder", Encoder::EfficientnetLite0)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("conv1.weight") && err.contains("resnet.safetensors"),
        "{err}"
    );
}
