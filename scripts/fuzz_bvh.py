"""Fuzz the BVH reader through the command line: mutated real files must end in a clean error
(exit 2, one line, no output file) or a valid result (exit 0, a BVH that reads back).

    python scripts/fuzz_bvh.py [--cases 10000] [--seed 0] [--clip FILE.bvh]

Mutations of a real clip (its first 2 s): truncation, a number replaced by junk, a wrong frame
or channel count, a brace removed or added, binary junk inserted, a line duplicated or dropped.
Each case runs ``python -m blender_addon inbetween`` in-process with the key tracker (the
reader is what is under test, not the controller). Prints the failures (crash: an exception
escaped; partial: a failed run left an output) and a count of each outcome.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
import tempfile
import traceback
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
CLIP = ROOT / "tests" / "data" / "bandai" / "dataset-2_walk_normal_001.bvh"
JUNK = ("nan", "inf", "-inf", "1e999", "abc", "", "0x1F", "--", "1,5", "{", "}")


def short_clip(path: Path = CLIP, frames: int = 61) -> str:
    """The file's hierarchy and its first ``frames`` frames, as text."""
    text = path.read_text()
    head, _, motion = text.partition("MOTION")
    lines = motion.strip().splitlines()
    rows = lines[2:2 + frames]
    return f"{head}MOTION\nFrames: {len(rows)}\n{lines[1]}\n" + "\n".join(rows) + "\n"


def mutate(text: str, rng: np.random.Generator) -> bytes:
    kind = int(rng.integers(8))
    lines = text.splitlines(keepends=True)
    data = text.encode()
    if kind == 0:  # truncated anywhere
        return data[:int(rng.integers(len(data)))]
    if kind == 1:  # a number (or any token) replaced by junk
        i = int(rng.integers(len(lines)))
        tokens = lines[i].split()
        if tokens:
            tokens[int(rng.integers(len(tokens)))] = JUNK[int(rng.integers(len(JUNK)))]
            lines[i] = " ".join(tokens) + "\n"
        return "".join(lines).encode()
    if kind == 2:  # a wrong count: frames or channels
        key = "Frames:" if rng.random() < 0.5 else "CHANNELS"
        hits = [i for i, ln in enumerate(lines) if ln.strip().startswith(key)]
        i = hits[int(rng.integers(len(hits)))]
        tokens = lines[i].split()
        tokens[1] = str(int(tokens[1]) + int(rng.choice([-3, -1, 1, 2, 1000, -10**6])))
        lines[i] = " ".join(tokens) + "\n"
        return "".join(lines).encode()
    if kind == 3:  # a brace removed
        hits = [i for i, ln in enumerate(lines) if ln.strip() in ("{", "}")]
        del lines[hits[int(rng.integers(len(hits)))]]
        return "".join(lines).encode()
    if kind == 4:  # a brace added
        lines.insert(int(rng.integers(len(lines))), rng.choice(["{\n", "}\n"]))
        return "".join(lines).encode()
    if kind == 5:  # binary junk inserted
        at = int(rng.integers(len(data)))
        return data[:at] + rng.bytes(int(rng.integers(1, 64))) + data[at:]
    if kind == 6:  # a line duplicated
        i = int(rng.integers(len(lines)))
        lines.insert(i, lines[i])
        return "".join(lines).encode()
    i = int(rng.integers(len(lines)))  # a line dropped
    del lines[i]
    return "".join(lines).encode()


def run_case(data: bytes, folder: Path) -> str:
    """"ok", "error" (clean), "crash" or "partial"."""
    from blender_addon.cli import main
    from blender_addon.core.bvh import read_bvh

    src, out = folder / "in.bvh", folder / "out.bvh"
    src.write_bytes(data)
    out.unlink(missing_ok=True)
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = main(["inbetween", str(src), "--out", str(out), "--controller", "tracker"])
    except SystemExit as exc:  # argparse: not a reader outcome
        return f"crash: SystemExit {exc.code}"
    except Exception:
        return "crash: " + traceback.format_exc(limit=3).strip().splitlines()[-1]
    if code == 0:
        read_bvh(out)
        return "ok"
    if out.exists():
        return "partial"
    lines = [ln for ln in err.getvalue().splitlines() if ln.strip()]
    if code in (2, 3) and len(lines) == 1 and lines[0].startswith("error: "):
        return "error"
    return f"crash: exit {code}, {len(lines)} lines on stderr"


def fuzz(cases: int, seed: int = 0, clip: Path = CLIP) -> Counter:
    text = short_clip(clip)
    rng = np.random.default_rng(seed)
    outcomes: Counter = Counter()
    with tempfile.TemporaryDirectory(prefix="fuzz_bvh_") as tmp:
        for case in range(cases):
            data = mutate(text, rng)
            outcome = run_case(data, Path(tmp))
            outcomes[outcome.split(":")[0]] += 1
            if outcome.startswith(("crash", "partial")):
                print(f"case {case}: {outcome}", flush=True)
    return outcomes


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", type=int, default=10000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--clip", type=Path, default=CLIP)
    args = p.parse_args(argv)
    outcomes = fuzz(args.cases, args.seed, args.clip)
    print(dict(outcomes))
    return 1 if outcomes["crash"] or outcomes["partial"] else 0


if __name__ == "__main__":
    sys.exit(main())
