"""Write every bundled example's outputs and their SHA-256 manifest, or compare two runs.

    python bench/golden.py write DIR     # G-code, SL1 and sim report of every example in DIR
    python bench/golden.py compare A B   # exit 1 and list the files whose bytes differ
    python bench/golden.py rehash DIR    # the manifest again from the files in DIR

SL1 archives are compared member by member without their creation timestamps.

A refactoring that must not change output (issue 14) writes DIR from the commit before
the change and compares it with a run after it. The jobs are the default profiles'
(generic-marlin, generic-dlp with 0.1 mm pixels so every example fits), the paper's
Ultimaker run of the impeller (the benchmark's job) and the sim deposition report.
"""

from __future__ import annotations

import hashlib
import json
import re
import sys
import zipfile
from pathlib import Path

from lipro_core import cli

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

#: (output suffix, technology, extra command-line arguments) per job of every example.
JOBS = (
    ("fff.gcode", "fff", []),
    ("dlp.sl1", "dlp", ["--set", "pixel_size=0.1"]),
    ("sim.json", "sim", []),
)
#: Extra jobs: (example, output name, technology, arguments).
EXTRA = (
    (
        "impeller",
        "impeller.ultimaker.gcode",
        "fff",
        ["--profile", "ultimaker2go", "--set", "layer_height=0.1"],
    ),
)


def jobs() -> list[tuple[Path, str, str, list[str]]]:
    """Every (model, output file name, technology, arguments) the manifest covers."""
    out = []
    for model in sorted(EXAMPLES.glob("*.p3d")):
        for suffix, tech, args in JOBS:
            out.append((model, f"{model.stem}.{suffix}", tech, args))
    for name, output, tech, args in EXTRA:
        out.append((EXAMPLES / f"{name}.p3d", output, tech, args))
    return out


def digest(path: Path) -> str:
    """SHA-256 of a file; of an archive, of its members' names and bytes in order, with
    SL1's creation timestamp (and the zip's member dates) left out."""
    if not zipfile.is_zipfile(path):
        return hashlib.sha256(path.read_bytes()).hexdigest()
    h = hashlib.sha256()
    with zipfile.ZipFile(path) as archive:
        for info in archive.infolist():
            data = archive.read(info)
            if info.filename == "config.ini":
                data = re.sub(rb"fileCreationTimestamp = [^\n]*", b"", data)
            h.update(info.filename.encode() + b"\0" + data)
    return h.hexdigest()


def write(folder: Path) -> dict[str, str]:
    """Run every job into `folder`; return and save the manifest (file name -> sha256)."""
    folder.mkdir(parents=True, exist_ok=True)
    manifest = {}
    for model, output, tech, args in jobs():
        target = folder / output
        code = cli.main(["-q", "run", "--tech", tech, str(model), "-o", str(target), *args])
        if code != 0:
            raise SystemExit(f"golden: {output} failed with exit {code}")
        manifest[output] = digest(target)
        print(f"{manifest[output][:16]}  {output}", flush=True)
    (folder / "manifest.json").write_text(json.dumps(manifest, indent=1, sort_keys=True))
    return manifest


def compare(a: Path, b: Path) -> list[str]:
    """The file names whose hashes differ between two written folders (or are missing)."""
    ma = json.loads((a / "manifest.json").read_text())
    mb = json.loads((b / "manifest.json").read_text())
    return sorted(name for name in ma.keys() | mb.keys() if ma.get(name) != mb.get(name))


def rehash(folder: Path) -> None:
    """Rewrite `folder`'s manifest from the files in it (after a change of `digest`)."""
    names = json.loads((folder / "manifest.json").read_text())
    manifest = {name: digest(folder / name) for name in names}
    (folder / "manifest.json").write_text(json.dumps(manifest, indent=1, sort_keys=True))


def main(argv: list[str]) -> int:
    if len(argv) == 2 and argv[0] == "write":
        write(Path(argv[1]))
        return 0
    if len(argv) == 2 and argv[0] == "rehash":
        rehash(Path(argv[1]))
        return 0
    if len(argv) == 3 and argv[0] == "compare":
        differ = compare(Path(argv[1]), Path(argv[2]))
        for name in differ:
            print(f"differs: {name}")
        print("identical" if not differ else f"{len(differ)} file(s) differ")
        return 1 if differ else 0
    print(__doc__, file=sys.stderr)
    return 2


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
