"""The twin's outputs pinned to the bit: digests of every result file, and their check.

Runs the commands of :data:`CHAINS` (``python -m twin ...``) in a fresh folder and digests
what they write: every array of every ``twin reproduce --out`` log (name, dtype, shape,
sha256 of its bytes), ``reproduce.json``, one sweep's ``variants.csv``, one ``twin
export-log`` CSV, one ``twin calibrate`` JSON and one ``twin score --quick`` JSON.  CSV files
are digested per column (and whole), JSON files are kept whole (the values themselves),
so a change is named by its array, column or key path.  :func:`digests` is the one
function that computes them; ``tests/test_pinned.py`` calls it and :func:`compare`s the
result with :data:`PINS`.  What is left out, and why: :data:`EXCLUDED`, docs/pinning.md.

Usage:
    python scripts/pin.py                 # recompute, write tests/pins/digests.json
    python scripts/pin.py --check         # recompute, compare with it, write nothing
    python scripts/pin.py --out FILE --workdir DIR   # elsewhere; keep the outputs in DIR
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import os
import platform
import subprocess
import sys
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: The pinned digests (written by this script, read by tests/test_pinned.py).
PINS = ROOT / "tests" / "pins" / "digests.json"
FORMAT = 1

#: The commands, as ``twin`` arguments with names relative to the working folder.  Each
#: inner tuple runs in order (calibrate reads the exported log); the two chains run side by
#: side (about 35 s of CPU each on the 2-core machine of docs/pinning.md).
CHAINS: tuple[tuple[tuple[str, ...], ...], ...] = (
    (
        ("reproduce", "--out", "reproduce"),
        ("sweep", "payload", "--grid", "payload_mass=0,0.9", "--duration", "0.5",
         "--out", "sweep"),
        ("export-log", "tracking", "--set", "payload_mass=0.3", "--set",
         "friction_coulomb=0.6", "--duration", "0.5", "--out", "rig.csv"),
        ("calibrate", "rig.csv", "--fit", "payload_mass,friction_coulomb",
         "--json", "calibrate.json"),
    ),
    (("score", "--quick", "--controller", "smc", "--scenario", "step", "--out", "score"),),
)  # fmt: skip
#: The pinned files besides ``reproduce/*.npz`` (each .npz of the folder is pinned).
FILES = (
    "reproduce/reproduce.json",
    "sweep/variants.csv",
    "rig.csv",
    "calibrate.json",
    "score/scorecard.json",
)
#: Top-level JSON keys left out, per file: they vary from run to run by design.
EXCLUDED: Mapping[str, tuple[str, ...]] = {"calibrate.json": ("seconds",)}  # wall time [s]


def checked_on() -> dict[str, Any]:
    """The versions and platform digests are computed on (``mujoco``: the list checked)."""
    import mujoco

    return {
        "mujoco": [mujoco.__version__],
        "numpy": np.__version__,
        "python": platform.python_version(),
        "platform": f"{platform.system()} {platform.machine()}",
    }


def blas_env() -> dict[str, str]:
    """The commands' environment: OpenBLAS's kernels fixed to ``Haswell`` where the CPU has them.

    OpenBLAS (numpy's BLAS) picks its level-2/3 kernels by the CPU it runs on, and kernels
    sum in different orders: the calibrate JSON's least-squares fit (``r @ r``, ``J.T @ J``
    in ``mujoco.minimize``) differs in the last bits between the Haswell (AVX2) and the
    SkylakeX (AVX-512) kernels (seen: payload_mass 0.29959693721587277 against
    0.299596937215873).  The pins are computed with the Haswell kernels, which every x86-64
    CPU with AVX2 runs; elsewhere (no AVX2, another architecture) OpenBLAS chooses.
    """
    env = dict(os.environ)
    if platform.machine() in ("x86_64", "AMD64"):
        try:
            avx2 = " avx2" in Path("/proc/cpuinfo").read_text()
        except OSError:
            avx2 = False
        if avx2:
            env["OPENBLAS_CORETYPE"] = "Haswell"
    return env


def run_chain(chain: Sequence[Sequence[str]], workdir: Path) -> None:
    """Runs each ``twin`` command of ``chain`` in ``workdir``, in order (:func:`blas_env`).

    Raises:
        RuntimeError: A command exited non-zero (its command line and stderr's last line).
    """
    env = blas_env()
    for argv in chain:
        cmd = [sys.executable, "-m", "twin", *argv]
        proc = subprocess.run(cmd, cwd=workdir, capture_output=True, text=True, env=env)
        if proc.returncode != 0:
            last = (proc.stderr.strip().splitlines() or ["(no stderr)"])[-1]
            raise RuntimeError(f"twin {' '.join(argv)}: exit {proc.returncode}: {last}")


def digests(workdir: Path) -> dict[str, dict[str, Any]]:
    """Runs :data:`CHAINS` in ``workdir`` (an empty folder) and digests every pinned file.

    Raises:
        RuntimeError: A command failed (:func:`run_chain`).

    Returns:
        ``{file: digest}``, file relative to ``workdir``: ``{"npz": ...}`` (:func:`npz_digest`),
        ``{"csv": ...}`` (:func:`csv_digest`) or ``{"json": ...}`` (:func:`json_digest`).
    """
    with ThreadPoolExecutor(len(CHAINS)) as pool:
        for done in [pool.submit(run_chain, chain, workdir) for chain in CHAINS]:
            done.result()
    names = sorted(p.relative_to(workdir).as_posix() for p in workdir.glob("reproduce/*.npz"))
    out: dict[str, dict[str, Any]] = {}
    for name in [*names, *FILES]:
        if (workdir / name).exists():  # one not written is named by :func:`compare`
            out[name] = digest_file(workdir / name, EXCLUDED.get(name, ()))
    return out


def digest_file(path: Path, excluded: Sequence[str] = ()) -> dict[str, Any]:
    """The digest of one .npz, .csv or .json file, by its suffix."""
    if path.suffix == ".npz":
        return {"npz": npz_digest(path)}
    if path.suffix == ".csv":
        return {"csv": csv_digest(path.read_bytes())}
    return {"json": json_digest(json.loads(path.read_text()), excluded)}


def sha256(data: bytes) -> str:
    """The sha256 of ``data``, hex."""
    return hashlib.sha256(data).hexdigest()


def npz_digest(path: Path) -> dict[str, dict[str, Any]]:
    """``{array: {"dtype", "shape", "sha256"}}`` of each array (C-order bytes), sorted.

    The .npz file's own bytes are not digested: they are zlib's, not the twin's.
    """
    with np.load(path, allow_pickle=False) as npz:
        arrays = {name: npz[name] for name in sorted(npz.files)}
    return {
        name: {
            "dtype": a.dtype.str,
            "shape": list(a.shape),
            "sha256": sha256(np.ascontiguousarray(a).tobytes()),
        }
        for name, a in arrays.items()
    }


def csv_digest(data: bytes) -> dict[str, Any]:
    """A CSV's ``# key: value`` lines, row count, each column's sha256 and the whole file's.

    A column's digest is that of its cells as written, one per line.
    """
    lines = data.decode().splitlines()
    head = [ln for ln in lines if ln.startswith("#")]
    meta = dict(ln[1:].strip().partition(": ")[::2] for ln in head)
    rows = list(csv.reader(io.StringIO("\n".join(lines[len(head) :]))))
    header, body = rows[0], rows[1:]
    columns = {c: sha256("\n".join(row[i] for row in body).encode()) for i, c in enumerate(header)}
    return {"metadata": meta, "rows": len(body), "columns": columns, "sha256": sha256(data)}


def json_digest(body: Any, excluded: Sequence[str] = ()) -> dict[str, Any]:
    """The JSON document itself (values exact), without the ``excluded`` top-level keys."""
    if not excluded:
        return body
    return {k: v for k, v in body.items() if k not in excluded}


def leaves(body: Any, path: str = "") -> Iterator[tuple[str, str]]:
    """``(key path, canonical JSON text)`` of every leaf, in document order.

    A path is ``key/key/index``; an empty dict or list is a leaf (``{}``, ``[]``).
    """
    if isinstance(body, dict | list) and body:
        items = body.items() if isinstance(body, dict) else enumerate(body)
        for k, v in items:
            yield from leaves(v, f"{path}/{k}" if path else str(k))
    else:
        yield path, json.dumps(body)


def compare(name: str, pinned: Mapping[str, Any], now: Mapping[str, Any] | None) -> list[str]:
    """One line per difference of file ``name``'s digest ``now`` from the ``pinned`` one.

    Each line names the file and the array, column or key path that moved, e.g.
    ``reproduce/tracking.npz: smc/q changed (sha256 1a2b... -> 3c4d...)``.
    """
    if now is None:
        return [f"{name}: not written"]
    (kind,) = pinned
    if kind not in now:
        return [f"{name}: is no longer a {kind} file"]
    diff = {"npz": _npz_diff, "csv": _csv_diff, "json": _json_diff}[kind]
    return [f"{name}: {line}" for line in diff(pinned[kind], now[kind])]


def _short(digest: str) -> str:
    return digest[:12] + "..."


def _npz_diff(pinned: Mapping[str, Any], now: Mapping[str, Any]) -> list[str]:
    out = [f"{k} missing" for k in pinned if k not in now]
    out += [f"{k} is new" for k in now if k not in pinned]
    for k in (k for k in pinned if k in now):
        a, b = pinned[k], now[k]
        for field in ("dtype", "shape"):
            if a[field] != b[field]:
                out.append(f"{k} changed {field} ({a[field]} -> {b[field]})")
        if a["sha256"] != b["sha256"]:
            out.append(f"{k} changed (sha256 {_short(a['sha256'])} -> {_short(b['sha256'])})")
    return out


def _csv_diff(pinned: Mapping[str, Any], now: Mapping[str, Any]) -> list[str]:
    out = [
        f"metadata {k!r} changed ({pinned['metadata'].get(k)!r} -> {now['metadata'].get(k)!r})"
        for k in {**pinned["metadata"], **now["metadata"]}
        if pinned["metadata"].get(k) != now["metadata"].get(k)
    ]
    if list(pinned["columns"]) != list(now["columns"]):
        out.append(f"columns changed ({list(pinned['columns'])} -> {list(now['columns'])})")
    if pinned["rows"] != now["rows"]:
        out.append(f"rows changed ({pinned['rows']} -> {now['rows']})")
    for c, digest in pinned["columns"].items():
        if c in now["columns"] and now["columns"][c] != digest:
            out.append(
                f"column {c} changed (sha256 {_short(digest)} -> {_short(now['columns'][c])})"
            )
    if not out and pinned["sha256"] != now["sha256"]:
        out.append("file bytes changed, the cells did not (quoting, line ends, spacing)")
    return out


def _json_diff(pinned: Any, now: Any) -> list[str]:
    a, b = dict(leaves(pinned)), dict(leaves(now))
    out = [f"{k} missing (was {v})" for k, v in a.items() if k not in b]
    out += [f"{k} is new ({v})" for k, v in b.items() if k not in a]
    out += [f"{k} changed ({v} -> {b[k]})" for k, v in a.items() if k in b and b[k] != v]
    return out


def check(pinned: Mapping[str, Any], now: Mapping[str, Any]) -> list[str]:
    """Every difference of all files ``now`` from ``pinned`` (both ``{file: digest}``)."""
    out = [line for name in pinned for line in compare(name, pinned[name], now.get(name))]
    return out + [f"{name}: new, not pinned" for name in now if name not in pinned]


def version_problem(pinned: Mapping[str, Any]) -> str | None:
    """Why the digests cannot hold here (another MuJoCo), or None.

    ``pinned`` is the ``checked_on`` record of :data:`PINS`.
    """
    here = checked_on()
    (mujoco,) = here["mujoco"]
    if mujoco not in pinned["mujoco"]:
        return (
            f"the digests were checked on mujoco {', '.join(pinned['mujoco'])}, this is "
            f"mujoco {mujoco}: install the package's pinned range (pyproject.toml), or re-pin "
            "deliberately (docs/pinning.md)"
        )
    return None


def _checked_on(path: Path, now: Mapping[str, Any]) -> dict[str, Any]:
    """:func:`checked_on`, keeping the MuJoCo versions of ``path`` if its digests are ``now``'s.

    So the list names every MuJoCo version these exact digests were computed on.
    """
    here = checked_on()
    if path.exists():
        old = json.loads(path.read_text())
        if not check(old["files"], now):
            versions = {*old["checked_on"]["mujoco"], *here["mujoco"]}
            here["mujoco"] = sorted(versions, key=lambda v: tuple(map(int, v.split("."))))
    return here


def main(argv: Sequence[str] | None = None) -> int:
    """Writes (or with ``--check`` compares with) the pinned digests; exit 1 on a difference."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=PINS, help=f"digests file ({PINS})")
    parser.add_argument("--check", action="store_true", help="compare with --out, write nothing")
    parser.add_argument("--workdir", type=Path, help="an empty folder kept for the outputs")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="twin-pin-") as tmp:
        work = args.workdir or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        now = digests(work.resolve())
    if args.check:
        pinned = json.loads(args.out.read_text())
        lines = [p for p in [version_problem(pinned["checked_on"])] if p]
        lines += check(pinned["files"], now)
        print("\n".join(lines) or f"{len(now)} files as pinned in {args.out}")
        return 1 if lines else 0
    body = {"format": FORMAT, "checked_on": _checked_on(args.out, now), "commands": CHAINS}
    body["files"] = now
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(body, indent=1) + "\n")
    print(f"wrote {args.out}: {len(now)} files")
    return 0


if __name__ == "__main__":
    sys.exit(main())
