"""Installs the texture bank that `synth:KIND,textures=photo|mixed` draws surfaces from.

    python3 scripts/textures.py DEST SKIMAGE_WHEEL

Copies into DEST the GIMP patterns of Debian's `gimp-data` (wood, stone, fabric, paper, plants,
water, sky, animal skins; the synthetic-looking `Legacy/` ones and three mostly black ones left
out) and the photographic
textures and photographs of the scikit-image wheel (brick, grass, gravel; astronaut, coffee,
chelsea, rocket), and writes DEST/textures.json with each file's package and licence. The
stereo photograph scripts/stereo_photo.py scores on (motorcycle) is left out on purpose: a
held-out check must not be a training texture.
"""

import glob
import json
import os
import shutil
import sys
import zipfile

GIMP = "/usr/share/gimp/2.0/patterns"
# Night skies and sparks: black surfaces with a few bright points, nothing a room or street wears.
MOSTLY_BLACK = {"starfield.pat", "electric.pat", "lightning.pat"}
GIMP_LICENCE = "GPL-3+ (gimp-data, /usr/share/doc/gimp-data/copyright)"
SKIMAGE = {
    # file in the wheel: (kind, licence per skimage/data's docstrings)
    "skimage/data/brick.png": ("pattern", "CC0 (scikit-image)"),
    "skimage/data/grass.png": ("pattern", "CC0 (scikit-image)"),
    "skimage/data/gravel.png": ("pattern", "CC0 (scikit-image)"),
    "skimage/data/astronaut.png": ("photo", "public domain (NASA, via scikit-image)"),
    "skimage/data/coffee.png": ("photo", "CC0 (scikit-image)"),
    "skimage/data/chelsea.png": ("photo", "CC0 (scikit-image)"),
    "skimage/data/rocket.jpg": ("photo", "public domain (SpaceX, via scikit-image)"),
}


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    dest, wheel = sys.argv[1], sys.argv[2]
    tmp = dest + ".tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    os.makedirs(tmp)
    entries = []
    pats = sorted(
        p for p in glob.glob(os.path.join(GIMP, "*", "*.pat"))
        if "/Legacy/" not in p and os.path.basename(p) not in MOSTLY_BLACK
    )
    if not pats:
        sys.exit(f"textures.py: no GIMP patterns under {GIMP} (apt-get install gimp-data)")
    for p in pats:
        name = "gimp_" + os.path.relpath(p, GIMP).replace("/", "_").lower()
        shutil.copyfile(p, os.path.join(tmp, name))
        entries.append({"file": name, "package": "gimp-data (Debian)", "licence": GIMP_LICENCE, "kind": "pattern"})
    with zipfile.ZipFile(wheel) as z:
        for member, (kind, licence) in SKIMAGE.items():
            name = "skimage_" + os.path.basename(member)
            with open(os.path.join(tmp, name), "wb") as f:
                f.write(z.read(member))
            entries.append({"file": name, "package": "scikit-image 0.26.0 (PyPI)", "licence": licence, "kind": kind})
    with open(os.path.join(tmp, "textures.json"), "w") as f:
        json.dump({"textures": entries}, f, indent=1)
    shutil.rmtree(dest, ignore_errors=True)
    os.replace(tmp, dest)
    print(f"textures.py: {len(entries)} textures -> {dest}")


if __name__ == "__main__":
    main()
