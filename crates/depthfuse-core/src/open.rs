//! Opening a dataset from its spec string: a folder, NYU or KITTI tree ([`crate::data`]) or frames
//! rendered on demand (`synth:`, [`crate::synth::dataset`]). It sits above both, so the data layer
//! knows nothing of the scene generator.

use crate::data::{Dataset, FolderDataset, Format, KittiDataset, NyuDataset, Split, resolve};
use crate::error::Result;
use crate::image::Size;

/// Opens a dataset from a spec `DIR` (format detected, see [`Format::detect`]) or `DIR:FMT` with
/// `FMT` one of `folder`, `nyu`, `kitti` (see [`resolve`]), or frames rendered on demand,
/// `synth:KIND[,key=value...]` ([`crate::synth::dataset::SynthSpec::parse`]).
///
/// # Errors
/// [`Error::Dataset`](crate::error::Error::Dataset) for an unknown format, a missing folder or an
/// empty split; the readers' errors otherwise.
pub fn open(spec: &str, split: Split) -> Result<Box<dyn Dataset>> {
    if crate::synth::dataset::SynthSpec::is_synth(spec) {
        return Ok(Box::new(crate::synth::dataset::SynthDataset::open(
            spec, split,
        )?));
    }
    let (root, format) = resolve(spec)?;
    Ok(match format {
        Format::Folder => Box::new(FolderDataset::open(&root, split)?),
        Format::Nyu => Box::new(NyuDataset::open(&root, split)?),
        Format::Kitti => Box::new(KittiDataset::open(&root, split)?),
    })
}

/// A dataset `spec` ([`open`]) with its format and the size of its first frame. Rendered
/// frames (`synth:`) count as folder data: they come at their own size.
///
/// # Errors
/// As [`open`], and a dataset whose first frame cannot be read.
pub fn open_with_format(
    spec: &str,
    split: Split,
) -> Result<(std::sync::Arc<dyn Dataset>, Format, Size)> {
    let format = if crate::synth::dataset::SynthSpec::is_synth(spec) {
        Format::Folder
    } else {
        resolve(spec)?.1
    };
    let ds: std::sync::Arc<dyn Dataset> = std::sync::Arc::from(open(spec, split)?);
    let first = ds.get(0)?;
    Ok((ds, format, first.rgb.size()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Error;

    #[test]
    fn open_rejects_missing_folder_and_unknown_format() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("nope");
        let e = open(missing.to_str().unwrap(), Split::Train).err().unwrap();
        assert!(
            matches!(e, Error::Dataset { .. }) && e.to_string().contains("does not exist"),
            "{e}"
        );
        let spec = format!("{}:tfrecord", dir.path().display());
        let e = open(&spec, Split::Train).err().unwrap().to_string();
        assert!(e.contains("unknown dataset format `tfrecord`"), "{e}");
        // An empty folder has no recognisable layout.
        let e = open(dir.path().to_str().unwrap(), Split::Train)
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("unknown dataset format") && e.contains("DIR:folder"),
            "{e}"
        );
        assert_eq!(Format::from_name("nyu"), Some(Format::Nyu));
        // A colon that is part of an existing folder's name.
        let odd = dir.path().join("run:1");
        std::fs::create_dir_all(&odd).unwrap();
        std::fs::write(odd.join("manifest.json"), "{}").unwrap();
        assert_eq!(
            resolve(odd.to_str().unwrap()).unwrap(),
            (odd.clone(), Format::Folder)
        );
        assert_eq!(
            resolve(&format!("{}:kitti", odd.display())).unwrap(),
            (odd, Format::Kitti)
        );
        assert_eq!(Format::Kitti.name(), "kitti");
    }
}
